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

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <span>
#include <string>
#include <vector>

namespace shell::rt {

struct trace_request : scene_request {
    std::string rays;
    std::string output;
    bool force = false;
};

struct trace_summary : run_summary {};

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

/// A text file's lines (its line breaks, and an unterminated last line), counted without parsing.
inline std::uint64_t line_count(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::vector<char> buffer(std::size_t(1) << 20);
    std::uint64_t lines = 0;
    char last = '\n';
    while (in) {
        in.read(buffer.data(), std::streamsize(buffer.size()));
        const auto n = std::size_t(in.gcount());
        if (n == 0) break;
        lines += std::uint64_t(std::count(buffer.data(), buffer.data() + n, '\n'));
        last = buffer[n - 1];
    }
    return lines + (last != '\n');
}

} // namespace detail

inline trace_summary run_trace(const trace_request& q) {
    if (q.query == pipeline::query_kind::integrals && !io::is_csv(q.output) &&
        !detail::is_float32_name(q.output))
        throw std::invalid_argument(q.output + ": integrals are written as .csv or as float32 "
                                               "(.raw, .f32, .bin)");
    detail::require_input(q.volume);
    detail::require_input(q.rays);
    const bool scene_input = detail::is_scene(q.volume);
    if (scene_input && io::holds_labels(q.volume))
        throw std::invalid_argument(q.volume + ": a label scene projects masks (shellrt drr " +
                                    q.volume + "); trace takes a CT or a density scene");
    pipeline::check_trace(q, scene_input);
    pipeline::check_tolerance(q, scene_input);
    io::check_writable(q.output, q.force);
    // A float32 ray file's size says how many rays it holds and a CSV file's lines bound them
    // (one pass over its bytes, before any is parsed), so a file of more rays than the memory
    // holds is refused before it is read.
    std::error_code unsized; // a folder, say: read_rays says what is wrong with it
    const std::uintmax_t file_bytes = std::filesystem::file_size(q.rays, unsized);
    if (!unsized) {
        const double count = io::is_csv(q.rays) ? double(detail::line_count(q.rays))
                                                : double(file_bytes) / (8 * sizeof(float));
        double per_ray = sizeof(ray);
        if (q.backend != backend_kind::scalar) per_ray += sizeof(shell_ray_record);
        per_ray += q.query == pipeline::query_kind::integrals ? sizeof(float)
                                                              : sizeof(std::vector<region_segment>);
        char what[64];
        std::snprintf(what, sizeof what, io::is_csv(q.rays) ? "up to %.0f rays" : "%.0f rays",
                      count);
        detail::check_request_fits(what, count * per_ray, q);
    }
    const std::vector<ray> rays = io::read_rays(q.rays);
    require_valid(rays);
    // The planner estimates from the calibration's random rays themselves: a ray file has no
    // lattice to take a few from cheaply.
    scene_request asked = q;
    asked.planning_rays = q.samples_per_view;
    const pipeline::ray_set set = pipeline::ray_set::of_rays(rays);
    trace_summary summary;
    const pipeline::job job = detail::input_job(
        asked, scene_input, summary,
        [&](const grid&) {
            return std::pair{std::span<const pipeline::ray_set>(&set, 1), rays.size()};
        },
        {});
    static_cast<pipeline::report&>(summary) = job.chosen();
    if (q.query == pipeline::query_kind::regions) {
        const auto start = detail::clock::now();
        const auto lists = job.region_lists(set);
        summary.trace_s = detail::seconds_since(start);
        summary.rays = rays.size();
        detail::write_regions(q.output, lists);
        return summary;
    }
    const pipeline::traced t = job.trace(set, "the rays");
    pipeline::add(summary, t, rays.size());
    detail::write_integrals(q.output, t.values);
    return summary;
}

} // namespace shell::rt
