/// `shellrt trace`: the user's own rays through a scene (or a volume, partitioned on the fly), to
/// path integrals or region lists. Rays may start inside the volume.
///
/// Ray files:
/// - CSV (`.csv`): one ray per line, `ox,oy,oz,dx,dy,dz[,t_min,t_max]` in world units (mm);
///   t_min and t_max default to 0 and infinity (`inf` is accepted); lines starting with `#` and a
///   first line that does not start with a number (a header) are skipped.
/// - binary (any other name): little-endian float32 records of 8 values, in that order.
///
/// Outputs: integrals as CSV (`.csv`: `ray,integral`) or float32 (otherwise), one per ray, in
/// value x mm; region lists as CSV `ray,region,t_enter,t_exit,value` (t in the ray's parameter).
#pragma once

#include "drr_command.hpp"

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

namespace shell::rt {

namespace detail {
inline bool ends_with_csv(const std::string& path) {
    return io::detail::ends_with(path, ".csv");
}
} // namespace detail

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

/// The rays of a CSV or binary ray file; throws naming the line or the size at fault.
inline std::vector<ray> read_rays(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw io::io_error(path + ": cannot open the ray file");
    std::vector<ray> rays;
    if (detail::ends_with_csv(path)) {
        std::string line;
        for (std::size_t number = 1; std::getline(in, line); ++number) {
            if (line.empty() || line[0] == '#') continue;
            for (char& c : line)
                if (c == ',') c = ' ';
            std::istringstream fields(line);
            float v[8] = {0, 0, 0, 0, 0, 0, 0, std::numeric_limits<float>::infinity()};
            int read = 0;
            bool numeric = true;
            for (std::string token; fields >> token;) {
                char* end = nullptr;
                const float value = std::strtof(token.c_str(), &end); // takes inf and nan
                if (*end || read == 8) {
                    numeric = false;
                    break;
                }
                v[read++] = value;
            }
            const bool numbers = numeric && (read == 6 || read == 8);
            if (!numbers) {
                if (number == 1 && read == 0) continue; // a header line (no leading number)
                throw io::io_error(path + ": line " + std::to_string(number) +
                                   " is not 6 or 8 numbers (ox,oy,oz,dx,dy,dz[,t_min,t_max])");
            }
            ray r;
            r.origin = {v[0], v[1], v[2]};
            r.direction = {v[3], v[4], v[5]};
            r.t_min = read == 8 ? v[6] : 0.0f;
            r.t_max = read == 8 ? v[7] : std::numeric_limits<float>::infinity();
            rays.push_back(r);
        }
        return rays;
    }
    in.seekg(0, std::ios::end);
    const std::streamoff size = in.tellg();
    if (size % std::streamoff(8 * sizeof(float)) != 0)
        throw io::io_error(path + ": " + std::to_string(size) +
                           " bytes is not a whole number of 32-byte ray records");
    in.seekg(0);
    rays.resize(std::size_t(size) / (8 * sizeof(float)));
    for (ray& r : rays) {
        float v[8];
        in.read(reinterpret_cast<char*>(v), sizeof v);
        r.origin = {v[0], v[1], v[2]};
        r.direction = {v[3], v[4], v[5]};
        r.t_min = v[6];
        r.t_max = v[7];
    }
    return rays;
}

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
            if (detail::ends_with_csv(q.output)) {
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
    const std::vector<ray> rays = read_rays(q.rays);
    require_valid(rays);
    const bool scene_input = detail::is_scene(q.volume);
    return detail::with_layout(detail::layout_for(q, scene_input), [&](auto tag) {
        return detail::trace_in<typename decltype(tag)::type>(q, rays, scene_input);
    });
}

} // namespace shell::rt
