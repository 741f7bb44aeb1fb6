/// Fuzz harnesses: each takes arbitrary bytes and holds one property for every input: the input is
/// refused with the library's documented error, or it is served, and served correctly (traced like
/// the exact oracle). A broken property aborts with a message; libFuzzer reports that (and any
/// memory error, undefined behaviour, hang or undocumented exception) as a crash and keeps the
/// input. tests/fuzz/CMakeLists.txt builds each harness as a libFuzzer target; the doctest suites
/// replay the seeds and the kept inputs of tests/fuzz/regressions through the same functions.
#pragma once

#include "judge.hpp"

#include "shell/io/metaimage.hpp"
#include "shell/io/ray_file.hpp"
#include "shell/io/scene_file.hpp"

#include <zlib.h>

#include <algorithm>
#include <array>
#include <cfloat>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <span>
#include <sstream>
#include <string>
#include <vector>

namespace shell::fuzz {

namespace detail {

inline std::uint32_t crc(bytes data) {
    return std::uint32_t(crc32(0L, data.data(), uInt(data.size())));
}

} // namespace detail

/// A ray file's contents (first byte: CSV if odd, binary if even): refused as malformed, or read;
/// every ray read is then refused as invalid or traced like the oracle through every structure of
/// a fixed scene (world coordinates as read).
inline outcome ray_file(bytes data) {
    if (data.empty()) return outcome::refused;
    const bool csv = data[0] % 2 == 1;
    std::istringstream in(std::string(data.begin() + 1, data.end()));
    std::vector<ray> rays;
    try {
        rays = io::parse_rays(in, "input", csv);
    } catch (const io::io_error&) {
        return outcome::refused;
    }
    if (rays.size() > 64) rays.resize(64);
    detail::judge_all(detail::ray_scene(), rays);
    return outcome::served;
}

/// Hostile rays: float32 records in the scene grid's index space (NaN, infinities, denormals,
/// zero directions and lengths, t_min > t_max, origins on region corners are all a bit pattern
/// away), each refused as invalid or traced like the oracle through every structure.
inline outcome hostile_rays(bytes data) {
    const testing::scene<density>& s = detail::ray_scene();
    const std::vector<ray> rays = detail::index_space_rays(s.parts.grid, data);
    detail::judge_all(s, rays);
    return rays.empty() ? outcome::refused : outcome::served;
}

/// A custom partition from the bytes: a grid of 1..9 voxels a side, then either (first byte
/// even) a guillotine partition cut as the bytes say, or (odd) raw boxes, likely invalid. An
/// invalid partition must be refused with partition_error; a valid one must build every structure
/// and trace the remaining bytes' rays (index space) and the adversarial set like the oracle.
inline outcome partition(bytes data) {
    byte_source in{data};
    const bool raw_boxes = in.byte() % 2 == 1;
    grid g;
    for (int a = 0; a < 3; ++a) g.dims[a] = in.in(1, 9);
    g.spacing = {0.5 + in.in(0, 3) * 0.25, 1.0, 0.5 + in.in(0, 3) * 0.5};
    std::vector<box> boxes;
    if (raw_boxes) {
        const int count = in.in(1, 12);
        for (int i = 0; i < count; ++i) {
            box b;
            for (int a = 0; a < 3; ++a) b.lo[a] = in.in(-1, g.dims[a]);
            for (int a = 0; a < 3; ++a) b.hi[a] = in.in(-1, g.dims[a]);
            boxes.push_back(b);
        }
    } else {
        detail::guillotine(in, grid_box(g), 64, boxes);
    }
    testing::scene<density> s;
    try {
        validate_partition(g, boxes);
        s = testing::make_scene<density>(detail::painted(g, boxes), boxes);
    } catch (const partition_error&) {
        if (!raw_boxes) broken("a guillotine partition was refused");
        return outcome::refused;
    }
    std::vector<ray> rays = testing::adversarial_rays(g);
    const std::vector<ray> more = detail::index_space_rays(g, data.subspan(in.at));
    rays.insert(rays.end(), more.begin(), more.end());
    detail::judge_all(s, rays);
    return outcome::served;
}

/// A MetaImage file's contents through the dependency-free reader: refused with runtime_error, or
/// read into a valid grid whose voxel count matches.
inline outcome metaimage_file(bytes data) {
    std::istringstream in(std::string(data.begin(), data.end()));
    try {
        const volume<float> v = io::read_metaimage(in, "input");
        validate(v.grid);
        if (v.values.size() != v.grid.voxel_count()) broken("read_metaimage: voxel count");
    } catch (const std::runtime_error&) {
        return outcome::refused;
    }
    return outcome::served;
}

/// A scene file's bytes without their checksum (the harness appends it, so that inputs reach the
/// checks behind it): refused with io_error, or loaded into a scene whose Shell and Kd-rope trace
/// like the oracle over the loaded partition.
inline outcome scene_file(bytes data) {
    std::vector<unsigned char> file(data.begin(), data.end());
    const std::uint32_t sum = detail::crc(data);
    file.resize(file.size() + 4);
    std::memcpy(file.data() + data.size(), &sum, 4);
    const std::uint32_t layout = file.size() >= 24 ? file[16] : 0;
    auto judge_loaded = [&](auto loaded) {
        const grid& g = loaded.parts.grid;
        if (g.voxel_count() > (1u << 16)) return; // served; too large to paint for the oracle
        volume<float> v(g);
        for (std::size_t id = 0; id < loaded.parts.boxes.size(); ++id)
            for_each_voxel(loaded.parts.boxes[id],
                           [&](const index3& p) { v.at(p) = float(loaded.parts.values[id]); });
        const testing::scene<density> s = testing::make_tree_scene<density>(
            v, hierarchical_partition{loaded.parts.boxes, loaded.tree});
        const std::vector<ray> rays = testing::adversarial_rays(g);
        detail::judge("loaded shell", loaded.shell, s, rays);
        detail::judge("kd-rope", build_kdrope(s.parts, *s.tree), s, rays);
    };
    try {
        if (layout == SHELL_LAYOUT_FACES)
            judge_loaded(io::parse_scene<density, faces_layout>(file, "input"));
        else if (layout == SHELL_LAYOUT_COMPRESSED)
            judge_loaded(io::parse_scene<density, compressed_layout>(file, "input"));
        else if (layout == SHELL_LAYOUT_NARROW)
            judge_loaded(io::parse_scene<density, narrow_layout>(file, "input"));
        else
            judge_loaded(io::parse_scene<density, paper_layout>(file, "input"));
    } catch (const io::io_error&) {
        return outcome::refused;
    }
    return outcome::served;
}

} // namespace shell::fuzz
