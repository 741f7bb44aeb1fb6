/// `shellrt build` and `shellrt drr`: a saved scene of a CT, and DRRs of a CT or a scene with
/// plastimatch's geometry (docs/design.md §9) through a chosen partition, structure and backend.
/// Kept apart from main.cpp so that the tests run the commands themselves.
#pragma once

#include "shell/backends/choice.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/drr.hpp"
#include "shell/hounsfield.hpp"
#include "shell/io/image_output.hpp"
#include "shell/io/scene_file.hpp"
#include "shell/io/volume.hpp"
#include "shell/partitioners/bsp.hpp"
#include "shell/partitioners/kdtree.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/partitioners/voxels.hpp"
#include "shell/planner/drr_planner.hpp"
#include "shell/shell.hpp"
#include "simd_dispatch.hpp"
#include "timing.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <optional>
#include <ostream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include <unistd.h>

namespace shell::rt {

constexpr double pi = 3.14159265358979323846;

/// What a long command says it is doing (a phase's name), for a terminal; may be empty.
using progress_report = std::function<void(const std::string&)>;

inline void report(const progress_report& progress, const std::string& phase) {
    if (progress) progress(phase);
}

/// What makes a scene: the volume, its value conversion and its partition.
struct scene_request {
    std::string volume;                 ///< a volume, or (drr only) a saved scene
    std::string hu_conversion = "auto"; ///< auto (linear for a volume in HU) | none | linear
    double mu_water = shell::mu_water;  ///< per mm, for linear
    std::string partitioner = "octree"; ///< octree | kdtree | bsp | voxels
    bool bounded = true;                ///< max-deviation (true) or std-dev threshold
    double criterion = 0.0;             ///< in the input's units (HU for a CT)
    bool criterion_given = false;       ///< --partitioner, --threshold or --max-deviation given
    /// Shell unit layout: paper | faces | compressed; empty: paper for a volume, a scene's own.
    std::string layout;
    std::uint64_t max_memory = 0; ///< bytes the structure may take; 0: no limit
    std::string device;           ///< OpenCL device request (build: the device to fit)
    /// drr and trace: the relative error body rays may have (docs/design.md §10); 0: exact.
    double tolerance = 0.0;
    /// How it is kept: certified on every body pixel, or checked on random sampled rays.
    planner::tolerance_check check = planner::tolerance_check::certified;
    std::size_t samples_per_view = 16384; ///< rays of each view traced exactly to calibrate
    std::size_t verify_per_view = 4096;   ///< random rays of each view traced exactly to measure
    std::uint64_t seed = 1;               ///< of the random rays
};

struct drr_request : scene_request {
    std::string prefix = "out";
    std::string format = "mha"; ///< raw | mha | png
    bool force = false;

    // Geometry, plastimatch's names and meanings; angles rotate the normal about vup.
    drr_geometry geometry;
    int angles = 1;
    double start_angle = 0.0; ///< degrees
    double angle_step = -1.0; ///< degrees; negative means 360 / angles
    std::optional<drr_view> explicit_view;

    bool exponential = false; ///< write exp(-integral)
    /// PNG: the integrals spread over the grey levels (with -e too); unset: the 1st to 99th
    /// percentile of the view's body pixels.
    std::optional<std::array<double, 2>> window;
    std::string structure = "auto"; ///< auto (the planner's choice) | shell | kdrope | dda
    std::string backend = "scalar"; ///< scalar | simd | opencl
};

/// What a lossy result measured against the exact one, and what the planner chose.
struct accuracy_report {
    std::string structure;            ///< what traced: dda | shell | kdrope
    std::string plan;                 ///< why, when the planner chose; else empty
    std::vector<std::string> explain; ///< the planner's estimates, one line each
    std::string partition;            ///< the criterion the partition was built with
    double tolerance = 0.0;
    planner::tolerance_check check = planner::tolerance_check::certified;
    std::uint64_t seed = 1; ///< of the random rays `error` is measured on
    bool measured = false;  ///< whether `error` was measured (a lossy result)
    ray_error error;        ///< over random body rays, drawn apart from the calibration's
    /// Whether `certificate` is there (a certified tolerance): every body pixel within it.
    bool bounded = false;
    planner::certification certificate;
    /// A lossy partition of a volume: the largest |voxel - region value|, so a ray is off by at
    /// most that times its chord through the volume; 0 where none is known (exact, or a scene).
    double max_deviation = 0.0;
};

struct drr_summary : accuracy_report {
    std::vector<std::string> files;
    std::string layout; ///< Shell's, when the structure is Shell
    std::string note;   ///< what was recognised in the input (HU converted)
    std::size_t regions = 0;
    double voxels_per_region = 1.0;
    std::size_t structure_bytes = 0;
    std::size_t bound_bytes = 0; ///< of the certified bound's structure, beside it
    double read_s = 0.0;         ///< reading the volume or the scene, converting its values
    double plan_s = 0.0;         ///< exact samples and the planner
    double build_s = 0.0;        ///< partition and structure (and its upload)
    double trace_s = 0.0;
    std::size_t rays = 0;
    std::string device;
};

namespace detail {

inline vec3 rotated(const vec3& p, const vec3& axis, double radians) {
    // Rodrigues' rotation about a unit axis.
    const double c = std::cos(radians), s = std::sin(radians);
    const double dot = p[0] * axis[0] + p[1] * axis[1] + p[2] * axis[2];
    const vec3 cross = shell::detail::cross(axis, p);
    vec3 out;
    for (int a = 0; a < 3; ++a) out[a] = p[a] * c + cross[a] * s + axis[a] * dot * (1 - c);
    return out;
}

inline bool inside(const grid& g, const vec3& p) {
    for (int a = 0; a < 3; ++a) {
        const double lo = g.origin[a] - 0.5 * g.spacing[a];
        const double hi = lo + g.dims[a] * g.spacing[a];
        if (!(p[a] > lo && p[a] < hi)) return false;
    }
    return true;
}

/// Refuses a view whose source or detector lies inside the volume (its rays would start inside
/// the patient and the image would mean nothing), or whose rays all miss the volume (an image of
/// zeros: an isocenter or image centre far off).
inline void require_outside(const grid& g, const drr_view& v) {
    if (inside(g, v.source)) throw std::invalid_argument("the DRR source lies inside the volume");
    const int w = v.resolution[0], h = v.resolution[1];
    const double c0 = v.center_px[0] < 0 ? 0.5 * (w - 1) : v.center_px[0];
    const double r0 = v.center_px[1] < 0 ? 0.5 * (h - 1) : v.center_px[1];
    for (const auto& [c, r] :
         {std::pair{0.0, 0.0}, {w - 1.0, 0.0}, {0.0, h - 1.0}, {w - 1.0, h - 1.0}, {c0, r0}}) {
        vec3 p;
        for (int a = 0; a < 3; ++a) p[a] = v.center[a] + (c - c0) * v.u[a] + (r - r0) * v.v[a];
        if (inside(g, p)) throw std::invalid_argument("the DRR detector lies inside the volume");
    }
    // Pixel by pixel until one crosses: most views find one in their first rows.
    bool any = false;
    for (std::size_t i = 0; !any && i < std::size_t(w) * std::size_t(h); ++i) {
        const ray r = drr_ray(v, i);
        const shell_index_ray ir = to_index_space(g, r);
        any = shell_enter_grid(ir, g.dims[0], g.dims[1], g.dims[2], r.t_min, r.t_max).status !=
              SHELL_ENTRY_MISS;
    }
    if (!any)
        throw std::invalid_argument("no pixel's ray crosses the volume: check -o, -c, -n and the "
                                    "detector size");
}

inline hierarchical_partition partition(const scene_request& q, const volume<float>& v) {
    namespace p = partitioners;
    auto with = [&](auto make) {
        return q.bounded ? make(p::max_deviation(q.criterion))
                         : make(p::std_dev_threshold(q.criterion));
    };
    if (q.partitioner == "octree")
        return with([&](auto c) { return p::octree(c).partition_tree(v); });
    if (q.partitioner == "kdtree")
        return with([&](auto c) { return p::kdtree(c).partition_tree(v); });
    if (q.partitioner == "bsp") return with([&](auto c) { return p::bsp(c).partition_tree(v); });
    if (q.partitioner == "voxels") return p::voxels{}.partition_tree(v);
    throw std::invalid_argument("unknown partitioner " + q.partitioner);
}

/// Whether `path` is a saved scene (by its first bytes).
inline bool is_scene(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    char magic[8] = {};
    return in.read(magic, 8) && std::memcmp(magic, io::scene_magic, 8) == 0;
}

/// Refuses a missing input before anything else is looked at.
inline void require_input(const std::string& path) {
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) throw io::io_error(path + ": no such file or folder");
}

/// Whether a volume holds CT numbers: signed, its minimum about air (-1000 HU; scanners pad the
/// field of view down to -3024) and its maximum within what HU reach.
inline bool holds_hounsfield_units(const io::volume_info& i) {
    const bool signed_type = i.voxel_type == "int16" || i.voxel_type == "float";
    return signed_type && i.min <= -900.0f && i.min >= -3100.0f && i.max > 0.0f &&
           i.max <= 32767.0f;
}

/// A request's volume with its values converted, and the partition's criterion in their units.
struct converted_volume {
    io::loaded_volume in;
    double criterion = 0.0;
    std::string note; ///< what --hu-conversion auto recognised, if it converted
};

inline converted_volume read_converted(const scene_request& q) {
    if (q.hu_conversion != "auto" && q.hu_conversion != "none" && q.hu_conversion != "linear")
        throw std::invalid_argument("--hu-conversion must be auto, none or linear");
    if (!(q.mu_water > 0.0) || !std::isfinite(q.mu_water))
        throw std::invalid_argument("--mu-water must be a positive attenuation per mm");
    converted_volume c{io::read_volume(q.volume), q.criterion, {}};
    const bool linear = q.hu_conversion == "linear" ||
                        (q.hu_conversion == "auto" && holds_hounsfield_units(c.in.info));
    if (linear) {
        to_attenuation(c.in.voxels, q.mu_water);
        c.criterion = attenuation_difference(q.criterion, q.mu_water);
        if (q.hu_conversion == "auto")
            c.note = "values in HU (" + c.in.info.voxel_type + ", minimum " +
                     std::to_string(int(c.in.info.min)) +
                     "): converted to attenuation, mu = mu_water (1 + HU/1000); "
                     "--hu-conversion none keeps them";
    }
    return c;
}

/// Calls f with the layout policy a name picks, as a std::type_identity.
template <class F>
decltype(auto) with_layout(const std::string& name, F&& f) {
    if (name == "paper") return f(std::type_identity<paper_layout>{});
    if (name == "faces") return f(std::type_identity<faces_layout>{});
    if (name == "compressed") return f(std::type_identity<compressed_layout>{});
    if (name == "narrow") return f(std::type_identity<narrow_layout>{});
    throw std::invalid_argument("unknown layout " + name + " (paper, faces, compressed or narrow)");
}

/// The layout a command uses: a scene's own, which an explicit --layout must match; else the
/// request's, paper by default.
inline std::string layout_for(const scene_request& q, bool scene) {
    if (!scene) return q.layout.empty() ? "paper" : q.layout;
    const std::string held = io::layout_name(io::scene_layout(q.volume));
    if (!q.layout.empty() && q.layout != held)
        throw std::invalid_argument("the scene holds the " + held +
                                    " layout; rebuild it with --layout " + q.layout);
    return held;
}

inline std::string megabytes(std::uint64_t bytes) {
    char text[48];
    std::snprintf(text, sizeof text, "%.1f MB", double(bytes) / 1e6);
    return text;
}

/// Refuses, before it is built, a structure of `bytes` beyond --max-memory or beyond what the
/// OpenCL device (if any) can hold in one buffer.
inline void check_fits(const std::string& what, std::uint64_t bytes, const scene_request& q,
                       const opencl::device_info* device) {
    if (q.max_memory && bytes > q.max_memory)
        throw std::invalid_argument(what + " would take " + megabytes(bytes) + " (" +
                                    std::to_string(bytes) + " bytes), more than --max-memory " +
                                    std::to_string(q.max_memory) + " bytes");
    if (device && (bytes > device->max_allocation || bytes > device->global_memory))
        throw std::invalid_argument(
            what + " would take " + megabytes(bytes) + "; " + device->name + " holds at most " +
            megabytes(std::min<std::uint64_t>(device->max_allocation, device->global_memory)) +
            " in one buffer");
}

/// A partition's Shell in layout L, planned and checked against the limits before it is built.
template <shell_layout L>
shell_structure<density, L> planned_shell(const shell::partition<density>& parts,
                                          const scene_request& q,
                                          const opencl::device_info* device) {
    const shell_plan<L> plan = plan_shell<L>(parts);
    check_fits("the " + std::string(L::name) + "-layout Shell of " +
                   std::to_string(parts.regions()) + " regions",
               plan.bytes(), q, device);
    return build_shell<density, L>(parts, plan);
}

/// The layouts a volume's Shell may take when --layout does not name one, fastest first: the
/// paper layout, then each smaller one, the narrow layout (the smallest) last.
inline constexpr const char* layouts_by_speed[] = {"paper", "faces", "compressed", "narrow"};

/// Calls f(tag, plan) with the layout --layout names, or without one the first of
/// layouts_by_speed whose plan of `parts` fits --max-memory and the device (planned one by one,
/// nothing built), adding a line to `explain` for each layout planned. Throws, with the numbers,
/// if none fits.
template <class F>
void with_fitting_layout(const shell::partition<density>& parts, const scene_request& q,
                         const opencl::device_info* device, std::vector<std::string>& explain,
                         F&& f, int copies = 1) {
    // A certified tolerance builds the same Shell twice: over the values and over the bound's.
    const std::string also = copies > 1 ? " and its certified bound's" : "";
    if (!q.layout.empty() || (!q.max_memory && !device)) {
        with_layout(q.layout.empty() ? "paper" : q.layout, [&](auto tag) {
            using L = typename decltype(tag)::type;
            const shell_plan<L> plan = plan_shell<L>(parts);
            check_fits("the " + std::string(L::name) + "-layout Shell of " +
                           std::to_string(parts.regions()) + " regions" + also,
                       std::uint64_t(copies) * plan.bytes(), q, device);
            f(tag, plan);
        });
        return;
    }
    std::string refused;
    for (const char* name : layouts_by_speed) {
        const bool fits = with_layout(name, [&](auto tag) {
            using L = typename decltype(tag)::type;
            const shell_plan<L> plan = plan_shell<L>(parts);
            const std::uint64_t bytes = std::uint64_t(copies) * plan.bytes();
            try {
                check_fits("the " + std::string(L::name) + "-layout Shell of " +
                               std::to_string(parts.regions()) + " regions" + also,
                           bytes, q, device);
            } catch (const std::invalid_argument& e) {
                explain.push_back(std::string("layout ") + name + ": planned " + megabytes(bytes) +
                                  ", does not fit");
                refused = e.what();
                return false;
            }
            explain.push_back(std::string("layout ") + name + ": planned " + megabytes(bytes) +
                              ", fits: chosen");
            f(tag, plan);
            return true;
        });
        if (fits) return;
    }
    throw std::invalid_argument(refused + " (the smallest layout)");
}

template <shell_layout L>
io::saved_scene<density, L> build_scene(const scene_request& q, const volume<float>& v,
                                        double criterion, const progress_report& progress,
                                        const opencl::device_info* device) {
    scene_request scaled = q;
    scaled.criterion = criterion;
    report(progress, "partitioning (" + q.partitioner + ")");
    hierarchical_partition hp = partition(scaled, v);
    io::saved_scene<density, L> s;
    s.parts = make_partition<density>(v, hp.boxes);
    s.tree = std::move(hp.tree);
    report(progress, "building the " + std::string(L::name) + "-layout Shell of " +
                         std::to_string(s.parts.regions()) + " regions");
    s.shell = planned_shell<L>(s.parts, q, device);
    return s;
}

} // namespace detail

struct build_summary {
    std::string layout;
    std::string note; ///< what was recognised in the input (HU converted)
    std::size_t regions = 0;
    double voxels_per_region = 0.0;
    std::size_t structure_bytes = 0;
    std::size_t volume_bytes = 0; ///< the input's voxels at their stored width
    double build_s = 0.0;
};

/// `shellrt build`: partitions the volume, plans its Shell (refused beyond --max-memory or the
/// chosen device), builds it and saves the scene to `output`.
inline build_summary run_build(const scene_request& q, const std::string& output, bool force,
                               const progress_report& progress = {}) {
    detail::require_input(q.volume);
    io::check_writable(output, force);
    const std::string layout = detail::layout_for(q, false);
    std::optional<opencl::device_info> device;
    if (!q.device.empty()) device = opencl::select_device(q.device);
    const auto start = std::chrono::steady_clock::now();
    report(progress, "reading " + q.volume);
    const detail::converted_volume c = detail::read_converted(q);
    const io::loaded_volume& in = c.in;
    const double criterion = c.criterion;
    build_summary out;
    out.note = c.note;
    out.layout = layout;
    detail::with_layout(layout, [&](auto tag) {
        using L = typename decltype(tag)::type;
        const io::saved_scene<density, L> s =
            detail::build_scene<L>(q, in.voxels, criterion, progress, device ? &*device : nullptr);
        report(progress, "writing " + output);
        io::save_scene(output, s.parts, s.tree, s.shell, force);
        out.regions = s.parts.regions();
        out.voxels_per_region = s.parts.mean_voxels_per_region();
        out.structure_bytes = s.shell.bytes();
    });
    const std::string& type = in.info.voxel_type;
    const std::size_t width = type == "uint8" ? 1 : (type == "float" ? 4 : 2);
    out.volume_bytes = in.voxels.grid.voxel_count() * width;
    out.build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return out;
}

/// What `shellrt info` says of a saved scene.
struct scene_info {
    shell::grid grid;
    std::string layout;
    std::size_t regions = 0;
    double voxels_per_region = 0.0;
    std::size_t structure_bytes = 0;
    float min = 0.0f, max = 0.0f; ///< of the region values
};

inline scene_info read_scene_info(const std::string& path) {
    scene_info out;
    out.layout = io::layout_name(io::scene_layout(path));
    detail::with_layout(out.layout, [&](auto tag) {
        const auto s = io::load_scene<density, typename decltype(tag)::type>(path);
        out.grid = s.parts.grid;
        out.regions = s.parts.regions();
        out.voxels_per_region = s.parts.mean_voxels_per_region();
        out.structure_bytes = s.shell.bytes();
        const auto [lo, hi] = std::minmax_element(s.parts.values.begin(), s.parts.values.end());
        out.min = *lo;
        out.max = *hi;
    });
    return out;
}

/// The views a request asks for, in explicit form.
inline std::vector<drr_view> views(const drr_request& q, const grid& g) {
    if (q.explicit_view) return {*q.explicit_view};
    if (q.angles < 1) throw std::invalid_argument("-a needs at least one angle");
    const drr_geometry& base = q.geometry;
    if (!(base.sad > 0.0) || !(base.sid > 0.0))
        throw std::invalid_argument("--sad and --sid must be positive");
    if (!(base.sid > base.sad))
        throw std::invalid_argument("--sid must exceed --sad: the detector lies beyond the "
                                    "isocenter, seen from the source");
    if (!(base.size_mm[0] > 0.0) || !(base.size_mm[1] > 0.0))
        throw std::invalid_argument("-z: the detector size must be positive");
    const double step = q.angle_step < 0.0 ? 360.0 / q.angles : q.angle_step;
    const vec3 axis = shell::detail::unit(base.vup, "--vup must be a non-zero vector");
    std::vector<drr_view> out;
    for (int k = 0; k < q.angles; ++k) {
        drr_geometry view = base;
        view.normal = detail::rotated(base.normal, axis, (q.start_angle + k * step) * pi / 180.0);
        out.push_back(view_of(view, g));
    }
    return out;
}

inline std::string output_name(const drr_request& q, std::size_t view) {
    char index[24];
    std::snprintf(index, sizeof index, "%04zu", view);
    return q.prefix + index + "." + q.format;
}

namespace detail {

/// The planner's estimates, one line each, for --explain.
inline std::vector<std::string> explained(const planner::plan& p, const std::string& backend) {
    std::vector<std::string> lines;
    char line[400];
    if (p.tolerance > 0.0)
        std::snprintf(line, sizeof line,
                      "%s; noise %.3g per voxel: a region value costs a ray %.3g%% (1 sd, p99)",
                      backend.c_str(), p.noise_sigma, 100.0 * p.noise_floor);
    else
        std::snprintf(line, sizeof line, "%s", backend.c_str());
    lines.push_back(line);
    for (const planner::estimate& e : p.compared) {
        const std::string in = e.layout.empty() ? "" : ", " + e.layout + " layout";
        std::snprintf(line, sizeof line,
                      "%s (%s%s): %s%.2f s build + %.2f s trace = %.2f s, %s; %s",
                      e.structure.c_str(), e.criterion.c_str(), in.c_str(),
                      e.feasible ? "" : "not possible: ", e.build_s, e.trace_s, e.total_s(),
                      megabytes(std::uint64_t(e.bytes)).c_str(), e.note.c_str());
        lines.push_back(line);
    }
    return lines;
}

/// The cost model of the backend a run traces on. An OpenCL device other than a GPU (PoCL on
/// the CPU) is weighed at the scalar backend's costs, under its own name.
inline planner::cost_model costs_of(const backend_choice& chosen) {
    const opencl::device_info* device = chosen.smallest_device();
    if (device && device->gpu) return planner::gpu_costs(device->name);
    if (chosen.kind() == backend_kind::simd) return planner::simd_costs(chosen.description());
    planner::cost_model costs = planner::scalar_costs();
    costs.backend = chosen.description();
    return costs;
}

/// Whether a request's partition may differ from its volume: a criterion above 0 or a tolerance.
inline bool lossy_partition(const scene_request& q) {
    return q.criterion > 0.0 || q.tolerance > 0.0;
}

/// A view's line integrals as a PNG shows them: exp(-integral) back to the integral, so that
/// grey is linear in log transmission, as a film's density is in log exposure. Linear in
/// exp(-integral) itself, the body is crowded into the brightest levels (the most attenuated
/// rays differ by thousandths of the transmission): 60 % of the head CT's body pixels came out
/// at 250 or more of 255.
inline std::vector<float> shown_integrals(const std::vector<float>& image, bool exponential) {
    std::vector<float> out = image;
    if (exponential)
        for (float& p : out) p = -std::log(p);
    return out;
}

/// The integrals a view's PNG spreads over its grey levels when --window does not fix them: the
/// 1st to the 99th percentile of its body pixels (integral at least a tenth of the view's
/// largest, as for --tolerance), so that neither the air nor a few extreme pixels take up the
/// levels. A view without such a body (raw HU, whose integrals through air are negative), or
/// with a body of one value, is windowed over its range.
inline std::array<double, 2> auto_window(const std::vector<float>& integrals) {
    std::vector<float> values;
    values.reserve(integrals.size());
    for (float p : integrals)
        if (std::isfinite(p)) values.push_back(p);
    if (values.empty()) return {0.0, 0.0};
    const auto [lo, hi] = std::minmax_element(values.begin(), values.end());
    const std::array<double, 2> range{*lo, *hi};
    if (!(*hi > 0.0f)) return range;
    const float edge = 0.1f * *hi;
    values.erase(std::remove_if(values.begin(), values.end(), [&](float p) { return p < edge; }),
                 values.end());
    const auto percentile = [&](double fraction) {
        const auto at = values.begin() + std::ptrdiff_t(fraction * double(values.size() - 1));
        std::nth_element(values.begin(), at, values.end());
        return double(*at);
    };
    const std::array<double, 2> body{percentile(0.01), percentile(0.99)};
    return body[1] > body[0] ? body : range;
}

/// A view's PNG: its integrals (shown_integrals) from window[0] to window[1] (auto_window
/// without one) linearly over 0..255, clamped beyond: air dark, bone bright, with -e or without.
inline std::vector<std::uint8_t>
png_pixels(const std::vector<float>& image, bool exponential,
           const std::optional<std::array<double, 2>>& window = {}) {
    const std::vector<float> integrals = shown_integrals(image, exponential);
    const std::array<double, 2> w = window ? *window : auto_window(integrals);
    return io::windowed(integrals, float(w[0]), float(w[1]));
}

/// Whether a request names its partition (--partitioner, --threshold, --max-deviation): then
/// `auto` means the Shell over it.
inline bool asks_partition(const scene_request& q) {
    return q.criterion_given || q.criterion > 0.0;
}

/// Refuses what a tolerance cannot be combined with, before any work.
inline void check_tolerance(const scene_request& q, bool scene_input) {
    if (!(q.tolerance >= 0.0 && q.tolerance < 1.0))
        throw std::invalid_argument("--tolerance must be at least 0 and below 1 (0.005 is 0.5 %)");
    if (scene_input && q.criterion_given)
        throw std::invalid_argument("--partitioner, --threshold and --max-deviation build a "
                                    "partition; a saved scene has its own");
    if (q.tolerance == 0.0) return;
    if (scene_input)
        throw std::invalid_argument("a saved scene holds no CT to verify --tolerance against: "
                                    "give the CT instead");
    if (q.criterion_given)
        throw std::invalid_argument("--tolerance chooses the partition itself (BSP, calibrated "
                                    "on exact rays): drop --partitioner, --threshold and "
                                    "--max-deviation");
}

/// The planner's request for a command's tolerance and its check.
inline planner::request planner_request(const scene_request& q) {
    planner::request r;
    r.tolerance = q.tolerance;
    r.check = q.check;
    r.max_memory = q.max_memory;
    r.samples_per_view = q.samples_per_view;
    r.seed = q.seed;
    return r;
}

/// The partition a Shell or Kd-rope of a volume is built on: calibrated to the tolerance, the
/// lossless BSP the planner estimated, or the request's own; with each region's largest deviation
/// from its value where it is lossy (the certified bound's values, certify.hpp).
inline planner::calibrated_partition partition_for(const scene_request& q, const volume<float>& v,
                                                   double criterion, bool planned,
                                                   const std::vector<planner::ray_sample>& samples,
                                                   accuracy_report& report_to) {
    namespace p = partitioners;
    if (q.tolerance > 0.0) {
        const planner::request r = planner_request(q);
        planner::calibrated_partition c =
            planner::calibrate(v, samples, r, planner::starting_deviation(v, q.tolerance, q.check));
        char text[200];
        std::snprintf(text, sizeof text,
                      "BSP max-deviation %.3g, calibrated on exact rays (%d partition%s tried)%s",
                      c.max_deviation, c.partitions, c.partitions == 1 ? "" : "s",
                      c.held ? "" : ": none held, the finest is retraced where it must be");
        report_to.partition = text;
        return c;
    }
    planner::calibrated_partition c;
    if (planned) {
        c.regions = p::bsp(p::max_deviation(0.0)).partition_tree(v);
        report_to.partition = "BSP lossless";
    } else {
        scene_request scaled = q;
        scaled.criterion = criterion;
        c.regions = partition(scaled, v);
        report_to.partition = q.partitioner + (q.bounded ? " max-deviation " : " std-dev ") +
                              std::to_string(q.criterion);
    }
    c.parts = make_partition<density>(v, c.regions.boxes);
    if (lossy_partition(q)) c.deviations = planner::region_deviations(v, c.parts);
    return c;
}

/// Whether a sample's relative error means something: its exact integrals reach above 0 (raw HU
/// through air do not). Without a tolerance an unmeasurable view counts no body rays; with one,
/// relative_error refuses it.
inline bool measurable(const planner::ray_sample& sample, double tolerance) {
    return tolerance > 0.0 ||
           std::any_of(sample.exact.begin(), sample.exact.end(), [](float x) { return x > 0.0f; });
}

/// The sampled pixels of an image against their exact values; refuses an image beyond the
/// tolerance, naming `what` (a view, or the rays of trace).
inline ray_error measured(const std::vector<float>& image, const planner::ray_sample& sample,
                          double tolerance, const std::string& what) {
    const ray_error e = measurable(sample, tolerance)
                            ? planner::image_error(image, sample)
                            : ray_error{0.0, 0.0, 0, sample.indices.size()};
    if (tolerance > 0.0 && e.worst > tolerance) {
        char text[200];
        std::snprintf(text, sizeof text,
                      "%s: sampled body rays up to %.3g%% off, beyond the tolerance %.3g%%; "
                      "not written",
                      what.c_str(), 100.0 * e.worst, 100.0 * tolerance);
        throw std::runtime_error(text);
    }
    return e;
}

/// run_drr's work once the Shell layout is fixed: read, plan, build (planned and checked against
/// the limits first), trace every view, measure a lossy result on each view's exact samples.
template <shell_layout L>
void trace_views(const drr_request& q, bool scene_input, drr_summary& summary,
                 const progress_report& progress) {
    // A saved scene carries its partition (values converted when it was built); a volume is
    // partitioned here.
    auto phase = clock::now();
    std::optional<io::saved_scene<density, L>> scene;
    volume<float> v;
    double criterion = 0.0;
    report(progress, "reading " + q.volume);
    if (scene_input) {
        if (q.hu_conversion == "linear")
            throw std::invalid_argument("a scene's values were converted when it was built: drop "
                                        "--hu-conversion with a scene");
        scene = io::load_scene<density, L>(q.volume);
        v = volume<float>(scene->parts.grid);
        for (std::size_t id = 0; id < scene->parts.boxes.size(); ++id)
            for_each_voxel(scene->parts.boxes[id],
                           [&](const index3& p) { v.at(p) = scene->parts.values[id]; });
    } else {
        converted_volume c = read_converted(q);
        v = std::move(c.in.voxels);
        criterion = c.criterion;
        summary.note = c.note;
    }
    summary.read_s = seconds_since(phase);
    const std::vector<drr_view> all = views(q, v.grid);
    for (const drr_view& view : all) require_outside(v.grid, view);

    // One device or several (--device all, all:TEXT, or a list): each view's rays are spread
    // over them. The structure must fit the smallest.
    const backend_choice chosen(parse_backend(q.backend), q.device, nullptr,
                                shellrt::widest_packet_walks());
    // A float backend names what it runs on (the devices, the simd backend's instruction set).
    if (chosen.kind() != backend_kind::scalar) summary.device = chosen.description();
    const opencl::device_info* device = chosen.smallest_device();

    // The structure, asked for or planned. The planner, and any lossy partition, need each
    // view's lattice of pixels traced exactly.
    phase = clock::now();
    std::string structure = q.structure;
    if (structure == "auto" && (scene || asks_partition(q))) {
        structure = "shell";
        summary.plan = scene ? "the scene's Shell" : "Shell over the partition asked for";
    }
    std::optional<dda_structure<density>> exact;
    std::vector<planner::ray_sample> samples;
    if (!scene && (structure == "auto" || (structure != "dda" && lossy_partition(q)))) {
        report(progress, "tracing a lattice of each view's pixels exactly");
        exact = build_dda(v);
        // The planner needs a few rays of each view; a lossy partition is calibrated and
        // measured on many.
        samples =
            planner::sample_views(*exact, all, structure == "auto" ? 256 : q.samples_per_view);
    }
    const bool planned = structure == "auto";
    std::size_t rays = 0;
    for (const drr_view& view : all) rays += std::size_t(view.resolution[0]) * view.resolution[1];
    const planner::cost_model costs = costs_of(chosen);
    std::optional<planner::plan> plan;
    if (planned) {
        plan = planner::choose(v, *exact, samples, rays, planner_request(q), costs);
        structure = plan->structure;
        summary.plan = plan->why;
        summary.explain = explained(*plan, costs.backend);
        if (structure != "dda" && lossy_partition(q))
            samples = planner::sample_views(*exact, all, q.samples_per_view);
    }
    summary.structure = structure;
    summary.tolerance = q.tolerance;
    summary.plan_s = seconds_since(phase);

    phase = clock::now();
    // Each tracer owns its structure on the backend.
    planner::tracer trace, bound, retrace;
    std::vector<planner::ray_sample> verify;
    auto on_backend = [&](auto built) -> planner::tracer {
        using S = decltype(built);
        auto on =
            std::make_shared<placed<S>>(chosen.place(std::make_shared<const S>(std::move(built))));
        return [on](std::span<const ray> r) { return on->path_integrals(r); };
    };
    auto serve = [&](auto built) {
        summary.structure_bytes = built.bytes();
        trace = on_backend(std::move(built));
    };
    // A certified tolerance's bound: the same structure over the regions' deviations.
    auto serve_bound = [&](auto built, const std::string& what) {
        check_fits(what + " and " + what + " of its certified bound",
                   summary.structure_bytes + built.bytes(), q, device);
        summary.bound_bytes = built.bytes();
        bound = on_backend(std::move(built));
    };
    report(progress, "building the " + structure + " structure");
    if (structure == "dda") {
        summary.regions = v.grid.voxel_count();
        check_fits("the 3D-DDA grid", v.grid.voxel_count() * sizeof(std::uint32_t), q, device);
        serve(exact ? std::move(*exact) : build_dda(v));
    } else if (scene) {
        summary.regions = scene->parts.regions();
        summary.voxels_per_region = scene->parts.mean_voxels_per_region();
        if (structure == "shell") {
            check_fits("the scene's Shell", scene->shell.bytes(), q, device);
            summary.layout = L::name;
            serve(std::move(scene->shell));
        } else {
            serve(build_kdrope(scene->parts, scene->tree));
        }
    } else {
        planner::calibrated_partition c = partition_for(q, v, criterion, planned, samples, summary);
        const shell::partition<density>& parts = c.parts;
        summary.regions = parts.regions();
        summary.voxels_per_region = parts.mean_voxels_per_region();
        // A certified tolerance walks the bound beside the image; any lossy partition states the
        // largest deviation of a voxel from its region's value.
        const bool certified = q.tolerance > 0.0 && q.check == planner::tolerance_check::certified;
        if (!c.deviations.empty())
            summary.max_deviation = *std::max_element(c.deviations.begin(), c.deviations.end());
        if (structure == "shell") {
            with_fitting_layout(
                parts, q, device, summary.explain,
                [&](auto tag, const auto& p) {
                    using M = typename decltype(tag)::type;
                    shell_structure<density, M> built = build_shell<density, M>(parts, p);
                    if (plan)
                        planner::recheck(*plan, built, samples, costs, certified ? 2.0 : 1.0,
                                         certified ? c.unproved : 0.0);
                    if (plan && plan->structure == "dda") {
                        structure = summary.structure = "dda";
                        summary.plan = plan->why;
                        summary.regions = v.grid.voxel_count();
                        summary.voxels_per_region = 1.0;
                        serve(std::move(*exact));
                        exact.reset();
                    } else {
                        summary.layout = M::name;
                        serve(std::move(built));
                        if (certified)
                            serve_bound(
                                build_shell<density, M>(planner::revalued(parts, c.deviations)),
                                "the Shell");
                    }
                },
                certified ? 2 : 1);
        } else {
            serve(build_kdrope(parts, c.regions.tree));
            if (certified)
                serve_bound(build_kdrope(planner::revalued(parts, c.deviations), c.regions.tree),
                            "the Kd-rope");
        }
        // A lossy image is measured on random exact rays drawn apart from the calibration's
        // lattice, traced through the exact DDA before it goes to the backend, where it retraces
        // the pixels a certified bound does not prove.
        if (exact && structure != "dda")
            verify = planner::random_samples(*exact, all, q.verify_per_view, q.seed);
        if (certified) retrace = on_backend(exact ? std::move(*exact) : build_dda(v));
    }
    summary.build_s = seconds_since(phase);

    summary.measured = structure != "dda" && !samples.empty();
    summary.bounded = bool(bound);
    summary.check = q.check;
    summary.seed = q.seed;
    for (std::size_t k = 0; k < all.size(); ++k) {
        const drr_view& view = all[k];
        const std::vector<ray> rays = drr_rays(view);
        const auto traced = clock::now();
        std::vector<float> image = trace(rays);
        if (bound)
            summary.certificate.add(
                planner::certify(image, bound(rays), rays, q.tolerance, retrace));
        summary.trace_s += seconds_since(traced);
        summary.rays += rays.size();
        if (summary.measured)
            summary.error.add(measured(
                image, verify[k], q.check == planner::tolerance_check::sampled ? q.tolerance : 0.0,
                "view " + std::to_string(k)));
        if (q.exponential)
            for (float& p : image) p = std::exp(-p);
        const int w = view.resolution[0], h = view.resolution[1];
        const std::string& file = summary.files[k];
        if (q.format == "raw") {
            io::write_raw(file, w, h, image.data());
        } else if (q.format == "mha") {
            const double du =
                std::sqrt(view.u[0] * view.u[0] + view.u[1] * view.u[1] + view.u[2] * view.u[2]);
            const double dv =
                std::sqrt(view.v[0] * view.v[0] + view.v[1] * view.v[1] + view.v[2] * view.v[2]);
            io::write_mha_2d(file, w, h, {du, dv}, image.data());
        } else {
            io::write_png(file, w, h, png_pixels(image, q.exponential, q.window));
        }
        report(progress, "view " + std::to_string(k + 1) + "/" + std::to_string(all.size()));
    }
}

/// This machine's physical memory in bytes; 0 where the system does not say.
inline std::uint64_t physical_memory() {
    const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGESIZE);
    return pages > 0 && page > 0 ? std::uint64_t(pages) * std::uint64_t(page) : 0;
}

/// "680.0 GB (680000000000 bytes)", "6800 bytes"; in double, as a request's estimate may pass
/// 2^64 bytes.
inline std::string bytes_text(double bytes) {
    char text[80];
    if (bytes >= 1e9)
        std::snprintf(text, sizeof text, "%.1f GB (%.0f bytes)", bytes / 1e9, bytes);
    else if (bytes >= 1e6)
        std::snprintf(text, sizeof text, "%.1f MB (%.0f bytes)", bytes / 1e6, bytes);
    else
        std::snprintf(text, sizeof text, "%.0f bytes", bytes);
    return text;
}

/// Refuses, before anything is read, what a request would hold at once (`bytes`, described by
/// `what`) beyond --max-memory or beyond this machine's memory: a run that cannot fit would
/// otherwise fail with std::bad_alloc after reading the volume, or be killed.
inline void check_request_fits(const std::string& what, double bytes, const scene_request& q) {
    if (q.max_memory && bytes > double(q.max_memory))
        throw std::invalid_argument(what + " would need " + bytes_text(bytes) +
                                    ", more than --max-memory " + bytes_text(double(q.max_memory)));
    const std::uint64_t machine = physical_memory();
    if (machine && bytes > double(machine))
        throw std::invalid_argument(what + " would need " + bytes_text(bytes) +
                                    ", more than this machine's memory of " +
                                    bytes_text(double(machine)));
}

/// Bytes a DRR request holds at once, from its options alone: for every view its geometry, its
/// file name and at most samples_per_view exact samples (ray, index, integral), and for the view
/// in flight its rays, the backend's records of them (the float backends take rays to the grid's
/// index space), its image and, for a PNG, its 8-bit pixels, its integrals and the window's
/// copy of its body values. In double: pixel counts multiply past 2^64.
inline double drr_request_bytes(const drr_request& q, std::size_t views) {
    const auto [w, h] = q.explicit_view ? q.explicit_view->resolution : q.geometry.resolution;
    const double pixels = double(std::max(w, 0)) * double(std::max(h, 0));
    double per_pixel = sizeof(ray) + sizeof(float);
    if (q.backend != "scalar") per_pixel += sizeof(shell_ray_record);
    if (q.format == "png") per_pixel += sizeof(std::uint8_t) + 2 * sizeof(float);
    const double samples = std::min(pixels, double(q.samples_per_view));
    const double name = double(output_name(q, 0).size());
    const double per_view = sizeof(drr_view) + sizeof(std::string) + name +
                            samples * (sizeof(ray) + sizeof(std::uint32_t) + sizeof(float));
    return pixels * per_pixel + double(views) * per_view;
}

} // namespace detail

/// Runs the whole command.
inline drr_summary run_drr(const drr_request& q, const progress_report& progress = {}) {
    if (q.format != "raw" && q.format != "mha" && q.format != "png")
        throw std::invalid_argument("unknown output format " + q.format + " (raw, mha or png)");
    if (q.structure != "auto" && q.structure != "shell" && q.structure != "kdrope" &&
        q.structure != "dda")
        throw std::invalid_argument("unknown structure " + q.structure +
                                    " (auto, shell, kdrope or dda)");
    parse_backend(q.backend);
    detail::require_input(q.volume);
    const bool scene_input = detail::is_scene(q.volume);
    detail::check_tolerance(q, scene_input);
    if (q.window && q.format != "png")
        throw std::invalid_argument("--window sets a PNG's grey levels: add -t png");
    if (q.window && !((*q.window)[0] < (*q.window)[1] && std::isfinite((*q.window)[0]) &&
                      std::isfinite((*q.window)[1])))
        throw std::invalid_argument("--window needs LO below HI, both finite");
    if (q.prefix.empty())
        throw std::invalid_argument("-O: the output prefix is empty (outputs are PREFIX0000.EXT; "
                                    "-O views/drr- writes views/drr-0000." +
                                    q.format + ")");

    // The request's size next, then the outputs: nothing is read or computed for a run that
    // could not hold or write its images.
    const std::size_t count = q.explicit_view ? 1 : std::size_t(std::max(q.angles, 1));
    const auto [w, h] = q.explicit_view ? q.explicit_view->resolution : q.geometry.resolution;
    detail::check_request_fits(std::to_string(count) + (count == 1 ? " view" : " views") + " of " +
                                   std::to_string(w) + " x " + std::to_string(h) + " pixels",
                               detail::drr_request_bytes(q, count), q);
    drr_summary summary;
    for (std::size_t k = 0; k < count; ++k) {
        summary.files.push_back(output_name(q, k));
        io::check_writable(summary.files.back(), q.force);
    }
    // A scene's layout is its own; a volume's is chosen once it is partitioned
    // (with_fitting_layout), so its walk is instantiated once, not per layout.
    const std::string layout = detail::layout_for(q, scene_input);
    detail::with_layout(scene_input ? layout : std::string(paper_layout::name), [&](auto tag) {
        detail::trace_views<typename decltype(tag)::type>(q, scene_input, summary, progress);
    });
    return summary;
}

} // namespace shell::rt
