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

#include <cstddef>
#include <cstdio>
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
    if (sampled) {
        exact = build_dda(v);
        planner::ray_sample s;
        const std::size_t stride = std::max<std::size_t>(1, rays.size() / 16384);
        for (std::size_t i = 0; i < rays.size(); i += stride) {
            s.indices.push_back(std::uint32_t(i));
            s.rays.push_back(rays[i]);
        }
        s.exact = scalar::path_integrals(*exact, s.rays);
        samples.push_back(std::move(s));
    }
    const bool planned = structure == "auto";
    const planner::cost_model costs = costs_of(chosen);
    std::optional<planner::plan> plan;
    if (planned) {
        planner::request r;
        r.tolerance = q.tolerance;
        r.max_memory = q.max_memory;
        plan = planner::choose(v, *exact, samples, rays.size(), r, costs);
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
        std::optional<shell_structure<density, L>> built;
        if (!scene) {
            auto [hp, parts] = partition_for(q, v, criterion, planned, samples, summary);
            built = planned_shell<L>(parts, q, device);
            summary.regions = parts.regions();
            // The regions the built Shell makes the sampled rays cross, against the estimate.
            if (plan) planner::recheck(*plan, *built, samples, costs);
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
        }
    }
    // A lossy partition's integrals are measured on the samples; region lists are what they are.
    summary.measured = structure != "dda" && sampled && q.query == "integrals";
    if (summary.measured) summary.error = measured(out, samples.front(), q.tolerance, "the rays");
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
    const std::vector<ray> rays = io::read_rays(q.rays);
    require_valid(rays);
    return detail::with_layout(detail::layout_for(q, scene_input), [&](auto tag) {
        return detail::trace_in<typename decltype(tag)::type>(q, rays, scene_input);
    });
}

} // namespace shell::rt
