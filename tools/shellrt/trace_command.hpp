/// `shellrt trace`: the user's own rays through a scene (or a volume, partitioned on the fly), to
/// path integrals or region lists. Rays may start inside the volume.
///
/// Ray files: shell/io/ray_file.hpp.
///
/// Outputs: integrals as CSV (`.csv`: `ray,integral`) or float32 (otherwise), one per ray, in
/// value x mm; region lists as CSV `ray,region,t_enter,t_exit,value` (t in the ray's parameter).
#pragma once

#include "drr_command.hpp"

#include "shell/io/ray_file.hpp"
#include "simd_dispatch.hpp"

#include <algorithm>
#include <cstddef>
#include <cstdio>
#include <random>
#include <span>
#include <string>
#include <vector>

namespace shell::rt {

struct trace_request : scene_request {
    std::string rays;
    std::string output;
    std::string query = "integrals"; ///< integrals | regions
    std::string structure = "auto";  ///< auto (the planner's choice) | shell | dda
    std::string backend = "scalar";  ///< scalar | simd | opencl
    bool force = false;
};

struct trace_summary : accuracy_report {
    std::size_t rays = 0;
    std::size_t regions = 0; ///< of the structure (voxels for the DDA)
    std::string note;        ///< what was recognised in the input (HU converted)
    double read_s = 0.0;
    double plan_s = 0.0;
    double build_s = 0.0;
    double trace_s = 0.0;
};

namespace detail {

inline bool is_float32_name(const std::string& path) {
    const std::string ext = std::filesystem::path(path).extension().string();
    return ext == ".raw" || ext == ".f32" || ext == ".bin";
}

/// Writes integrals as CSV (`.csv`) or float32 (`.raw`, `.f32`, `.bin`), atomically.
inline void write_integrals(const std::string& output, const std::vector<float>& out) {
    io::write_atomically(output, [&](std::FILE* f) {
        if (io::is_csv(output)) {
            std::fprintf(f, "ray,integral\n");
            for (std::size_t i = 0; i < out.size(); ++i)
                std::fprintf(f, "%zu,%.9g\n", i, double(out[i]));
        } else {
            std::fwrite(out.data(), sizeof(float), out.size(), f);
        }
    });
}

inline void write_regions(const std::string& output,
                          const std::vector<std::vector<region_segment>>& lists) {
    io::write_atomically(output, [&](std::FILE* f) {
        std::fprintf(f, "ray,region,t_enter,t_exit,value\n");
        for (std::size_t i = 0; i < lists.size(); ++i)
            for (const region_segment& s : lists[i])
                std::fprintf(f, "%zu,%u,%.17g,%.17g,%.9g\n", i, s.region, s.t_enter, s.t_exit,
                             double(density::decode(s.attribute)));
    });
}

/// Traces the rays through one structure on the request's backend and writes the query's output;
/// returns the integrals (empty for region lists) for the accuracy check.
template <class Structure>
std::vector<float> trace_through(const trace_request& q, Structure&& s,
                                 const backend_choice& chosen, const std::vector<ray>& rays,
                                 trace_summary& summary) {
    const auto start = clock::now();
    auto on = chosen.place(std::make_shared<const std::decay_t<Structure>>(std::move(s)));
    if (q.query == "integrals") {
        std::vector<float> out = on.path_integrals(rays);
        summary.trace_s = seconds_since(start);
        return out;
    }
    const auto lists = on.region_lists(rays);
    summary.trace_s = seconds_since(start);
    write_regions(q.output, lists);
    return {};
}

/// run_trace's work once the Shell layout is fixed.
template <shell_layout L>
trace_summary trace_in(const trace_request& q, const std::vector<ray>& rays, bool scene_input) {
    const backend_choice chosen(parse_backend(q.backend), q.device, nullptr,
                                shellrt::widest_packet_walks());
    const opencl::device_info* device = chosen.smallest_device();
    trace_summary summary;
    summary.rays = rays.size();
    summary.tolerance = q.tolerance;
    auto phase = clock::now();
    std::optional<io::saved_scene<density, L>> scene;
    volume<float> v;
    double criterion = 0.0;
    if (scene_input) {
        scene = io::load_scene<density, L>(q.volume);
        check_fits("the scene's Shell", scene->shell.bytes(), q, device);
    } else {
        converted_volume c = read_converted(q);
        v = std::move(c.in.voxels);
        criterion = c.criterion;
        summary.note = c.note;
    }
    summary.read_s = seconds_since(phase);

    // The structure, asked for or planned, and the user's rays sampled exactly where the planner
    // or a lossy partition needs them.
    phase = clock::now();
    std::string structure =
        scene || (q.structure == "auto" && asks_partition(q)) ? "shell" : q.structure;
    if (scene && q.structure == "dda")
        throw std::invalid_argument("a saved scene holds no voxels for the DDA: give the CT");
    std::optional<dda_structure<density>> exact;
    std::vector<planner::ray_sample> samples;
    const bool sampled =
        !scene && (structure == "auto" || (structure != "dda" && lossy_partition(q)));
    // Random rays, not every k-th: a file of interleaved detectors would otherwise be
    // calibrated (and measured) on one of them.
    auto random_rays = [&](std::size_t count, std::uint64_t seed) {
        planner::ray_sample s;
        s.indices = planner::random_indices(rays.size(), count, seed);
        for (const std::uint32_t i : s.indices) s.rays.push_back(rays[i]);
        s.exact = scalar::path_integrals(*exact, s.rays);
        return s;
    };
    planner::ray_sample verify; // a lossy result's measurement
    if (sampled) {
        exact = build_dda(v);
        // The calibration's stream is apart from the measurement's (seed + 1, seed).
        samples.push_back(random_rays(q.samples_per_view, q.seed + 1));
        verify = random_rays(4096, q.seed);
    }
    const bool planned = structure == "auto";
    const planner::cost_model costs = costs_of(chosen);
    std::optional<planner::plan> plan;
    if (planned) {
        plan = planner::choose(v, *exact, samples, rays.size(), planner_request(q), costs);
        structure = plan->structure;
        summary.plan = plan->why;
        summary.explain = explained(*plan, costs.backend);
    }
    summary.structure = structure;
    summary.plan_s = seconds_since(phase);

    phase = clock::now();
    std::vector<float> out;
    if (structure == "dda") {
        check_fits("the 3D-DDA grid", v.grid.voxel_count() * sizeof(std::uint32_t), q, device);
        dda_structure<density> dda = exact ? std::move(*exact) : build_dda(v);
        summary.regions = v.grid.voxel_count();
        summary.build_s = seconds_since(phase);
        out = trace_through(q, std::move(dda), chosen, rays, summary);
    } else {
        std::optional<shell_structure<density, L>> built, bound;
        bool certified = false;
        if (!scene) {
            planner::calibrated_partition c =
                partition_for(q, v, criterion, planned, samples, summary);
            built = planned_shell<L>(c.parts, q, device);
            summary.regions = c.parts.regions();
            // A certified tolerance walks the bound beside the integrals; any lossy partition
            // states the largest deviation of a voxel from its region's value.
            certified = q.tolerance > 0.0 && q.check == planner::tolerance_check::certified &&
                        q.query == "integrals";
            if (!c.deviations.empty())
                summary.max_deviation = *std::max_element(c.deviations.begin(), c.deviations.end());
            // The regions the built Shell makes the sampled rays cross, against the estimate.
            if (plan)
                planner::recheck(*plan, *built, samples, costs, certified ? 2.0 : 1.0,
                                 certified ? c.unproved : 0.0);
            if (certified && !(plan && plan->structure == "dda")) {
                bound = planned_shell<L>(planner::revalued(c.parts, c.deviations), q, device);
                check_fits("the Shell and the Shell of its certified bound",
                           built->bytes() + bound->bytes(), q, device);
            }
        } else {
            summary.regions = scene->parts.regions();
        }
        if (plan && plan->structure == "dda") {
            structure = summary.structure = "dda";
            summary.plan = plan->why;
            summary.regions = v.grid.voxel_count();
            built.reset();
            summary.build_s = seconds_since(phase);
            out = trace_through(q, std::move(*exact), chosen, rays, summary);
        } else {
            summary.build_s = seconds_since(phase);
            out = trace_through(q, built ? std::move(*built) : std::move(scene->shell), chosen,
                                rays, summary);
            if (bound) {
                const auto start = clock::now();
                auto on_bound = chosen.place(
                    std::make_shared<const shell_structure<density, L>>(std::move(*bound)));
                auto on_exact =
                    chosen.place(std::make_shared<const dda_structure<density>>(std::move(*exact)));
                const planner::tracer retrace = [&](std::span<const ray> r) {
                    return on_exact.path_integrals(r);
                };
                summary.bounded = true;
                summary.certificate = planner::certify(out, on_bound.path_integrals(rays), rays,
                                                       q.tolerance, retrace);
                summary.trace_s += seconds_since(start);
            }
        }
    }
    // A lossy partition's integrals are measured on random rays apart from the calibration's;
    // region lists are what they are.
    summary.measured = structure != "dda" && sampled && q.query == "integrals";
    summary.check = q.check;
    summary.seed = q.seed;
    if (summary.measured)
        summary.error =
            measured(out, verify, q.check == planner::tolerance_check::sampled ? q.tolerance : 0.0,
                     "the rays");
    if (q.query == "integrals") write_integrals(q.output, out);
    return summary;
}

} // namespace detail

inline trace_summary run_trace(const trace_request& q) {
    if (q.query != "integrals" && q.query != "regions")
        throw std::invalid_argument("--query must be integrals or regions");
    if (q.structure != "auto" && q.structure != "shell" && q.structure != "dda")
        throw std::invalid_argument("unknown structure " + q.structure + " (auto, shell or dda)");
    if (q.query == "integrals" && !io::is_csv(q.output) && !detail::is_float32_name(q.output))
        throw std::invalid_argument(q.output + ": integrals are written as .csv or as float32 "
                                               "(.raw, .f32, .bin)");
    detail::require_input(q.volume);
    detail::require_input(q.rays);
    const bool scene_input = detail::is_scene(q.volume);
    detail::check_tolerance(q, scene_input);
    parse_backend(q.backend);
    io::check_writable(q.output, q.force);
    // A float32 ray file's size says how many rays it holds, so a file of more than the memory
    // holds is refused before it is read; a CSV file's count is known only once it is parsed.
    std::error_code unsized; // a folder, say: read_rays says what is wrong with it
    const std::uintmax_t file_bytes = std::filesystem::file_size(q.rays, unsized);
    if (!io::is_csv(q.rays) && !unsized) {
        const double count = double(file_bytes) / (8 * sizeof(float));
        double per_ray = sizeof(ray);
        if (q.backend != "scalar") per_ray += sizeof(shell_ray_record);
        per_ray += q.query == "integrals" ? sizeof(float) : sizeof(std::vector<region_segment>);
        char what[64];
        std::snprintf(what, sizeof what, "%.0f rays", count);
        detail::check_request_fits(what, count * per_ray, q);
    }
    const std::vector<ray> rays = io::read_rays(q.rays);
    require_valid(rays);
    return detail::with_layout(detail::layout_for(q, scene_input), [&](auto tag) {
        return detail::trace_in<typename decltype(tag)::type>(q, rays, scene_input);
    });
}

} // namespace shell::rt
