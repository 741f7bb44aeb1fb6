/// Saved scenes (`shellrt build` writes them, `shellrt drr` reads them): a partition, its split
/// tree and its built Shell, so that a scene is built once and traced many times.
///
/// Format, little-endian, version 4 (version 3 is version 4 without the label table; version 2
/// is version 3 without the deviations; version 1, written before the unit layouts, is version 2
/// without the layout word and holds the paper layout):
///
///     "SHELLSCN"  u32 version  u32 attribute (0 density, 1 label)
///     u32 layout (SHELL_LAYOUT_*: 0 paper, 1 faces, 2 compressed, 3 narrow)
///     i32 dims[3]  f64 spacing[3]  f64 origin[3]
///     u64 regions  u64 tree_nodes  u64 units
///     label scenes only: u32 channels, channels x u32 labels
///                                             the label of each channel (a region value); a
///                                             region of value `channels` holds a label not
///                                             chosen. 0 channels: the region values are labels
///     regions x {i32 lo[3], i32 hi[3]}        the boxes
///     regions x u32                           encoded region values
///     regions x f32                           each region's largest |voxel - value| (NaN: not
///                                             known), so that a lossy scene states its bound
///     tree_nodes x {i32 axis, i32 position, u32 left, u32 right, u32 region}
///     regions x u32                           each region's first shell unit
///     units x {u32 lo, hi, base, attribute}   the Shell units (narrow: its words, 4 to a unit,
///                                             then its region records)
///     u32 CRC-32 (zlib) of every byte before it
///
/// A file whose sizes do not add up, whose checksum differs, or whose version is unknown is
/// refused with the reason; nothing is allocated from a size before it is checked against the
/// file's length.
#pragma once

#include "shell/io/atomic_file.hpp"
#include "shell/io/io_error.hpp"
#include "shell/labels.hpp"
#include "shell/parallel.hpp"
#include "shell/shell.hpp"
#include "shell/split_tree.hpp"

#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

namespace shell::io {

inline constexpr char scene_magic[8] = {'S', 'H', 'E', 'L', 'L', 'S', 'C', 'N'};
inline constexpr std::uint32_t scene_version = 4;

template <attribute A, shell_layout L = paper_layout>
struct saved_scene {
    partition<A> parts;
    split_tree tree;
    shell_structure<A, L> shell;
    /// Per region, the largest |voxel - region value| of the volume it was built from (all 0:
    /// lossless); empty where the file does not say (written before version 3, or without them).
    std::vector<float> deviations;
    /// A label scene's channels: the label each region value stands for (a value of
    /// labels.size() holds a label not chosen); empty where the values are labels themselves,
    /// and for densities.
    std::vector<std::uint32_t> labels;
};

/// The layout a scene file's SHELL_LAYOUT_* id names (shell::layouts), or what is wrong with it.
inline std::string layout_name(std::uint32_t id) {
    std::string out = "unknown layout " + std::to_string(id);
    any_layout([&](auto tag) {
        using L = typename decltype(tag)::type;
        if (std::uint32_t(L::id) != id) return false;
        out = L::name;
        return true;
    });
    return out;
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

/// CRC-32 of `size` bytes following `data`, continuing `value` (a CRC of the bytes before them),
/// over every core: chunks are checksummed apart and combined.
inline std::uint32_t crc(const unsigned char* data, std::size_t size, std::uint32_t value = 0) {
    constexpr std::size_t chunk = std::size_t(1) << 26;
    const std::size_t chunks = (size + chunk - 1) / chunk;
    std::vector<uLong> sums(chunks);
    parallel_for(
        chunks,
        [&](std::size_t i) {
            const std::size_t length = std::min(chunk, size - i * chunk);
            sums[i] = crc32(crc32(0L, Z_NULL, 0), data + i * chunk, uInt(length));
        },
        1);
    uLong out = value;
    for (std::size_t i = 0; i < chunks; ++i)
        out = crc32_combine(out, sums[i], z_off_t(std::min(chunk, size - i * chunk)));
    return std::uint32_t(out);
}

/// Refuses a label table that is not distinct labels up to 2^24 - 1, or region values beyond it
/// (a channel, or `labels.size()` for a label not chosen); `where` opens the message.
template <class Values>
void check_label_table(const std::vector<std::uint32_t>& labels, const Values& values,
                       const std::string& where) {
    require_channel_labels(labels, where, " stands for two channels");
    if (labels.empty()) return;
    for (std::size_t i = 0; i < values.size(); ++i)
        if (values[i] > labels.size())
            throw std::invalid_argument(where + "region " + std::to_string(i) + " is channel " +
                                        std::to_string(values[i]) + " of " +
                                        std::to_string(labels.size()));
}

} // namespace detail

/// Writes a scene atomically; refuses an existing file unless `overwrite`. `deviations` (one per
/// region, finite and >= 0) say how far each region's value lies from its voxels; empty: not
/// known, and a scene traced from the file states no bound. `labels` (label scenes only): the
/// label of each channel the region values name (saved_scene::labels).
template <attribute A, shell_layout L>
void save_scene(const std::string& path, const partition<A>& parts, const split_tree& tree,
                const shell_structure<A, L>& shell, bool overwrite,
                const std::vector<float>& deviations = {},
                const std::vector<std::uint32_t>& labels = {}) {
    if (!deviations.empty() && deviations.size() != parts.regions())
        throw std::invalid_argument("a scene needs one deviation per region");
    for (float d : deviations)
        if (!(std::isfinite(d) && d >= 0.0f))
            throw std::invalid_argument("a region's deviation must be finite and at least 0");
    if constexpr (std::is_same_v<A, label>)
        detail::check_label_table(labels, parts.values, "a scene's ");
    else if (!labels.empty())
        throw std::invalid_argument("only a label scene has a label table");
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
    if constexpr (std::is_same_v<A, label>) {
        w.put(std::uint32_t(labels.size()));
        w.put_all(labels);
    }
    for (const box& b : parts.boxes)
        for (const index3* corner : {&b.lo, &b.hi})
            for (int a = 0; a < 3; ++a) w.put(std::int32_t((*corner)[a]));
    for (const auto& value : parts.values) w.put(A::encode(value));
    for (std::size_t i = 0; i < parts.regions(); ++i)
        w.put(deviations.empty() ? std::numeric_limits<float>::quiet_NaN() : deviations[i]);
    for (const split_node& n : tree.nodes) {
        w.put(n.axis);
        w.put(n.position);
        w.put(n.left);
        w.put(n.right);
        w.put(n.region);
    }
    w.put_all(shell.bases);
    // The units, nearly all of the file, go out from the structure itself, not through a copy.
    const auto* units = reinterpret_cast<const unsigned char*>(shell.units.data());
    const std::size_t unit_bytes = shell.units.size() * sizeof(shell_unit);
    const std::uint32_t sum =
        detail::crc(units, unit_bytes, detail::crc(w.bytes.data(), w.bytes.size()));
    write_atomically(path, [&](std::FILE* f) {
        std::fwrite(w.bytes.data(), 1, w.bytes.size(), f);
        if (unit_bytes > 0) std::fwrite(units, 1, unit_bytes, f);
        std::fwrite(&sum, sizeof sum, 1, f);
    });
}

namespace detail {

struct scene_header {
    std::uint32_t version = scene_version;
    std::uint32_t attribute = 0;
    std::uint32_t layout = SHELL_LAYOUT_PAPER;
};

/// The header after the magic; version 1 has no layout word and holds the paper layout.
inline scene_header read_header(reader& r, const std::string& path) {
    scene_header h;
    h.version = r.get<std::uint32_t>();
    if (h.version < 1 || h.version > scene_version)
        throw io_error(path + ": scene file version " + std::to_string(h.version) +
                       " is not supported (this build reads versions 1 to " +
                       std::to_string(scene_version) + ")");
    h.attribute = r.get<std::uint32_t>();
    if (h.version >= 2) h.layout = r.get<std::uint32_t>();
    return h;
}

/// A scene file's header, read from its first bytes alone.
inline scene_header read_scene_header(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw io_error(path + ": cannot open the scene file");
    std::vector<unsigned char> head(8 + 3 * 4, 0);
    in.read(reinterpret_cast<char*>(head.data()), std::streamsize(head.size()));
    head.resize(std::size_t(in.gcount()));
    if (head.size() < 8 || std::memcmp(head.data(), scene_magic, 8) != 0)
        throw io_error(path + ": not a shell scene file");
    reader r{head, 8, path};
    return read_header(r, path);
}

} // namespace detail

/// The Shell layout a scene file holds (a SHELL_LAYOUT_* id), read from its header.
inline std::uint32_t scene_layout(const std::string& path) {
    return detail::read_scene_header(path).layout;
}

/// Whether a scene file holds labels (a label attribute) rather than densities, from its header.
inline bool holds_labels(const std::string& path) {
    const std::uint32_t attribute = detail::read_scene_header(path).attribute;
    if (attribute > 1)
        throw io_error(path + ": scene holds unknown attribute type " + std::to_string(attribute));
    return attribute == 1;
}

namespace detail {

/// What the header says of the sections that follow it, checked against the file's length.
struct scene_sizes {
    scene_header header;
    grid g;
    std::uint64_t regions = 0, nodes = 0, units = 0;
    std::uint32_t labels = 0; ///< a label scene's channels (version 4 on)
    std::size_t units_at = 0; ///< byte offset of the first Shell unit
};

/// Bytes load_scene reads before it knows the sizes: a version-4 label scene's header with its
/// channel count (the other headers are shorter).
inline constexpr std::size_t header_bytes = 108;

/// Reads the header (r just past the magic) of a file of `file_size` bytes: nothing is sized
/// from a count before the count is checked against the length.
inline scene_sizes read_sizes(reader& r, std::uint64_t file_size, const std::string& name) {
    scene_sizes z;
    z.header = read_header(r, name);
    for (int a = 0; a < 3; ++a) z.g.dims[a] = r.get<std::int32_t>();
    for (int a = 0; a < 3; ++a) z.g.spacing[a] = r.get<double>();
    for (int a = 0; a < 3; ++a) z.g.origin[a] = r.get<double>();
    try {
        validate(z.g);
    } catch (const std::invalid_argument& e) {
        throw io_error(name + ": scene " + e.what());
    }
    z.regions = r.get<std::uint64_t>();
    z.nodes = r.get<std::uint64_t>();
    z.units = r.get<std::uint64_t>();
    if (z.regions == 0 || z.regions > file_size || z.nodes != 2 * z.regions - 1 ||
        z.units > file_size)
        throw io_error(name + ": scene file sizes are corrupt");
    if (z.header.version >= 4 && z.header.attribute == 1) {
        z.labels = r.get<std::uint32_t>();
        if (z.labels > file_size / 4) throw io_error(name + ": scene file sizes are corrupt");
    }
    const std::size_t per_region = 24 + 4 + 4 + (z.header.version >= 3 ? 4 : 0);
    z.units_at = r.at + std::size_t(z.labels) * 4 + std::size_t(z.regions) * per_region +
                 std::size_t(z.nodes) * 20;
    const std::uint64_t expected = z.units_at + z.units * sizeof(shell_unit) + 4;
    if (file_size > expected) throw io_error(name + ": scene file has trailing bytes");
    if (file_size < expected)
        throw io_error(name + ": scene file is truncated or its sizes are corrupt");
    return z;
}

/// The scene of a file whose checksum was verified: `head` holds its bytes up to the first unit
/// (or more), `units` its Shell units. Everything a walk will follow is checked before it is
/// returned: the boxes tile the grid (through the split tree, whose leaves must be exactly the
/// boxes), and the stored Shell is exactly the one its partition builds (shell_difference, one
/// pass over the units and no rebuild), so that a file altered behind a valid checksum is
/// refused rather than traced. The checks allocate no voxel-sized map.
template <attribute A, shell_layout L>
saved_scene<A, L> parse_sections(const std::vector<unsigned char>& head, std::uint64_t file_size,
                                 std::vector<shell_unit> units, const std::string& name) {
    reader r{head, 8, name};
    const scene_sizes z = read_sizes(r, file_size, name);
    if (z.header.attribute != attribute_id<A>())
        throw io_error(name + ": scene holds another attribute type");
    if (z.header.layout != std::uint32_t(L::id))
        throw io_error(name + ": scene holds the " + layout_name(z.header.layout) +
                       " layout, not the " + L::name + " layout");
    const grid& g = z.g;
    saved_scene<A, L> s;
    s.labels = r.get_all<std::uint32_t>(z.labels);
    const auto raw_boxes = r.get_all<std::int32_t>(z.regions * 6);
    const auto encoded = r.get_all<std::uint32_t>(z.regions);
    s.parts.grid = g;
    s.parts.boxes.resize(z.regions);
    s.parts.values.reserve(z.regions);
    for (std::size_t i = 0; i < z.regions; ++i) {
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
    try {
        detail::check_label_table(s.labels, s.parts.values, name + ": scene's ");
    } catch (const std::invalid_argument& e) {
        throw io_error(e.what());
    }
    if (z.header.version >= 3) {
        // All NaN: not known. Otherwise every one must be a distance.
        std::vector<float> deviations = r.get_all<float>(z.regions);
        if (!std::all_of(deviations.begin(), deviations.end(),
                         [](float d) { return std::isnan(d); })) {
            for (std::size_t i = 0; i < deviations.size(); ++i)
                if (!(std::isfinite(deviations[i]) && deviations[i] >= 0.0f))
                    throw io_error(name + ": scene region " + std::to_string(i) +
                                   " has a deviation that is negative or not finite");
            s.deviations = std::move(deviations);
        }
    }
    static_assert(sizeof(split_node) == 20, "split nodes are stored as five 32-bit words");
    const auto raw_nodes = r.get_all<split_node>(z.nodes);
    s.tree.nodes.assign(raw_nodes.begin(), raw_nodes.end());
    try {
        validate_split_tree(g, s.tree, s.parts.boxes);
    } catch (const std::invalid_argument& e) {
        throw io_error(name + ": scene split tree is invalid: " + e.what());
    }
    std::vector<std::uint32_t> bases = r.get_all<std::uint32_t>(z.regions);
    try {
        const shell_plan<L> plan = plan_shell_from_units<L>(s.parts, bases, units);
        if (plan.units != z.units)
            throw io_error(name + ": scene holds " + std::to_string(z.units) +
                           " Shell units where its partition needs " + std::to_string(plan.units));
        const std::string difference = shell_difference(s.parts, plan, bases, units);
        if (!difference.empty())
            throw io_error(name + ": scene's Shell differs from the one its partition builds (" +
                           difference + "; altered after it was written?)");
    } catch (const std::logic_error& e) { // partition_error, layout_error
        throw io_error(name + ": scene cannot be planned: " + e.what());
    }
    s.shell.grid = g;
    s.shell.boxes = s.parts.boxes;
    s.shell.bases = std::move(bases);
    s.shell.units = std::move(units);
    return s;
}

inline void check_magic(const std::vector<unsigned char>& bytes, const std::string& name) {
    if (bytes.size() < 8 + 4 || std::memcmp(bytes.data(), scene_magic, 8) != 0)
        throw io_error(name + ": not a shell scene file");
}

} // namespace detail

/// A scene from the bytes of a scene file (`name` names it in errors), with the same attribute
/// policy and layout, checked as load_scene checks a file.
template <attribute A, shell_layout L = paper_layout>
saved_scene<A, L> parse_scene(const std::vector<unsigned char>& bytes, const std::string& name) {
    detail::check_magic(bytes, name);
    std::uint32_t stored_crc;
    std::memcpy(&stored_crc, bytes.data() + bytes.size() - 4, 4);
    if (detail::crc(bytes.data(), bytes.size() - 4) != stored_crc)
        throw io_error(name + ": scene file is corrupt (checksum mismatch) or truncated");
    detail::reader r{bytes, 8, name};
    const detail::scene_sizes z = detail::read_sizes(r, bytes.size(), name);
    std::vector<shell_unit> units(z.units);
    if (z.units > 0)
        std::memcpy(units.data(), bytes.data() + z.units_at, z.units * sizeof(shell_unit));
    return detail::parse_sections<A, L>(bytes, bytes.size(), std::move(units), name);
}

/// Reads a scene saved by save_scene with the same attribute policy and layout. The units, nearly
/// all of the file, are read once, straight into the structure, and checked in place: a scene
/// loads at about the disk's speed plus one pass over its units.
template <attribute A, shell_layout L = paper_layout>
saved_scene<A, L> load_scene(const std::string& path) {
    std::ifstream in(path, std::ios::binary | std::ios::ate);
    if (!in) throw io_error(path + ": cannot open the scene file");
    const auto file_size = std::uint64_t(in.tellg());
    in.seekg(0);
    auto read = [&](void* to, std::uint64_t size) {
        if (size > 0 && !in.read(static_cast<char*>(to), std::streamsize(size)))
            throw io_error(path + ": reading the scene file failed");
    };
    // The header's sizes first (at most detail::header_bytes).
    std::vector<unsigned char> head(
        std::size_t(std::min<std::uint64_t>(file_size, detail::header_bytes)));
    read(head.data(), head.size());
    detail::check_magic(head, path);
    detail::reader r{head, 8, path};
    const detail::scene_sizes z = detail::read_sizes(r, file_size, path);
    const std::size_t have = head.size();
    head.resize(z.units_at);
    read(head.data() + have, z.units_at - have);
    std::vector<shell_unit> units(z.units);
    read(units.data(), z.units * sizeof(shell_unit));
    std::uint32_t stored_crc;
    read(&stored_crc, 4);
    const std::uint32_t sum =
        detail::crc(reinterpret_cast<const unsigned char*>(units.data()),
                    units.size() * sizeof(shell_unit), detail::crc(head.data(), head.size()));
    if (sum != stored_crc)
        throw io_error(path + ": scene file is corrupt (checksum mismatch) or truncated");
    return detail::parse_sections<A, L>(head, file_size, std::move(units), path);
}

} // namespace shell::io
