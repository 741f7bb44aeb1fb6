/// What a run of the pipeline may be asked, typed: each choice an enum with one table of the
/// names users write (shell/named.hpp), parsed once by a front end (the CLI's options, the
/// Python module's arguments) and compared nowhere as text after that.
#pragma once

#include "shell/backends/choice.hpp"
#include "shell/named.hpp"
#include "shell/planner/drr_planner.hpp"

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <utility>

namespace shell::pipeline {

using planner::structure_kind;
using planner::tolerance_check;

/// How a volume is cut into regions when a run names its partition.
enum class partitioner_kind { octree, kdtree, bsp, voxels };

/// How a volume's values become what a ray integrates.
enum class hu_conversion {
    automatic, ///< linear for a volume in HU (signed, minimum about air), else none
    none,      ///< integrate the values as they are
    linear,    ///< HU to mu = mu_water (1 + HU / 1000) >= 0
};

/// How a DRR is written.
enum class image_format { raw, mha, png, pfm, pgm };

/// What a ray set is traced to.
enum class query_kind { integrals, regions };

} // namespace shell::pipeline

template <>
struct shell::names_of<shell::pipeline::partitioner_kind> {
    static constexpr const char* what = "partitioner";
    static constexpr std::array<std::pair<pipeline::partitioner_kind, const char*>, 4> table{
        {{pipeline::partitioner_kind::octree, "octree"},
         {pipeline::partitioner_kind::kdtree, "kdtree"},
         {pipeline::partitioner_kind::bsp, "bsp"},
         {pipeline::partitioner_kind::voxels, "voxels"}}};
};

template <>
struct shell::names_of<shell::pipeline::hu_conversion> {
    static constexpr const char* what = "HU conversion";
    static constexpr std::array<std::pair<pipeline::hu_conversion, const char*>, 3> table{
        {{pipeline::hu_conversion::automatic, "auto"},
         {pipeline::hu_conversion::none, "none"},
         {pipeline::hu_conversion::linear, "linear"}}};
};

template <>
struct shell::names_of<shell::pipeline::image_format> {
    static constexpr const char* what = "output format";
    static constexpr std::array<std::pair<pipeline::image_format, const char*>, 5> table{
        {{pipeline::image_format::raw, "raw"},
         {pipeline::image_format::mha, "mha"},
         {pipeline::image_format::png, "png"},
         {pipeline::image_format::pfm, "pfm"},
         {pipeline::image_format::pgm, "pgm"}}};
};

template <>
struct shell::names_of<shell::pipeline::query_kind> {
    static constexpr const char* what = "query";
    static constexpr std::array<std::pair<pipeline::query_kind, const char*>, 2> table{
        {{pipeline::query_kind::integrals, "integrals"},
         {pipeline::query_kind::regions, "regions"}}};
};

namespace shell::pipeline {

/// What a run asks of the pipeline, past the values it traces (a source, shell/pipeline/job.hpp)
/// and the rays (ray sets).
struct request {
    structure_kind structure = structure_kind::automatic;
    /// The partition a Shell or Kd-rope of a volume is built on, when the run names one.
    partitioner_kind partitioner = partitioner_kind::octree;
    bool bounded = true;           ///< max-deviation (true) or std-dev threshold
    double criterion = 0.0;        ///< in the traced values' units (converted, for a CT in HU)
    double stated_criterion = 0.0; ///< as the user gave it (in the input's units), for the report
    bool criterion_given = false;  ///< the run named its partition: auto means Shell over it
    /// Shell's unit layout by name (shell/shell_layout.hpp); empty: the fastest that fits.
    std::string layout;
    std::uint64_t max_memory = 0; ///< bytes a structure may take; 0: no limit
    /// The relative error body rays may have (docs/design.md §10); 0: exact.
    double tolerance = 0.0;
    tolerance_check check = tolerance_check::certified;
    std::size_t samples_per_view = 16384; ///< rays of each set traced exactly to calibrate
    std::size_t verify_per_view = 4096;   ///< random rays of each set traced exactly to measure
    /// Rays of each set the planner estimates from, before any calibration: a few suffice.
    std::size_t planning_rays = 256;
    std::uint64_t seed = 1; ///< of the random rays
    /// Certified check: the share of the calibration's body rays whose bound may fail to prove
    /// the tolerance (each such pixel of the images is retraced exactly): planner::request's.
    double retrace_share = planner::request{}.retrace_share;
    query_kind query = query_kind::integrals;
    /// Label lengths: the volume is a channel volume (shell/labels.hpp) and each ray gets this
    /// many chord lengths, one per chosen label, exact; 0: path integrals.
    std::uint32_t channels = 0;

    /// Whether the partition may differ from the volume: a criterion above 0 or a tolerance.
    bool lossy() const { return criterion > 0.0 || tolerance > 0.0; }
    /// Whether the run names its partition (a partitioner or a criterion).
    bool names_partition() const { return criterion_given || criterion > 0.0; }
    /// The planner's request for this tolerance and its check.
    planner::request planner_request() const {
        planner::request r;
        r.tolerance = tolerance;
        r.check = check;
        r.max_memory = max_memory;
        r.samples_per_view = samples_per_view;
        r.verify_per_view = verify_per_view;
        r.seed = seed;
        r.retrace_share = retrace_share;
        return r;
    }
};

/// Refuses, before any work, what a tolerance cannot be combined with: a tolerance out of range;
/// with a saved scene (`scene`), a partition named or a tolerance (it holds no CT to verify one
/// against); a tolerance with a partition named (it chooses its own).
inline void check_tolerance(const request& q, bool scene) {
    if (!(q.tolerance >= 0.0 && q.tolerance < 1.0))
        throw std::invalid_argument("--tolerance must be at least 0 and below 1 (0.005 is 0.5 %)");
    if (scene && q.criterion_given)
        throw std::invalid_argument("--partitioner, --threshold and --max-deviation build a "
                                    "partition; a saved scene has its own");
    if (q.tolerance == 0.0) return;
    if (scene)
        throw std::invalid_argument("a saved scene holds no CT to verify --tolerance against: "
                                    "give the CT instead");
    if (q.criterion_given)
        throw std::invalid_argument("--tolerance chooses the partition itself (BSP, calibrated "
                                    "on exact rays): drop --partitioner, --threshold and "
                                    "--max-deviation");
}

/// Refuses what label lengths cannot be combined with: they are exact, over the label map's own
/// regions (a lossless partition), and a saved scene (`scene`) holds densities, not labels.
inline void check_labels(const request& q, bool scene) {
    if (q.channels == 0) return;
    if (scene)
        throw std::invalid_argument("--labels needs the label map itself, not a saved scene");
    if (q.tolerance > 0.0)
        throw std::invalid_argument("labels are traced exactly: drop --tolerance");
    if (q.criterion > 0.0)
        throw std::invalid_argument("labels are traced exactly: a label region holds one label, so "
                                    "--threshold and --max-deviation have nothing to merge");
}

/// Refuses what a trace of the user's rays cannot be: through the Kd-rope (a DRR's structure
/// only), or through the DDA of a saved scene (`scene`), which holds no voxels.
inline void check_trace(const request& q, bool scene) {
    if (q.structure == structure_kind::kdrope)
        throw std::invalid_argument("unknown structure kdrope for trace (auto, shell or dda)");
    if (scene && q.structure == structure_kind::dda)
        throw std::invalid_argument("a saved scene holds no voxels for the DDA: give the CT");
}

/// The cost model of the backend a run traces on. An OpenCL device other than a GPU (PoCL on
/// the CPU) is weighed at the scalar backend's costs, under its own name.
inline planner::cost_model costs_of(const backend_choice& chosen) {
    const opencl::device_info* device = chosen.smallest_device();
    if (device && device->gpu) return planner::gpu_costs(device->name);
    if (chosen.kind() == backend_kind::simd)
        return planner::simd_costs(chosen.description(), chosen.lanes());
    planner::cost_model costs = planner::scalar_costs();
    costs.backend = chosen.description();
    return costs;
}

/// The cost model of the backend a request traces on: label lengths walk ray by ray on the CPU
/// backends (no packet carries per-lane channels), so the simd backend weighs them at the scalar
/// backend's costs, under its own name.
inline planner::cost_model costs_of(const backend_choice& chosen, const request& q) {
    if (q.channels == 0 || chosen.devices()) return costs_of(chosen);
    planner::cost_model costs = planner::scalar_costs();
    costs.backend = chosen.description() + "; label lengths ray by ray";
    return costs;
}

} // namespace shell::pipeline
