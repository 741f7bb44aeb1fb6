/// Saved scenes (`shellrt build` writes them, `shellrt drr` reads them): a partition, its split
/// tree and its built Shell, so that a scene is built once and traced many times.
///
/// Format, little-endian, version 2 (version 1, written before the unit layouts, is version 2
/// without the layout word, and holds the paper layout):
///
///     "SHELLSCN"  u32 version  u32 attribute (0 density, 1 label)
///     u32 layout (SHELL_LAYOUT_*: 0 paper, 1 faces, 2 compressed)
///     i32 dims[3]  f64 spacing[3]  f64 origin[3]
///     u64 regions  u64 tree_nodes  u64 units
///     regions x {i32 lo[3], i32 hi[3]}        the boxes
///     regions x u32                           encoded region values
///     tree_nodes x {i32 axis, i32 position, u32 left, u32 right, u32 region}
///     regions x u32                           each region's first shell unit
///     units x {u32 lo, hi, base, attribute}   the Shell units
///     u32 CRC-32 (zlib) of every byte before it
///
/// A file whose sizes do not add up, whose checksum differs, or whose version is unknown is
/// refused with the reason; nothing is allocated from a size before it is checked against the
/// file's length.
#pragma once

#include "shell/io/atomic_file.hpp"
#include "shell/io/io_error.hpp"
#include "shell/shell.hpp"
#include "shell/split_tree.hpp"

#include <zlib.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <string>
#include <type_traits>
#include <vector>

namespace shell::io {

inline constexpr char scene_magic[8] = {'S', 'H', 'E', 'L', 'L', 'S', 'C', 'N'};
inline constexpr std::uint32_t scene_version = 2;

template <attribute A, shell_layout L = paper_layout>
struct saved_scene {
    partition<A> parts;
    split_tree tree;
    shell_structure<A, L> shell;
};

/// The layouts a scene file may hold, by their SHELL_LAYOUT_* id.
inline std::string layout_name(std::uint32_t id) {
    switch (id) {
    case SHELL_LAYOUT_PAPER:
        return paper_layout::name;
    case SHELL_LAYOUT_FACES:
        return faces_layout::name;
    case SHELL_LAYOUT_COMPRESSED:
        return compressed_layout::name;
    default:
        return "unknown layout " + std::to_string(id);
    }
}

namespace detail {

template <attribute A>
constexpr std::uint32_t attribute_id() {
    static_assert(std::is_same_v<A, density> || std::is_same_v<A, label>,
                  "scene files hold density or label attributes");
    return std::is_same_v<A, density> ? 0u : 1u;
}

struct writer {
    std::vector<unsigned char> bytes;
    void put_bytes(const void* data, std::size_t size) {
        if (size == 0) return;
        const std::size_t at = bytes.size();
        bytes.resize(at + size);
        std::memcpy(bytes.data() + at, data, size);
    }
    template <class T>
    void put(const T& value) {
        static_assert(std::is_trivially_copyable_v<T>);
        put_bytes(&value, sizeof(T));
    }
    template <class T>
    void put_all(const std::vector<T>& values) {
        put_bytes(values.data(), values.size() * sizeof(T));
    }
};

struct reader {
    const std::vector<unsigned char>& bytes;
    std::size_t at = 0;
    const std::string& path;
    template <class T>
    T get() {
        T value;
        if (at + sizeof(T) > bytes.size()) throw io_error(path + ": scene file is truncated");
        std::memcpy(&value, bytes.data() + at, sizeof(T));
        at += sizeof(T);
        return value;
    }
    template <class T>
    std::vector<T> get_all(std::uint64_t count) {
        if (count > (bytes.size() - at) / sizeof(T))
            throw io_error(path + ": scene file is truncated or its sizes are corrupt");
        std::vector<T> out(count);
        if (count > 0) std::memcpy(out.data(), bytes.data() + at, count * sizeof(T));
        at += count * sizeof(T);
        return out;
    }
};

inline std::uint32_t crc(const unsigned char* data, std::size_t size) {
    uLong value = crc32(0L, Z_NULL, 0);
    while (size > 0) {
        const uInt chunk = uInt(std::min<std::size_t>(size, 1u << 30));
        value = crc32(value, data, chunk);
        data += chunk;
        size -= chunk;
    }
    return std::uint32_t(value);
}

} // namespace detail

/// Writes a scene atomically; refuses an existing file unless `overwrite`.
template <attribute A, shell_layout L>
void save_scene(const std::string& path, const partition<A>& parts, const split_tree& tree,
                const shell_structure<A, L>& shell, bool overwrite) {
    check_writable(path, overwrite);
    detail::writer w;
    w.put_bytes(scene_magic, sizeof scene_magic);
    w.put(scene_version);
    w.put(detail::attribute_id<A>());
    w.put(std::uint32_t(L::id));
    for (int a = 0; a < 3; ++a) w.put(std::int32_t(parts.grid.dims[a]));
    for (int a = 0; a < 3; ++a) w.put(parts.grid.spacing[a]);
    for (int a = 0; a < 3; ++a) w.put(parts.grid.origin[a]);
    w.put(std::uint64_t(parts.boxes.size()));
    w.put(std::uint64_t(tree.nodes.size()));
    w.put(std::uint64_t(shell.units.size()));
    for (const box& b : parts.boxes)
        for (const index3* corner : {&b.lo, &b.hi})
            for (int a = 0; a < 3; ++a) w.put(std::int32_t((*corner)[a]));
    for (const auto& value : parts.values) w.put(A::encode(value));
    for (const split_node& n : tree.nodes) {
        w.put(n.axis);
        w.put(n.position);
        w.put(n.left);
        w.put(n.right);
        w.put(n.region);
    }
    w.put_all(shell.bases);
    w.put_all(shell.units);
    w.put(detail::crc(w.bytes.data(), w.bytes.size()));
    write_atomically(path,
                     [&](std::FILE* f) { std::fwrite(w.bytes.data(), 1, w.bytes.size(), f); });
}

namespace detail {

struct scene_header {
    std::uint32_t attribute = 0;
    std::uint32_t layout = SHELL_LAYOUT_PAPER;
};

/// The header after the magic; version 1 has no layout word and holds the paper layout.
inline scene_header read_header(reader& r, const std::string& path) {
    const auto version = r.get<std::uint32_t>();
    if (version != 1 && version != scene_version)
        throw io_error(path + ": scene file version " + std::to_string(version) +
                       " is not supported (this build reads versions 1 and 2)");
    scene_header h;
    h.attribute = r.get<std::uint32_t>();
    if (version == scene_version) h.layout = r.get<std::uint32_t>();
    return h;
}

} // namespace detail

/// The Shell layout a scene file holds (a SHELL_LAYOUT_* id), read from its header.
inline std::uint32_t scene_layout(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw io_error(path + ": cannot open the scene file");
    std::vector<unsigned char> head(8 + 3 * 4, 0);
    in.read(reinterpret_cast<char*>(head.data()), std::streamsize(head.size()));
    head.resize(std::size_t(in.gcount()));
    if (head.size() < 8 || std::memcmp(head.data(), scene_magic, 8) != 0)
        throw io_error(path + ": not a shell scene file");
    detail::reader r{head, 8, path};
    return detail::read_header(r, path).layout;
}

/// A scene from the bytes of a scene file (`name` names it in errors), with the same attribute
/// policy and layout. Everything a walk will follow is checked before it is returned: the boxes
/// tile the grid (through the split tree, whose leaves must be exactly the boxes), and the stored
/// Shell is exactly the one its partition builds, so that a file altered behind a valid checksum
/// is refused rather than traced. Nothing is allocated from a size before it is checked against
/// the bytes there are; the checks allocate no voxel-sized map.
template <attribute A, shell_layout L = paper_layout>
saved_scene<A, L> parse_scene(const std::vector<unsigned char>& bytes, const std::string& name) {
    if (bytes.size() < 8 + 4 || std::memcmp(bytes.data(), scene_magic, 8) != 0)
        throw io_error(name + ": not a shell scene file");
    std::uint32_t stored_crc;
    std::memcpy(&stored_crc, bytes.data() + bytes.size() - 4, 4);
    if (detail::crc(bytes.data(), bytes.size() - 4) != stored_crc)
        throw io_error(name + ": scene file is corrupt (checksum mismatch) or truncated");
    detail::reader r{bytes, 8, name};
    const detail::scene_header header = detail::read_header(r, name);
    if (header.attribute != detail::attribute_id<A>())
        throw io_error(name + ": scene holds another attribute type");
    if (header.layout != std::uint32_t(L::id))
        throw io_error(name + ": scene holds the " + layout_name(header.layout) +
                       " layout, not the " + L::name + " layout");
    saved_scene<A, L> s;
    grid g;
    for (int a = 0; a < 3; ++a) g.dims[a] = r.get<std::int32_t>();
    for (int a = 0; a < 3; ++a) g.spacing[a] = r.get<double>();
    for (int a = 0; a < 3; ++a) g.origin[a] = r.get<double>();
    try {
        validate(g);
    } catch (const std::invalid_argument& e) {
        throw io_error(name + ": scene " + e.what());
    }
    const auto regions = r.get<std::uint64_t>();
    const auto nodes = r.get<std::uint64_t>();
    const auto units = r.get<std::uint64_t>();
    if (regions == 0 || regions > bytes.size() || nodes != 2 * regions - 1 || units > bytes.size())
        throw io_error(name + ": scene file sizes are corrupt");
    const auto raw_boxes = r.get_all<std::int32_t>(regions * 6);
    const auto encoded = r.get_all<std::uint32_t>(regions);
    s.parts.grid = g;
    s.parts.boxes.resize(regions);
    for (std::size_t i = 0; i < regions; ++i) {
        box& b = s.parts.boxes[i];
        for (int a = 0; a < 3; ++a) {
            b.lo[a] = raw_boxes[6 * i + a];
            b.hi[a] = raw_boxes[6 * i + 3 + a];
            if (b.lo[a] < 0 || b.hi[a] >= g.dims[a] || b.lo[a] > b.hi[a])
                throw io_error(name + ": scene box " + std::to_string(i) +
                               " lies outside its grid");
        }
        s.parts.values.push_back(A::decode(encoded[i]));
        if constexpr (std::is_floating_point_v<typename A::value_type>)
            if (!std::isfinite(s.parts.values.back()))
                throw io_error(name + ": scene region " + std::to_string(i) +
                               " has a value that is not finite");
    }
    static_assert(sizeof(split_node) == 20, "split nodes are stored as five 32-bit words");
    const auto raw_nodes = r.get_all<split_node>(nodes);
    s.tree.nodes.assign(raw_nodes.begin(), raw_nodes.end());
    try {
        validate_split_tree(g, s.tree, s.parts.boxes);
    } catch (const std::invalid_argument& e) {
        throw io_error(name + ": scene split tree is invalid: " + e.what());
    }
    const auto bases = r.get_all<std::uint32_t>(regions);
    const auto stored = r.get_all<shell_unit>(units);
    if (r.at + 4 != bytes.size()) throw io_error(name + ": scene file has trailing bytes");
    const auto region_at = [&](const index3& v) { return locate_region(s.tree, v); };
    try {
        const shell_plan<L> plan = plan_shell<L>(s.parts, region_at);
        if (plan.units != units)
            throw io_error(name + ": scene holds " + std::to_string(units) +
                           " Shell units where its partition needs " + std::to_string(plan.units));
        s.shell = build_shell(s.parts, plan, region_at);
    } catch (const std::logic_error& e) { // partition_error, layout_error
        throw io_error(name + ": scene cannot be rebuilt: " + e.what());
    }
    if (s.shell.bases != bases ||
        std::memcmp(s.shell.units.data(), stored.data(), units * sizeof(shell_unit)) != 0)
        throw io_error(name + ": scene's Shell differs from the one its partition builds "
                              "(altered after it was written?)");
    return s;
}

/// Reads a scene saved by save_scene with the same attribute policy and layout (parse_scene).
template <attribute A, shell_layout L = paper_layout>
saved_scene<A, L> load_scene(const std::string& path) {
    std::ifstream in(path, std::ios::binary | std::ios::ate);
    if (!in) throw io_error(path + ": cannot open the scene file");
    // One read of the whole file, at the disk's speed.
    std::vector<unsigned char> bytes(std::size_t(in.tellg()));
    in.seekg(0);
    if (!in.read(reinterpret_cast<char*>(bytes.data()), std::streamsize(bytes.size())))
        throw io_error(path + ": reading the scene file failed");
    return parse_scene<A, L>(bytes, path);
}

} // namespace shell::io
