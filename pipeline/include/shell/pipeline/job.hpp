/// The pipeline: the one path from a volume or a saved scene and a typed request to traced rays.
/// A job samples, plans, partitions, builds and places its structure once (its constructor), then
/// traces any ray set through it (trace: integrals, certified and measured, or over a label map's
/// channel volume each ray's per-label lengths, exact; region_lists), so the
/// same job serves a CLI run of many views, a trace of the user's rays and the Python projector
/// of a registration loop that asks for many poses of one CT.
///
///   sample    each planning set's calibration rays traced exactly (the planner's evidence)
///   plan      the exact DDA or a Shell, by the cost model of the backend (shell::planner)
///   partition the request's, the planner's lossless BSP, or one calibrated to the tolerance
///   build     the structure (and a certified tolerance's bound), sized against the limits first
///   place     on the backend the request chose (backend_choice)
///   trace     each set's rays; certify (a certified tolerance) and measure (any lossy result)
///
/// Front ends (tools/shellrt, python/src) parse names into the request, read inputs, write
/// outputs; none of them runs a step of its own.
#pragma once

#include "shell/backends/choice.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/io/scene_file.hpp"
#include "shell/partitioners/bsp.hpp"
#include "shell/partitioners/kdtree.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/partitioners/voxels.hpp"
#include "shell/pipeline/choices.hpp"
#include "shell/pipeline/fit.hpp"
#include "shell/pipeline/ray_set.hpp"
#include "shell/planner/certify.hpp"
#include "shell/planner/drr_planner.hpp"
#include "shell/shell.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <variant>
#include <vector>

namespace shell::pipeline {

template <class>
struct scenes_of;
template <class... L>
struct scenes_of<layout_list<L...>> {
    using type = std::variant<io::saved_scene<density, L>...>;
};
/// A saved scene (partition, split tree, Shell) in any of the layouts.
using any_scene = scenes_of<layouts>::type;

template <class List>
struct label_scenes_of;
template <class... L>
struct label_scenes_of<layout_list<L...>> {
    using type = std::variant<io::saved_scene<label, L>...>;
};
/// A saved label scene (a label map's lossless partition, its channels' labels, split tree and
/// Shell) in any of the layouts.
using any_label_scene = label_scenes_of<layouts>::type;

/// A scene's largest |voxel - region value| (0: lossless); NaN where its file does not record it.
template <shell_layout L>
double max_deviation(const io::saved_scene<density, L>& s) {
    return s.deviations.empty()
               ? std::numeric_limits<double>::quiet_NaN()
               : double(*std::max_element(s.deviations.begin(), s.deviations.end()));
}

/// What a long run tells a terminal: each phase's name as it starts, and how many of its items
/// (views) are done; either may be empty.
struct progress_report {
    std::function<void(const std::string&)> phase;
    std::function<void(std::size_t done, std::size_t total)> count;
};

inline void report_phase(const progress_report& progress, const std::string& phase) {
    if (progress.phase) progress.phase(phase);
}

inline void report_count(const progress_report& progress, std::size_t done, std::size_t total) {
    if (progress.count) progress.count(done, total);
}

using clock = std::chrono::steady_clock;

inline double seconds_since(clock::time_point start) {
    return std::chrono::duration<double>(clock::now() - start).count();
}

/// What a job chose and built, and what its traces proved and measured.
struct report {
    structure_kind structure = structure_kind::dda; ///< what traces: dda, shell or kdrope
    std::string plan;                               ///< why, when planned; else empty
    std::vector<std::string> explain;               ///< the planner's estimates, one line each
    std::string partition;                          ///< the criterion the partition was built with
    std::string layout;                             ///< Shell's, when the structure is Shell
    double tolerance = 0.0;
    tolerance_check check = tolerance_check::certified;
    std::uint64_t seed = 1; ///< of the random rays `error` is measured on
    bool measured = false;  ///< whether `error` is measured (a lossy result's integrals)
    ray_error error;        ///< over random body rays, drawn apart from the calibration's
    /// Whether `certificate` is there (a certified tolerance): every body pixel within it.
    bool bounded = false;
    planner::certification certificate;
    /// A lossy partition: the largest |voxel - region value|, so a ray is off by at most that
    /// times its chord through the volume; 0 for an exact result, NaN for a scene whose file
    /// does not record it (saved before version 3 of the scene file).
    double max_deviation = 0.0;
    std::size_t regions = 0; ///< of the partition (voxels for the DDA)
    double voxels_per_region = 1.0;
    std::size_t structure_bytes = 0;
    std::size_t bound_bytes = 0; ///< of the certified bound's structure, beside it
    double plan_s = 0.0;         ///< exact samples and the planner
    double build_s = 0.0;        ///< partition and structure (and its upload)
    double trace_s = 0.0;        ///< the traces (with certification's retrace)
    double verify_s = 0.0;       ///< tracing the measurement's rays exactly
    std::size_t rays = 0;        ///< traced
};

/// One set's integrals, with what certifying and measuring them found.
struct traced {
    std::vector<float> values;
    ray_error error; ///< measured (report::measured), else empty
    planner::certification certificate;
    double trace_s = 0.0, verify_s = 0.0;
};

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

/// The partition tree the request names, of `v`.
inline hierarchical_partition partition_tree(const request& q, const volume<float>& v) {
    namespace p = partitioners;
    auto with = [&](auto make) {
        return q.bounded ? make(p::max_deviation(q.criterion))
                         : make(p::std_dev_threshold(q.criterion));
    };
    switch (q.partitioner) {
    case partitioner_kind::octree:
        return with([&](auto c) { return p::octree(c).partition_tree(v); });
    case partitioner_kind::kdtree:
        return with([&](auto c) { return p::kdtree(c).partition_tree(v); });
    case partitioner_kind::bsp:
        return with([&](auto c) { return p::bsp(c).partition_tree(v); });
    case partitioner_kind::voxels:
        return p::voxels{}.partition_tree(v);
    }
    throw std::logic_error("a partitioner without a partition");
}

/// The sampled pixels of integrals against their exact values; refuses integrals beyond
/// `tolerance` (0: none), naming `what` (a view, or the rays). A sample whose exact integrals
/// nowhere reach above 0 (raw HU through air) counts no body rays without a tolerance;
/// relative_error refuses it with one.
inline ray_error measured(std::span<const float> values, const planner::ray_sample& sample,
                          double tolerance, const std::string& what) {
    const bool measurable = tolerance > 0.0 || std::any_of(sample.exact.begin(), sample.exact.end(),
                                                           [](float x) { return x > 0.0f; });
    const ray_error e = measurable ? planner::image_error(values, sample)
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

class job {
  public:
    /// A volume (its values as integrated; the request's criterion in their units), planned on
    /// `planning` for `expected_rays` rays in all. The volume is read only here.
    job(const volume<float>& v, std::span<const ray_set> planning, std::size_t expected_rays,
        const request& q, backend_choice on, const progress_report& progress = {})
        : q_(q), on_(std::move(on)) {
        prepare(&v, nullptr, planning, expected_rays, progress);
    }
    /// A saved scene: its Shell, a Kd-rope over its split tree, or the DDA over its region values.
    job(std::shared_ptr<const any_scene> scene, const request& q, backend_choice on,
        const progress_report& progress = {})
        : q_(q), on_(std::move(on)), scene_(std::move(scene)) {
        prepare(nullptr, scene_.get(), {}, 0, progress);
    }

    /// A saved label scene: label lengths in its channels, through its Shell, a Kd-rope over its
    /// split tree, or the DDA over its regions' channels.
    job(std::shared_ptr<const any_label_scene> scene, const request& q, backend_choice on,
        const progress_report& progress = {});

    /// What was chosen and built (no trace's results: those come with each trace).
    const report& chosen() const { return chosen_; }
    /// The 3D-DDA it traces with, on its backend (shared: another walk of the same voxels, such
    /// as per-label DRRs', needs no copy of it), or null where it traces another structure or
    /// label lengths.
    const std::shared_ptr<placed<dda_structure<density>>>& traced_dda() const { return dda_; }

    /// Bytes of what it traces with (a certified bound's structure too), and of the exact DDA it
    /// keeps to measure lossy results.
    std::size_t bytes() const {
        const bool kept = exact_ && chosen_.structure != structure_kind::dda;
        return chosen_.structure_bytes + chosen_.bound_bytes + (kept ? exact_->bytes() : 0);
    }

    /// The set's path integrals: certified (a certified tolerance: every body ray within it)
    /// and measured on random exact rays of its own (a lossy result), refused beyond a sampled
    /// tolerance naming `what`.
    traced trace(const ray_set& set, const std::string& what) const {
        traced out;
        std::vector<ray> storage;
        const std::span<const ray> rays = set.rays(storage);
        const auto start = clock::now();
        out.values = trace_(rays);
        if (bound_)
            out.certificate =
                planner::certify(out.values, bound_(rays), rays, q_.tolerance, retrace_);
        out.trace_s = seconds_since(start);
        if (chosen_.measured) {
            const auto verifying = clock::now();
            const planner::ray_sample sample =
                exact_sample(*exact_, set, set.verification(q_.verify_per_view, q_.seed));
            out.verify_s = seconds_since(verifying);
            out.error = measured(out.values, sample,
                                 q_.check == tolerance_check::sampled ? q_.tolerance : 0.0, what);
        }
        return out;
    }

    /// The set's region lists (a lossy partition's regions are what they are: nothing measured).
    std::vector<std::vector<region_segment>> region_lists(const ray_set& set) const {
        std::vector<ray> storage;
        return lists_(set.rays(storage));
    }

  private:
    using lister = std::function<std::vector<std::vector<region_segment>>(std::span<const ray>)>;

    /// The structure on the backend, as the job traces it: path integrals, or over a label
    /// attribute the request's channels of label lengths.
    template <class S>
    planner::tracer placed_tracer(std::shared_ptr<const S> s, lister* lists = nullptr,
                                  std::shared_ptr<placed<S>>* held = nullptr) const {
        auto on = std::make_shared<placed<S>>(on_.place(std::move(s)));
        if (lists) *lists = [on](std::span<const ray> r) { return on->region_lists(r); };
        if (held) *held = on;
        if constexpr (std::is_same_v<typename S::attribute_type, label>)
            return [on, channels = q_.channels](std::span<const ray> r) {
                return on->label_lengths(r, channels);
            };
        else
            return [on](std::span<const ray> r) { return on->path_integrals(r); };
    }
    template <class S>
    void serve(std::shared_ptr<const S> s) {
        chosen_.structure_bytes = s->bytes();
        std::shared_ptr<placed<S>> held;
        trace_ = placed_tracer(std::move(s), &lists_, &held);
        if constexpr (std::is_same_v<S, dda_structure<density>>) dda_ = std::move(held);
    }
    /// A saved scene's own Shell, aliased (`owner` holds the scene, which outlives every trace:
    /// no copy of the Shell), or a Kd-rope over its split tree.
    template <class Scene>
    void serve_scene(const Scene& s, std::shared_ptr<const void> owner, structure_kind structure,
                     const opencl::device_info* device) {
        chosen_.regions = s.parts.regions();
        chosen_.voxels_per_region = s.parts.mean_voxels_per_region();
        using S = std::decay_t<decltype(s.shell)>;
        if (structure == structure_kind::shell) {
            check_fits("the scene's Shell", s.shell.bytes(), q_.max_memory, device);
            chosen_.layout = S::layout_type::name;
            serve(std::shared_ptr<const S>(std::move(owner), &s.shell));
        } else {
            serve(std::make_shared<const kdrope_structure<typename S::attribute_type>>(
                build_kdrope(s.parts, s.tree)));
        }
    }
    /// A certified tolerance's bound: the same structure over the regions' deviations.
    template <class S>
    void serve_bound(S built, const std::string& what, const opencl::device_info* device) {
        check_fits(what + " and " + what + " of its certified bound",
                   chosen_.structure_bytes + built.bytes(), q_.max_memory, device);
        chosen_.bound_bytes = built.bytes();
        bound_ = placed_tracer(std::make_shared<const S>(std::move(built)));
    }

    /// The partition a Shell or Kd-rope of a volume is built on: calibrated to the tolerance, the
    /// lossless BSP the planner estimated, or the request's own; with each region's largest
    /// deviation from its value where it is lossy (the certified bound's values).
    planner::calibrated_partition partition_for(const volume<float>& v, bool planned,
                                                const std::vector<planner::ray_sample>& samples,
                                                const planner::plan* plan) {
        namespace p = partitioners;
        if (plan && plan->lossless) {
            // A piecewise-constant volume's lossless BSP, made and counted by the planner: exact,
            // so it keeps any tolerance without a calibration or a bound.
            planner::calibrated_partition c;
            c.regions = *plan->lossless;
            c.parts = make_partition<density>(v, c.regions.boxes);
            chosen_.partition = "BSP lossless (piecewise constant: exact at any tolerance)";
            return c;
        }
        if (q_.tolerance > 0.0) {
            planner::calibrated_partition c =
                planner::calibrate(v, samples, q_.planner_request(),
                                   planner::starting_deviation(v, q_.tolerance, q_.check));
            char text[200];
            std::snprintf(text, sizeof text,
                          "BSP max-deviation %.3g, calibrated on exact rays (%d partition%s "
                          "tried)%s",
                          c.max_deviation, c.partitions, c.partitions == 1 ? "" : "s",
                          c.held ? "" : ": none held, the finest is retraced where it must be");
            chosen_.partition = text;
            return c;
        }
        planner::calibrated_partition c;
        if (planned) {
            c.regions = p::bsp(p::max_deviation(0.0)).partition_tree(v);
            chosen_.partition = "BSP lossless";
        } else {
            c.regions = partition_tree(q_, v);
            chosen_.partition = std::string(name(q_.partitioner)) +
                                (q_.bounded ? " max-deviation " : " std-dev ") +
                                std::to_string(q_.stated_criterion);
        }
        c.parts = make_partition<density>(v, c.regions.boxes);
        if (q_.lossy()) c.deviations = planner::region_deviations(v, c.parts);
        return c;
    }

    void prepare(const volume<float>* v, const any_scene* scene, std::span<const ray_set> sets,
                 std::size_t expected_rays, const progress_report& progress);

    request q_;
    backend_choice on_;
    std::shared_ptr<const any_scene> scene_;
    std::shared_ptr<const any_label_scene> label_scene_;
    std::shared_ptr<const dda_structure<density>> exact_; ///< the oracle of measurements
    std::shared_ptr<placed<dda_structure<density>>> dda_; ///< what traces, where it is the DDA
    planner::tracer trace_;
    planner::tracer bound_;   ///< certified check: the bound's structure
    planner::tracer retrace_; ///< certified check: the exact DDA on the backend
    lister lists_;
    report chosen_;
};

inline void job::prepare(const volume<float>* v, const any_scene* scene,
                         std::span<const ray_set> sets, std::size_t expected_rays,
                         const progress_report& progress) {
    const request& q = q_;
    report& r = chosen_;
    r.tolerance = q.tolerance;
    r.check = q.check;
    r.seed = q.seed;
    const opencl::device_info* device = on_.smallest_device();
    const planner::cost_model costs = costs_of(on_, q);

    // The structure, asked for or planned. The planner, and any lossy partition, need each set's
    // calibration rays traced exactly.
    auto phase = clock::now();
    structure_kind structure = q.structure;
    if (structure == structure_kind::automatic && (scene || q.names_partition())) {
        structure = structure_kind::shell;
        r.plan = scene ? "the scene's Shell" : "Shell over the partition asked for";
    }
    // A scene's values are its regions' (any structure traces them): off the volume's voxels by
    // at most what the file records.
    if (scene) r.max_deviation = std::visit([](const auto& s) { return max_deviation(s); }, *scene);
    std::shared_ptr<const dda_structure<density>> exact;
    std::vector<planner::ray_sample> samples;
    auto sample = [&](std::size_t count) {
        samples.clear();
        for (const ray_set& set : sets)
            samples.push_back(exact_sample(*exact, set, set.calibration(count, q.seed)));
    };
    if (v && (structure == structure_kind::automatic ||
              (structure != structure_kind::dda && q.lossy()))) {
        report_phase(progress, "tracing each ray set's calibration rays exactly");
        exact = std::make_shared<const dda_structure<density>>(build_dda(*v));
        sample(structure == structure_kind::automatic ? q.planning_rays : q.samples_per_view);
    }
    const bool planned = structure == structure_kind::automatic;
    std::optional<planner::plan> plan;
    if (planned) {
        plan = planner::choose(*v, *exact, samples, expected_rays, q.planner_request(), costs);
        structure = plan->structure;
        r.plan = plan->why;
        r.explain = explained(*plan, costs.backend);
        if (structure != structure_kind::dda && q.lossy() && q.planning_rays != q.samples_per_view)
            sample(q.samples_per_view);
    }
    r.structure = structure;
    r.plan_s = seconds_since(phase);

    phase = clock::now();
    report_phase(progress, std::string("building the ") + name(structure) + " structure");
    // A lossless partition needs no bound: nothing is left to certify.
    const bool certified = q.tolerance > 0.0 && q.check == tolerance_check::certified &&
                           q.query == query_kind::integrals && !(plan && plan->lossless);
    auto use_dda = [&] {
        const grid& g =
            v ? v->grid : std::visit([](const auto& s) { return s.parts.grid; }, *scene);
        r.structure = structure_kind::dda;
        r.regions = g.voxel_count();
        r.voxels_per_region = 1.0;
        r.layout.clear();
        check_fits("the 3D-DDA grid", g.voxel_count() * sizeof(std::uint32_t), q.max_memory,
                   device);
        if (q.channels) {
            serve(std::make_shared<const dda_structure<label>>(build_dda<label>(*v)));
            return;
        }
        if (!exact)
            exact = std::make_shared<const dda_structure<density>>(build_dda(
                v ? *v
                  : std::visit(
                        [](const auto& s) { return planner::painted(s.parts, s.parts.values); },
                        *scene)));
        serve(exact);
    };
    if (structure == structure_kind::dda) {
        use_dda();
    } else if (scene) {
        std::visit([&](const auto& s) { serve_scene(s, scene_, structure, device); }, *scene);
    } else {
        planner::calibrated_partition c =
            partition_for(*v, planned, samples, plan ? &*plan : nullptr);
        const shell::partition<density>& parts = c.parts;
        r.regions = parts.regions();
        r.voxels_per_region = parts.mean_voxels_per_region();
        // Any lossy partition states the largest deviation of a voxel from its region's value.
        if (!c.deviations.empty())
            r.max_deviation = *std::max_element(c.deviations.begin(), c.deviations.end());
        // Over the values, or (label lengths) over the same regions' labels.
        auto build_over = [&](const auto& over) {
            using A = typename std::decay_t<decltype(over)>::attribute_type;
            if (structure == structure_kind::shell) {
                with_fitting_layout(
                    over, q.layout, q.max_memory, device, r.explain,
                    [&](auto tag, const auto& layout_plan) {
                        using L = typename decltype(tag)::type;
                        shell_structure<A, L> built = build_shell<A, L>(over, layout_plan);
                        // The regions the built Shell makes the sampled rays cross, against the
                        // estimate: the DDA where that traces faster after all.
                        if (plan)
                            planner::recheck(*plan, built, samples, costs, certified ? 2.0 : 1.0,
                                             certified ? c.unproved : 0.0);
                        if (plan && plan->structure == structure_kind::dda) {
                            r.plan = plan->why;
                            use_dda();
                            return;
                        }
                        r.layout = L::name;
                        serve(std::make_shared<const shell_structure<A, L>>(std::move(built)));
                        if (certified)
                            serve_bound(
                                build_shell<density, L>(planner::revalued(parts, c.deviations)),
                                "the Shell", device);
                    },
                    certified ? 2 : 1);
            } else {
                serve(std::make_shared<const kdrope_structure<A>>(
                    build_kdrope(over, c.regions.tree)));
                if (certified)
                    serve_bound(
                        build_kdrope(planner::revalued(parts, c.deviations), c.regions.tree),
                        "the Kd-rope", device);
            }
        };
        if (q.channels)
            build_over(make_partition<label>(*v, c.regions.boxes));
        else
            build_over(parts);
        // The exact DDA stays for what a lossy result is measured against, and goes to the
        // backend where a certified bound leaves pixels to retrace.
        if (r.structure != structure_kind::dda && exact && q.channels == 0) exact_ = exact;
        if (bound_)
            retrace_ = placed_tracer(
                exact ? exact : std::make_shared<const dda_structure<density>>(build_dda(*v)));
    }
    r.build_s = seconds_since(phase);
    r.measured = r.structure != structure_kind::dda && !samples.empty() &&
                 q.query == query_kind::integrals && q.channels == 0;
    r.bounded = bool(bound_);
}

inline job::job(std::shared_ptr<const any_label_scene> scene, const request& q, backend_choice on,
                const progress_report& progress)
    : q_(q), on_(std::move(on)), label_scene_(std::move(scene)) {
    report& r = chosen_;
    const opencl::device_info* device = on_.smallest_device();
    std::visit(
        [&](const auto& s) {
            if (s.labels.empty())
                throw std::invalid_argument("the label scene names no channels (saved before "
                                            "version 4 of the scene file): rebuild it");
            q_.channels = std::uint32_t(s.labels.size());
            check_labels(q_, false);
            const auto phase = clock::now();
            r.structure =
                q_.structure == structure_kind::automatic ? structure_kind::shell : q_.structure;
            if (q_.structure == structure_kind::automatic) r.plan = "the scene's Shell";
            report_phase(progress, std::string("building the ") + name(r.structure) + " structure");
            if (r.structure != structure_kind::dda) {
                serve_scene(s, label_scene_, r.structure, device);
            } else {
                const grid& g = s.parts.grid;
                r.regions = g.voxel_count();
                r.voxels_per_region = 1.0;
                check_fits("the 3D-DDA grid", g.voxel_count() * sizeof(std::uint32_t),
                           q_.max_memory, device);
                const std::vector<float> channels(s.parts.values.begin(), s.parts.values.end());
                serve(std::make_shared<const dda_structure<label>>(
                    build_dda<label>(planner::painted(s.parts, channels))));
            }
            r.build_s = seconds_since(phase);
        },
        *label_scene_);
}

/// A volume partitioned as the request names (its criterion in the volume's units), with its
/// split tree and its Shell in layout L, planned and refused beyond the limits before it is built:
/// what shellrt build saves and Python's Scene holds.
template <shell_layout L>
io::saved_scene<density, L> build_scene(const request& q, const volume<float>& v,
                                        const opencl::device_info* device,
                                        const progress_report& progress = {}) {
    report_phase(progress, std::string("partitioning (") + name(q.partitioner) + ")");
    hierarchical_partition hp = partition_tree(q, v);
    io::saved_scene<density, L> s;
    s.parts = make_partition<density>(v, hp.boxes);
    s.tree = std::move(hp.tree);
    // Saved beside the Shell, so that a lossy scene states its bound wherever it is traced.
    s.deviations = planner::region_deviations(v, s.parts);
    report_phase(progress, "building the " + std::string(L::name) + "-layout Shell of " +
                               std::to_string(s.parts.regions()) + " regions");
    s.shell = planned_shell<L>(s.parts, q.max_memory, device);
    return s;
}

/// A label map's scene: the lossless partition the request names of its channel volume
/// (shell/labels.hpp; channel c is labels[c]), with its split tree and its Shell in layout L,
/// planned and refused beyond the limits before it is built.
template <shell_layout L>
io::saved_scene<label, L> build_label_scene(const request& q, const volume<float>& channels,
                                            std::vector<std::uint32_t> labels,
                                            const opencl::device_info* device,
                                            const progress_report& progress = {}) {
    request lossless = q;
    lossless.criterion = 0.0;
    report_phase(progress, std::string("partitioning (") + name(q.partitioner) + ", lossless)");
    hierarchical_partition hp = partition_tree(lossless, channels);
    io::saved_scene<label, L> s;
    s.parts = make_partition<label>(channels, hp.boxes);
    s.tree = std::move(hp.tree);
    s.labels = std::move(labels);
    report_phase(progress, "building the " + std::string(L::name) + "-layout Shell of " +
                               std::to_string(s.parts.regions()) + " regions");
    s.shell = planned_shell<L>(s.parts, q.max_memory, device);
    return s;
}

/// A saved scene, in whichever layout it holds.
inline std::shared_ptr<const any_scene> load_scene(const std::string& path) {
    io::require_exists(path);
    return with_layout(io::layout_name(io::scene_layout(path)), [&](auto tag) {
        using L = typename decltype(tag)::type;
        return std::make_shared<const any_scene>(io::load_scene<density, L>(path));
    });
}

/// A saved label scene, in whichever layout it holds.
inline std::shared_ptr<const any_label_scene> load_label_scene(const std::string& path) {
    io::require_exists(path);
    return with_layout(io::layout_name(io::scene_layout(path)), [&](auto tag) {
        using L = typename decltype(tag)::type;
        return std::make_shared<const any_label_scene>(io::load_scene<label, L>(path));
    });
}

/// Adds one set's results to a run's report.
inline void add(report& r, const traced& t, std::size_t rays) {
    if (r.measured) r.error.add(t.error);
    r.certificate.add(t.certificate);
    r.trace_s += t.trace_s;
    r.verify_s += t.verify_s;
    r.rays += rays;
}

/// Views' images, and the report of the job that traced them with every view's results added.
struct drr_result {
    std::vector<std::vector<float>> images; ///< one per view, row 0 first
    report chosen;
};

/// The views' images through `j` (a job, or any job of the pipeline with its trace and chosen),
/// each certified and measured as its trace does it.
template <class Job>
drr_result trace_views(const Job& j, std::span<const drr_view> views) {
    drr_result out;
    out.chosen = j.chosen();
    const std::vector<ray_set> sets = view_sets(views);
    for (std::size_t k = 0; k < sets.size(); ++k) {
        traced t = j.trace(sets[k], "view " + std::to_string(k));
        add(out.chosen, t, sets[k].size());
        out.images.push_back(std::move(t.values));
    }
    return out;
}

/// DRRs of a volume in one call: a job planned on the views themselves, traced once, on `on`
/// (the scalar backend by default).
inline drr_result drrs(const volume<float>& v, std::span<const drr_view> views, const request& q,
                       backend_choice on = backend_choice(backend_kind::scalar)) {
    const std::vector<ray_set> sets = view_sets(views);
    std::size_t rays = 0;
    for (const ray_set& s : sets) rays += s.size();
    return trace_views(job(v, sets, rays, q, std::move(on)), views);
}

} // namespace shell::pipeline
