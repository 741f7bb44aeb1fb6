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

#include <cstddef>
#include <cstdio>
#include <string>
#include <vector>

namespace shell::rt {

struct trace_request : scene_request {
    std::string rays;
    std::string output;
    std::string query = "integrals"; ///< integrals | regions
    std::string backend = "scalar";  ///< scalar | opencl
    bool force = false;
};

struct trace_summary {
    std::size_t rays = 0;
    std::size_t regions = 0; ///< of the scene
    double trace_s = 0.0;
};

namespace detail {

/// run_trace's work once the Shell layout is fixed.
template <shell_layout L>
trace_summary trace_in(const trace_request& q, const std::vector<ray>& rays, bool scene_input) {
    std::optional<opencl::context> gpu;
    if (q.backend == "opencl") gpu.emplace(q.device);
    io::saved_scene<density, L> scene;
    if (scene_input) {
        scene = io::load_scene<density, L>(q.volume);
        check_fits("the scene's Shell", scene.shell.bytes(), q, gpu ? &gpu->device() : nullptr);
    } else {
        double criterion = 0.0;
        const io::loaded_volume in = converted_volume(q, criterion);
        scene = build_scene<L>(q, in.voxels, criterion, {}, gpu ? &gpu->device() : nullptr);
    }
    trace_summary summary;
    summary.rays = rays.size();
    summary.regions = scene.parts.regions();
    const auto start = std::chrono::steady_clock::now();
    std::optional<opencl::resident<shell_structure<density, L>>> resident;
    if (gpu) resident.emplace(gpu->upload(scene.shell));
    if (q.query == "integrals") {
        const std::vector<float> out =
            resident ? resident->path_integrals(rays) : scalar::path_integrals(scene.shell, rays);
        summary.trace_s =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        io::write_atomically(q.output, [&](std::FILE* f) {
            if (io::is_csv(q.output)) {
                std::fprintf(f, "ray,integral\n");
                for (std::size_t i = 0; i < out.size(); ++i)
                    std::fprintf(f, "%zu,%.9g\n", i, double(out[i]));
            } else {
                std::fwrite(out.data(), sizeof(float), out.size(), f);
            }
        });
        return summary;
    }
    const auto lists =
        resident ? resident->region_lists(rays) : scalar::region_lists(scene.shell, rays);
    summary.trace_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    io::write_atomically(q.output, [&](std::FILE* f) {
        std::fprintf(f, "ray,region,t_enter,t_exit,value\n");
        for (std::size_t i = 0; i < lists.size(); ++i)
            for (const region_segment& s : lists[i])
                std::fprintf(f, "%zu,%u,%.17g,%.17g,%.9g\n", i, s.region, s.t_enter, s.t_exit,
                             double(density::decode(s.attribute)));
    });
    return summary;
}

} // namespace detail

inline trace_summary run_trace(const trace_request& q) {
    if (q.query != "integrals" && q.query != "regions")
        throw std::invalid_argument("--query must be integrals or regions");
    if (q.backend != "scalar" && q.backend != "opencl")
        throw std::invalid_argument("unknown backend " + q.backend + " (scalar or opencl)");
    io::check_writable(q.output, q.force);
    const std::vector<ray> rays = io::read_rays(q.rays);
    require_valid(rays);
    const bool scene_input = detail::is_scene(q.volume);
    return detail::with_layout(detail::layout_for(q, scene_input), [&](auto tag) {
        return detail::trace_in<typename decltype(tag)::type>(q, rays, scene_input);
    });
}

} // namespace shell::rt
