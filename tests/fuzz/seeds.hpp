/// Seed inputs of the fuzz harnesses: well-formed inputs each harness must serve, from which the
/// fuzzer mutates (tests/fuzz/make_seeds writes them; the doctest suites replay them).
#pragma once

#include "harnesses.hpp"

#include "shell/phantom.hpp"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>
#include <vector>

namespace shell::fuzz {

struct seed {
    std::string name;
    std::vector<std::uint8_t> data;
};

namespace detail {

inline std::vector<std::uint8_t> text(std::uint8_t first, const std::string& s) {
    const std::string all = char(first) + s;
    return {all.begin(), all.end()};
}

inline void put_floats(std::vector<std::uint8_t>& out, std::initializer_list<float> values) {
    for (float v : values) {
        const auto* p = reinterpret_cast<const std::uint8_t*>(&v);
        out.insert(out.end(), p, p + 4);
    }
}

inline std::vector<std::uint8_t> file_bytes(const std::filesystem::path& path) {
    std::ifstream in(path, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

} // namespace detail

/// Index-space records: axis-aligned on integer lines, through a corner, starting on a region
/// corner, a zero-length interval inside, denormal components, and invalid ones.
inline std::vector<seed> hostile_ray_seeds() {
    const float inf = std::numeric_limits<float>::infinity();
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const float tiny = std::numeric_limits<float>::denorm_min();
    std::vector<std::uint8_t> valid, invalid;
    detail::put_floats(valid, {-1, 2, 3, 1, 0, 0, 0, inf});
    detail::put_floats(valid, {0, 0, 0, 1, 1, 1, 0, inf});
    detail::put_floats(valid, {3, 3, 2, -1, 0.5f, 2, 0, 4});
    detail::put_floats(valid, {2.5f, 2.5f, 2.5f, 1, 1, 0, 1, 1});
    detail::put_floats(valid, {-2, 1, 1, 1, tiny, -tiny, 0, inf});
    detail::put_floats(valid, {7, 6, 5, -7, -6, -5, 0, 1});
    detail::put_floats(invalid, {nan, 0, 0, 1, 0, 0, 0, inf});
    detail::put_floats(invalid, {0, 0, 0, 0, 0, 0, 0, inf});
    detail::put_floats(invalid, {0, 0, 0, 1, 0, 0, 2, 1});
    return {{"valid", valid}, {"invalid", invalid}};
}

inline std::vector<seed> ray_file_seeds() {
    std::vector<std::uint8_t> binary{0};
    detail::put_floats(binary,
                       {-5, 2, 3, 1, 0.1f, 0.2f, 0, std::numeric_limits<float>::infinity()});
    return {{"csv", detail::text(1, "ox,oy,oz,dx,dy,dz,t_min,t_max\n"
                                    "# comment\n"
                                    "-5,2,3,1,0,0\n"
                                    "0,1.5,2,0,1,1,0,inf\n"
                                    "-2,1,0.5,1,0.75,1.25,0.5,3\n")},
            {"binary", binary}};
}

inline std::vector<seed> partition_seeds() {
    return {{"guillotine", {0, 5, 4, 3, 1, 2, 200, 130, 95, 250, 70, 180, 66, 140}},
            {"one-box", {1, 2, 2, 2, 0, 0, 0, 1, 1, 1, 3, 3, 3}},
            {"two-boxes", {1, 1, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 2, 1, 1, 2, 1, 1}}};
}

/// Scene files of a small phantom in every layout, without their checksum.
inline std::vector<seed> scene_file_seeds() {
    const volume<float> v = thorax_phantom({6, 5, 4});
    std::vector<box> boxes;
    const std::vector<seed> partitions = partition_seeds(); // the bytes outlive `cuts`
    byte_source cuts{partitions[0].data};
    detail::guillotine(cuts, grid_box(v.grid), 8, boxes);
    const shell::partition<density> parts = make_partition<density>(v, boxes);
    const split_tree tree = derive_split_tree(v.grid, boxes);
    const std::filesystem::path path =
        std::filesystem::temp_directory_path() / ("shell-fuzz-seed-" + std::to_string(::getpid()));
    std::vector<seed> out;
    auto add = [&](const char* name, const auto& shell) {
        io::save_scene(path.string(), parts, tree, shell, true);
        std::vector<std::uint8_t> bytes = detail::file_bytes(path);
        bytes.resize(bytes.size() - 4);
        out.push_back({name, bytes});
    };
    add("paper", build_shell<density, paper_layout>(parts));
    add("faces", build_shell<density, faces_layout>(parts));
    add("compressed", build_shell<density, compressed_layout>(parts));
    add("narrow", build_shell<density, narrow_layout>(parts));
    std::filesystem::remove(path);
    return out;
}

/// A MetaImage file (every element type the dependency-free reader takes).
inline std::vector<seed> metaimage_file_seeds() {
    std::vector<seed> out;
    const std::pair<const char*, int> types[] = {
        {"MET_SHORT", 2}, {"MET_USHORT", 2}, {"MET_UCHAR", 1}, {"MET_FLOAT", 4}};
    for (const auto& [type, size] : types) {
        const std::string header = std::string("ObjectType = Image\nNDims = 3\nDimSize = 4 3 2\n"
                                               "ElementSpacing = 0.5 0.75 2\nOffset = -1 0 3\n"
                                               "ElementType = ") +
                                   type + "\nElementDataFile = LOCAL\n";
        std::vector<std::uint8_t> bytes(header.begin(), header.end());
        for (int i = 0; i < 24 * size; ++i) bytes.push_back(std::uint8_t(i * 37 % 128));
        out.push_back({type, bytes});
    }
    return out;
}

/// One small mesh per format the mesh reader takes (the first byte picks the extension and the
/// grid's resolution): a closed tetrahedron (OFF), a non-planar quad (OBJ), a triangle (ASCII
/// PLY), a flat triangle (ASCII STL).
inline std::vector<seed> mesh_file_seeds() {
    using detail::text;
    return {{"tetrahedron.off", text(0, "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n"
                                        "3 0 3 2\n3 1 2 3\n")},
            {"quad.obj", text(1 + 4 * 3, "v 0 0 0\nv 2 0 0\nv 2 1 0\nv 0 1 0.5\nf 1 2 3 4\n")},
            {"triangle.ply",
             text(2 + 4 * 1, "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                             "property float y\nproperty float z\nelement face 1\n"
                             "property list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n"
                             "0 1 1\n3 0 1 2\n")},
            {"flat.stl",
             text(3 + 4 * 5, "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"
                             "vertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n")}};
}

} // namespace shell::fuzz
