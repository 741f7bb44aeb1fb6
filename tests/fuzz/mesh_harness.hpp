/// The fuzz harness of the mesh reader (CGAL's OFF, OBJ, PLY and STL readers) and of the mesh
/// scenes behind it: see harnesses.hpp for the contract. Needs CGAL (shell::mesh_io and
/// shell::partitioners), so only the mesh_file target and the GCC suites include it.
#pragma once

#include "harnesses.hpp"

#include "shell/io/mesh.hpp"
#include "shell/mesh.hpp"
#include "shell/partitioners/mesh_voxels.hpp"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

namespace shell::fuzz {

inline constexpr const char* mesh_extensions[] = {".off", ".obj", ".ply", ".stl"};

/// A mesh file's contents, after a first byte that picks its extension (bits 0-1) and the grid's
/// resolution (4 + bits 2-4): refused with io_error by the reader or with invalid_argument by the
/// voxeliser, or voxelised and traced. Then on the grid's adversarial rays and on rays aimed at
/// the first triangles' corners and centres, Shell's and the Kd-rope's closest hits must equal
/// brute force over all triangles (same hit or miss, t within 1e-5 of the grid's diagonal), and
/// their any hits must be found exactly where brute force finds one.
inline outcome mesh_file(bytes data) {
    if (data.empty()) return outcome::refused;
    const std::string ext = mesh_extensions[data[0] % 4];
    const int resolution = 4 + (data[0] / 4) % 8;
    const std::filesystem::path path = std::filesystem::temp_directory_path() /
                                       ("shell-fuzz-mesh-" + std::to_string(::getpid()) + ext);
    std::ofstream(path, std::ios::binary)
        .write(reinterpret_cast<const char*>(data.data() + 1), std::streamsize(data.size() - 1));
    triangle_mesh m;
    try {
        m = io::read_mesh(path.string());
    } catch (const io::io_error&) {
        return outcome::refused;
    }
    std::optional<partitioners::voxelized_mesh> vm;
    try {
        vm = partitioners::voxelize_mesh(m, resolution);
    } catch (const std::invalid_argument&) {
        return outcome::refused;
    }
    const grid& g = vm->scene.grid;
    const double diagonal =
        std::hypot(g.dims[0] * g.spacing[0], g.dims[1] * g.spacing[1], g.dims[2] * g.spacing[2]);
    std::vector<ray> rays;
    for (const ray& r : testing::adversarial_rays(g)) rays.push_back(r);
    const vec3 centre = g.index_to_world({0.5 * g.dims[0], 0.5 * g.dims[1], 0.5 * g.dims[2]});
    for (std::size_t t = 0; t < std::min<std::size_t>(m.triangles.size(), 8); ++t) {
        const auto& tri = m.triangles[t];
        vec3 mid{0, 0, 0};
        std::vector<vec3> targets;
        for (std::uint32_t i : tri) {
            targets.push_back(m.points[i]);
            for (int a = 0; a < 3; ++a) mid[a] += m.points[i][a] / 3.0;
        }
        targets.push_back(mid);
        for (const vec3& p : targets)
            for (const vec3& from :
                 {vec3{diagonal, 0.3 * diagonal, 0.1 * diagonal}, vec3{0, 0, -diagonal}, centre}) {
                ray r;
                for (int a = 0; a < 3; ++a) {
                    const double o = from == centre ? centre[a] : p[a] + from[a];
                    r.origin[a] = float(o);
                    r.direction[a] = float(p[a] - o);
                }
                rays.push_back(r);
            }
    }
    const auto shell = build_shell(vm->parts);
    const auto kdrope = build_kdrope(vm->parts, vm->tree);
    for (const ray& r : rays) {
        hit brute;
        try {
            brute = brute_force_hit(vm->scene, r);
        } catch (const invalid_ray&) {
            continue; // a far mesh's ray beyond float range, or a zero direction
        }
        auto judge = [&](const char* name, const auto& structure) {
            const std::span<const ray> one(&r, 1);
            const hit closest = scalar::trace(structure, one, closest_hit(vm->scene))[0];
            const hit any = scalar::trace(structure, one, any_hit(vm->scene))[0];
            if (closest.found() != brute.found() || any.found() != brute.found() ||
                (brute.found() &&
                 !(std::fabs(double(closest.t) - double(brute.t)) <= 1e-5 * diagonal)))
                broken(std::string(name) + ": ray (" + std::to_string(r.origin[0]) + "," +
                       std::to_string(r.origin[1]) + "," + std::to_string(r.origin[2]) + ") + t (" +
                       std::to_string(r.direction[0]) + "," + std::to_string(r.direction[1]) + "," +
                       std::to_string(r.direction[2]) + "): closest " + std::to_string(closest.t) +
                       " (triangle " + std::to_string(closest.triangle) + "), any " +
                       std::to_string(any.found()) + ", brute force " + std::to_string(brute.t) +
                       " (triangle " + std::to_string(brute.triangle) + ")");
        };
        judge("shell", shell);
        judge("kd-rope", kdrope);
    }
    return outcome::served;
}

} // namespace shell::fuzz
