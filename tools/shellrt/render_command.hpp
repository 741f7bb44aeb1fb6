/// `shellrt render`: a shaded image of a triangle mesh (a primary ray per pixel and a shadow ray
/// per hit towards a directional light) through the mesh's voxelised object lists, walked by
/// Shell or the Kd-rope on the scalar or OpenCL backend. Kept apart from main.cpp so that the
/// tests run the command itself.
#pragma once

#include "shell/backends/choice.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/io/image_output.hpp"
#include "shell/io/mesh.hpp"
#include "shell/mesh.hpp"
#include "shell/partitioners/mesh_voxels.hpp"
#include "shell/pipeline/job.hpp"
#include "shell/pipeline/simd_dispatch.hpp"
#include "shell/render.hpp"
#include "shell/shell.hpp"

#include "request_size.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace shell::rt {

namespace detail {
using pipeline::clock;
using pipeline::seconds_since;
} // namespace detail

struct render_request {
    std::string mesh;
    std::string output;
    bool force = false;
    int width = 1024, height = 1024;
    int resolution = 128; ///< voxels along the mesh's longest side
    std::optional<vec3> eye, look_at;
    vec3 from{0.3, 0.2, 1.0}; ///< without --eye: the direction the camera looks from
    vec3 up{0.0, 1.0, 0.0};
    double fov = 40.0;
    vec3 light{0.5, 1.0, 0.8}; ///< towards the light
    /// shell or kdrope: the walks over object lists (no DDA: a mesh has no voxels to step).
    pipeline::structure_kind structure = pipeline::structure_kind::shell;
    /// The scalar backend by default: its first hits are as fast as the packets'.
    backend_kind backend = backend_kind::scalar;
    std::string device;
    std::uint64_t max_memory = 0; ///< refuse an image whose rays and hits would take more (0: none)
};

struct render_summary {
    std::size_t triangles = 0, regions = 0, lists = 0;
    index3 grid{};
    double build_s = 0.0;
    std::size_t primary_rays = 0, shadow_rays = 0, hits = 0;
    /// Kernel time on one OpenCL device, wall clock on several and on the scalar backend.
    double primary_s = 0.0, shadow_s = 0.0;
    std::string device;
};

namespace detail {

/// Primary and shadow hits through one structure, timed.
template <class Structure>
void trace_render(const render_request& q, Structure&& structure, const mesh_scene& scene,
                  std::span<const ray> primary, std::vector<hit>& hits, std::vector<ray>& shadow,
                  std::vector<hit>& shadow_hits, double offset, render_summary& summary) {
    const backend_choice chosen(q.backend, q.device, nullptr,
                                shell::pipeline::widest_packet_walks());
    summary.device = chosen.description();
    auto on = chosen.place(std::make_shared<const std::decay_t<Structure>>(std::move(structure)));
    // One device: its kernel time; several: the batch's wall-clock time, transfers in; the
    // scalar backend: wall clock.
    auto traced = [&](std::span<const ray> rays, bool any, std::vector<hit>& out) {
        const auto start = std::chrono::steady_clock::now();
        out = on.first_hits(rays, scene, any);
        const auto* devices = on.on_devices();
        if (!devices) return seconds_since(start);
        return devices->last_shares().size() == 1 ? devices->last_shares()[0].kernel_s
                                                  : devices->last_wall_seconds();
    };
    summary.primary_s = traced(primary, false, hits);
    shadow = shadow_rays(primary, hits, q.light, offset);
    summary.shadow_s = traced(shadow, true, shadow_hits);
}

} // namespace detail

/// The shaded image `q` asks for (primary and shadow rays through the mesh's object lists), with
/// what was built and traced in `summary`; writes nothing.
inline std::vector<std::uint8_t> render_image(const render_request& q, render_summary& summary) {
    if (q.structure != pipeline::structure_kind::shell &&
        q.structure != pipeline::structure_kind::kdrope)
        throw std::invalid_argument(std::string("unknown structure ") + name(q.structure) +
                                    " for render (shell or kdrope)");
    if (q.width < 1 || q.height < 1)
        throw std::invalid_argument("the image size must be at least 1 pixel a side");
    // What the image holds at once, per pixel: its primary and shadow rays and hits (off the
    // scalar backend, their float records too) and its shade; refused before the mesh is read.
    double per_pixel = 2.0 * double(sizeof(ray) + sizeof(hit)) + 1.0;
    if (q.backend != backend_kind::scalar) per_pixel += 2.0 * double(sizeof(shell_ray_record));
    detail::check_fits_memory("an image of " + std::to_string(q.width) + " x " +
                                  std::to_string(q.height) + " pixels",
                              per_pixel * double(q.width) * double(q.height), q.max_memory);
    shell::detail::unit(q.light); // a zero light is refused before any work
    const triangle_mesh m = io::read_mesh(q.mesh);
    const auto bounds = mesh_bounds(m);
    camera cam = framing(bounds, q.from, q.up, q.width, q.height, q.fov);
    if (q.look_at) cam.look_at = *q.look_at;
    if (q.eye) cam.eye = *q.eye;
    const std::vector<ray> primary = primary_rays(cam);

    const auto start = std::chrono::steady_clock::now();
    const partitioners::voxelized_mesh vm = partitioners::voxelize_mesh(m, q.resolution);
    summary.triangles = m.triangles.size();
    summary.regions = vm.parts.regions();
    summary.lists = vm.scene.lists.count();
    summary.grid = vm.scene.grid.dims;
    const double diagonal = std::hypot(bounds[1][0] - bounds[0][0], bounds[1][1] - bounds[0][1],
                                       bounds[1][2] - bounds[0][2]);
    const double offset = 1e-4 * diagonal; // shadow rays start this far off their surface
    std::vector<hit> hits, shadow_hits;
    std::vector<ray> shadow;
    if (q.structure == pipeline::structure_kind::shell) {
        auto s = build_shell(vm.parts);
        summary.build_s = detail::seconds_since(start);
        detail::trace_render(q, std::move(s), vm.scene, primary, hits, shadow, shadow_hits, offset,
                             summary);
    } else {
        auto s = build_kdrope(vm.parts, vm.tree);
        summary.build_s = detail::seconds_since(start);
        detail::trace_render(q, std::move(s), vm.scene, primary, hits, shadow, shadow_hits, offset,
                             summary);
    }
    summary.primary_rays = primary.size();
    summary.shadow_rays = shadow.size();
    for (const hit& h : hits) summary.hits += h.found();
    return shade(vm.scene, primary, hits, shadow_hits, q.light);
}

/// `shellrt render`: the image, written as a PNG.
inline render_summary run_render(const render_request& q) {
    if (std::filesystem::path(q.output).extension() != ".png")
        throw std::invalid_argument(q.output + ": render writes PNG; name the image .png");
    io::check_writable(q.output, q.force);
    render_summary summary;
    const std::vector<std::uint8_t> pixels = render_image(q, summary);
    io::write_png(q.output, q.width, q.height, pixels);
    return summary;
}

} // namespace shell::rt
