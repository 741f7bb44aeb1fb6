/// The paper layout of a Shell structure (Xiao et al., "Shell: Accelerating Ray Tracing on GPU").
///
/// Every region r = [lo, hi] (D = hi - lo + 1) owns a *shell region* (SR): one 16-byte *shell
/// unit* (SU) per voxel of the one-voxel-thick layer just outside its box. The unit at an outside
/// voxel names the region that contains that voxel, so leaving r costs one read.
///
///   One z-slice through a region with D = (3, 2, .) and its shell (r = voxel - lo):
///
///             rx = -1    0     1     2     3
///                 +-----+-----+-----+-----+-----+
///       ry =  2   | E   | F3  | F3  | F3  | E   |     F0..F5  face units  (x-, x+, y-, y+, z-, z+)
///                 +-----+=====+=====+=====+-----+     E       edge units  (rz in [0,D))
///       ry =  1   | F0  #     region      # F1  |     C       corner units (slices rz = -1, D)
///                 +-----+     box of      +-----+
///       ry =  0   | F0  #     3 x 2       # F1  |
///                 +-----+=====+=====+=====+-----+
///       ry = -1   | E   | F2  | F2  | F2  | E   |
///                 +-----+-----+-----+-----+-----+
///
///   SR of r, (Dx+2)(Dy+2)(Dz+2) - DxDyDz units starting at base(r):
///
///   | x- DyDz | x+ DyDz | y- DxDz | y+ DxDz | z- DxDy | z+ DxDy | 4 x Dx | 4 x Dy | 4 x Dz | 8 |
///   |<------------------------- faces --------------------------->|<------ edges ------->|corners
///
///   face unit:   position in the face, the two other coordinates increasing, lower axis fastest
///                (face x-: ry + Dy*rz, face y-: rx + Dx*rz, face z-: rx + Dx*ry)
///   edge unit:   edges along x, then y, then z; within a group (s_a + 2 s_b) * D + r along the
///                edge, where s = 0 below / 1 above on the two other axes a < b
///   corner unit: sx + 2 sy + 4 sz
///
///   Shell unit (16 bytes, one aligned load):
///   | lo: packed x:10 y:11 z:11 | hi: packed | base of neighbour's SR | attribute (32 bits) |
///
/// The structure is one array of units. It opens with the *entry table*: the SR of the virtual
/// exterior region, whose shell is the grid's boundary layer, laid out like six faces of D = N
/// (2(NyNz + NxNz + NxNy) units), so a ray entering from outside also finds its first region with
/// one read. The SRs of the regions follow in region order. A unit whose voxel lies outside the
/// grid (an OSU) carries base = SHELL_OUTSIDE: the ray has left the scene. The closed-form offsets
/// are shell_unit_offset and shell_entry_offset in shell/device/unit_layouts.h.
///
/// Three more layouts trade the edges and corners for memory, chosen at compile time beside the
/// paper's (a shell_structure's second parameter):
///
///   faces_layout       the six faces only, 2(DxDy + DyDz + DzDx) units. A ray that leaves
///                      through an edge or a corner crosses the first tied axis (x, y, z) only;
///                      if the face neighbour it reaches holds only the edge, the ray leaves that
///                      region again at the same t (a zero-length *pass*, one more read, not
///                      reported as a visit) through the next tied axis.
///   compressed_layout  faces only, and a face whose whole outside neighbourhood is one region
///                      (a face on the grid's boundary: the out-of-scene sentinel) stores a
///                      single unit. Six face flags ride in the top 3 bits of lo and hi, so
///                      coordinates pack into 9/10/10 bits (512x1024x1024 at most) and every
///                      crossing is still one read.
///
///   compressed SR:  | x- | x+ | y- | y+ | z- | z+ |   each 1 unit (flag set) or the face's DaDb
///                                                     units, lower axis fastest
///
///   narrow_layout      the compressed SRs and entry table with 4-byte *words* for units: a word
///                      is the index, in the same array, of a 16-byte *region record* (lo|flags,
///                      hi|flags, base, attribute: what a compressed unit holds), and the records
///                      follow the words as a table, one per region after one OSU. A crossing
///                      reads a word, then the record it names: two dependent reads, the second
///                      into a table of 16 B per region (15 MB at 1M regions, within a GPU's L2).
///
///   narrow array:   | entry table and SRs, 4-byte words, 4 to a unit | OSU | region 0 | region 1 |...
///                    base(r) counts words; a word holds the unit index of a record
#pragma once

#include "shell/box.hpp"
#include "shell/device/unit_layouts.h"
#include "shell/grid.hpp"

#include <array>
#include <concepts>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <type_traits>

namespace shell {

static_assert(sizeof(shell_unit) == 16, "a shell unit is one 16-byte load");

/// A grid or structure that the layout cannot address.
struct layout_error : std::length_error {
    using std::length_error::length_error;
};

/// One region's SR as a layout plans it: how many cells (units, or a narrow layout's words), and
/// the flags its own units carry.
struct region_plan {
    std::uint64_t units = 0;
    std::uint32_t flags = 0;
};

namespace detail {

inline shell_box to_shell_box(const box& b) {
    return {b.lo[0], b.lo[1], b.lo[2], b.hi[0], b.hi[1], b.hi[2]};
}

/// The voxels just beyond face f (x-, x+, y-, y+, z-, z+) of a box.
inline box face_layer(const box& b, int face) {
    const int axis = face / 2;
    box layer = b;
    layer.lo[axis] = layer.hi[axis] = (face % 2) ? b.hi[axis] + 1 : b.lo[axis] - 1;
    return layer;
}

inline std::uint64_t face_units(const index3& d) {
    const std::uint64_t x = std::uint64_t(d[0]), y = std::uint64_t(d[1]), z = std::uint64_t(d[2]);
    return 2 * (y * z + x * z + x * y);
}

} // namespace detail

/// Whether every voxel of `layer` lies in the same region, looked up voxel by voxel. `first_unit`
/// is where the layer's first unit lies in its SR: a lookup that reads a stored structure
/// (detail::unit_witness) overloads this and answers from that unit.
template <class RegionAt>
bool in_one_region(const RegionAt& region_at, const box& layer, std::uint64_t /*first_unit*/) {
    const std::uint32_t first = region_at(layer.lo);
    bool one = true;
    for_each_voxel(layer, [&](const index3& v) { one = one && region_at(v) == first; });
    return one;
}

/// What every layout shares: the entry table (the grid's boundary layer as six faces), 32-bit
/// offsets (one value of which is the OSU), and the refusal of a grid beyond L's packing. The
/// entry table and the SRs are counted in *cells*, each a whole unit here; records(regions) is
/// what the array holds after them (a region table: none here).
template <class L>
struct layout_base {
    static constexpr std::uint64_t cell_bytes = sizeof(shell_unit);
    static constexpr std::uint64_t records(std::uint64_t /*regions*/) { return 0; }
    /// Bytes a walk reads per unit it reads: a unit, or a cell and the record it names.
    static constexpr std::uint64_t read_bytes() {
        return L::records(1) > 0 ? L::cell_bytes + sizeof(shell_unit) : sizeof(shell_unit);
    }
    static std::uint64_t entry_units(const index3& n) { return detail::face_units(n); }
    /// visit(offset, v) for every unit of the SR of box b (planned with `flags`): the outside
    /// voxel v it stands for, at its offset from the SR's base. Here an SR of faces only, a face
    /// whose flag is set standing as one unit for its whole layer (L::face_unit places each).
    template <class Visit>
    static void for_each_unit(const box& b, std::uint32_t flags, Visit&& visit) {
        const shell_box sb = detail::to_shell_box(b);
        const auto at = [&](int face, const index3& v) {
            visit(L::face_unit(sb, flags, face, v[0] - b.lo[0], v[1] - b.lo[1], v[2] - b.lo[2]), v);
        };
        for (int face = 0; face < 6; ++face) {
            const box layer = detail::face_layer(b, face);
            if ((flags >> face) & 1u)
                at(face, layer.lo);
            else
                for_each_voxel(layer, [&](const index3& v) { at(face, v); });
        }
    }
    /// Largest number of units one structure may hold.
    static constexpr std::uint64_t max_units = SHELL_OUTSIDE;
    /// Throws layout_error unless the grid's coordinates fit the packed box fields.
    static void check_grid(const grid& g) {
        for (int a = 0; a < 3; ++a)
            if (g.dims[a] > L::max_dims[a])
                throw layout_error("grid " + to_string(g.dims) + " exceeds the " +
                                   std::string(L::name) + " layout's packing limit " +
                                   to_string(L::max_dims));
    }
};

/// A layout whose SR size follows from the box alone (L::region_units of its extent).
template <class L>
struct sized_by_extent : layout_base<L> {
    /// Fewest units the region can need, from its box alone (exact here).
    static std::uint64_t least_units(const box& b) { return L::region_units(b.extent()); }
    template <class RegionAt>
    static region_plan plan(const grid&, const box& b, RegionAt&&) {
        return {L::region_units(b.extent()), 0};
    }
};

/// What a walk calls (shell/device/walks.h): layout NAME's functions of shell_step.h, every
/// one named shell_FUNCTION_NAME there (an OpenCL program picks them by the same names). The
/// lane functions serve one ray and a packet's lanes: U lanes for lo, hi, flags and offsets, I
/// lanes for box corners and voxels.
#define SHELL_LAYOUT_WALK(NAME)                                                                    \
    static shell_box unit_box(shell_unit u) {                                                      \
        return shell_unit_box_##NAME(u);                                                           \
    }                                                                                              \
    static shell_u32 unit_flags(shell_unit u) {                                                    \
        return shell_unit_flags_##NAME(u);                                                         \
    }                                                                                              \
    static shell_u32 face_unit(shell_box b, shell_u32 flags, shell_i32 face, shell_i32 rx,         \
                               shell_i32 ry, shell_i32 rz) {                                       \
        return shell_face_unit_##NAME(b, flags, face, rx, ry, rz);                                 \
    }                                                                                              \
    static shell_unit read_unit(const shell_unit* units, shell_u32 index) {                        \
        return shell_read_unit_##NAME(units, index);                                               \
    }                                                                                              \
    static int one_face() {                                                                        \
        return shell_one_face_##NAME();                                                            \
    }                                                                                              \
    template <class U, class I>                                                                    \
    static void unit_corners(U lo, U hi, I* c) {                                                   \
        shell_unit_corners_##NAME(lo, hi, c);                                                      \
    }                                                                                              \
    template <class U>                                                                             \
    static U flags(U lo, U hi) {                                                                   \
        return shell_flags_##NAME(lo, hi);                                                         \
    }                                                                                              \
    template <class U, class I>                                                                    \
    static U exit_offset(U flags, const I* c, const I* v) {                                        \
        return shell_exit_offset_##NAME(flags, c, v);                                              \
    }

/// The paper layout: faces, edges and corners for every region.
struct paper_layout : sized_by_extent<paper_layout> {
    static constexpr int id = SHELL_LAYOUT_PAPER;
    static constexpr const char* name = "paper";
    static constexpr index3 max_dims{SHELL_MAX_NX, SHELL_MAX_NY, SHELL_MAX_NZ};

    static std::uint64_t region_units(const index3& d) {
        return detail::face_units(d) + 4 * (std::uint64_t(d[0]) + d[1] + d[2]) + 8;
    }
    static std::array<std::uint32_t, 2> pack(const box& b, std::uint32_t) {
        return {shell_pack_voxel(b.lo[0], b.lo[1], b.lo[2]),
                shell_pack_voxel(b.hi[0], b.hi[1], b.hi[2])};
    }
    /// The whole layer around the box: faces, edges and corners (shell_unit_offset).
    template <class Visit>
    static void for_each_unit(const box& b, std::uint32_t, Visit&& visit) {
        const index3 d = b.extent();
        for (int z = b.lo[2] - 1; z <= b.hi[2] + 1; ++z)
            for (int y = b.lo[1] - 1; y <= b.hi[1] + 1; ++y) {
                // Rows through the box's interior hold only their two ends.
                const bool interior_row =
                    z >= b.lo[2] && z <= b.hi[2] && y >= b.lo[1] && y <= b.hi[1];
                for (int x = b.lo[0] - 1; x <= b.hi[0] + 1;
                     x = (interior_row && x == b.lo[0] - 1) ? b.hi[0] + 1 : x + 1)
                    visit(shell_unit_offset(x - b.lo[0], y - b.lo[1], z - b.lo[2],
                                            std::uint32_t(d[0]), std::uint32_t(d[1]),
                                            std::uint32_t(d[2])),
                          index3{x, y, z});
            }
    }

    SHELL_LAYOUT_WALK(paper)
};

/// Faces only: edge and corner exits resolved through zero-length passes. Units pack as the
/// paper's.
struct faces_layout : sized_by_extent<faces_layout> {
    static constexpr int id = SHELL_LAYOUT_FACES;
    static constexpr const char* name = "faces";
    static constexpr index3 max_dims = paper_layout::max_dims;

    static std::uint64_t region_units(const index3& d) { return detail::face_units(d); }
    static std::array<std::uint32_t, 2> pack(const box& b, std::uint32_t flags) {
        return paper_layout::pack(b, flags);
    }

    SHELL_LAYOUT_WALK(faces)
};

/// Faces only, a face with one region (or the outside) beyond it stored as one unit.
struct compressed_layout : layout_base<compressed_layout> {
    static constexpr int id = SHELL_LAYOUT_COMPRESSED;
    static constexpr const char* name = "compressed";
    static constexpr index3 max_dims{SHELL_CMAX_NX, SHELL_CMAX_NY, SHELL_CMAX_NZ};

    /// One unit per face: what the region needs if every face compresses.
    static std::uint64_t least_units(const box&) { return 6; }
    /// region_at(voxel) names the region containing a voxel inside the grid. A layer outside the
    /// grid (the face is the grid's boundary) is one unit too: the out-of-scene sentinel.
    template <class RegionAt>
    static region_plan plan(const grid& g, const box& b, RegionAt&& region_at) {
        region_plan out;
        for (int face = 0; face < 6; ++face) {
            const box layer = detail::face_layer(b, face);
            const bool one = !g.contains(layer.lo) || in_one_region(region_at, layer, out.units);
            out.flags |= one ? 1u << face : 0u;
            out.units += one ? 1 : layer.voxel_count();
        }
        return out;
    }
    static std::array<std::uint32_t, 2> pack(const box& b, std::uint32_t flags) {
        return {shell_pack_compressed(b.lo[0], b.lo[1], b.lo[2], flags & 7u),
                shell_pack_compressed(b.hi[0], b.hi[1], b.hi[2], flags >> 3)};
    }

    SHELL_LAYOUT_WALK(compressed)
};

/// The compressed layout's SRs in 4-byte words naming region records (the table after them).
struct narrow_layout : layout_base<narrow_layout> {
    static constexpr int id = SHELL_LAYOUT_NARROW;
    static constexpr const char* name = "narrow";
    static constexpr index3 max_dims = compressed_layout::max_dims;
    static constexpr std::uint64_t cell_bytes = sizeof(shell_u32);
    /// The OSU, then one record per region.
    static constexpr std::uint64_t records(std::uint64_t regions) { return regions + 1; }

    static std::uint64_t least_units(const box& b) { return compressed_layout::least_units(b); }
    template <class RegionAt>
    static region_plan plan(const grid& g, const box& b, RegionAt&& region_at) {
        return compressed_layout::plan(g, b, region_at);
    }
    static std::array<std::uint32_t, 2> pack(const box& b, std::uint32_t flags) {
        return compressed_layout::pack(b, flags);
    }

    SHELL_LAYOUT_WALK(narrow)
};

/// What the builder, the walker and a scene file need of a layout policy. `id` is the tag a
/// scene file records (SHELL_LAYOUT_*), never a walk's branch.
template <class L>
concept shell_layout = requires(const grid& g, const box& b,
                                std::uint32_t (*region_at)(const index3&), shell_unit u,
                                shell_box sb) {
    { L::id } -> std::convertible_to<int>;
    { L::name } -> std::convertible_to<const char*>;
    { L::entry_units(b.extent()) } -> std::convertible_to<std::uint64_t>;
    { L::max_units } -> std::convertible_to<std::uint64_t>;
    { L::cell_bytes } -> std::convertible_to<std::uint64_t>;
    { L::records(std::uint64_t(1)) } -> std::convertible_to<std::uint64_t>;
    { L::least_units(b) } -> std::convertible_to<std::uint64_t>;
    { L::plan(g, b, region_at) } -> std::same_as<region_plan>;
    { L::pack(b, 0u) } -> std::convertible_to<std::array<std::uint32_t, 2>>;
    L::for_each_unit(b, 0u, [](std::uint64_t, const index3&) {});
    L::check_grid(g);
    { L::unit_box(u) } -> std::same_as<shell_box>;
    { L::unit_flags(u) } -> std::convertible_to<std::uint32_t>;
    { L::face_unit(sb, 0u, 0, 0, 0, 0) } -> std::convertible_to<std::uint32_t>;
    { L::read_unit(&u, 0u) } -> std::same_as<shell_unit>;
    { L::one_face() } -> std::convertible_to<int>;
};

/// The layouts, listed once, fastest first (the paper layout, then each smaller one, the narrow
/// layout the smallest last): what a scene file may hold, what --layout may name, what a Shell
/// of a volume falls back to under a memory limit.
template <shell_layout... L>
struct layout_list {};
using layouts = layout_list<paper_layout, faces_layout, compressed_layout, narrow_layout>;

/// "paper, faces, compressed or narrow": the names of a layout list.
template <class List = layouts>
std::string layout_names() {
    return []<class... L>(layout_list<L...>) {
        std::string out;
        std::size_t k = 0;
        ((out += (k++ == 0 ? "" : (k == sizeof...(L) ? " or " : ", ")) + std::string(L::name)),
         ...);
        return out;
    }(List{});
}

/// Calls f(std::type_identity<L>{}) with the layout of List that `name` names; throws
/// std::invalid_argument naming the list's layouts for any other name.
template <class List = layouts, class F>
decltype(auto) with_layout(const std::string& name, F&& f) {
    return [&]<class First, class... Rest>(layout_list<First, Rest...>) -> decltype(auto) {
        using R = decltype(f(std::type_identity<First>{}));
        if constexpr (std::is_void_v<R>) {
            const bool found =
                ((name == First::name && (f(std::type_identity<First>{}), true)) || ... ||
                 (name == Rest::name && (f(std::type_identity<Rest>{}), true)));
            if (!found)
                throw std::invalid_argument("unknown layout " + name + " (" + layout_names<List>() +
                                            ")");
        } else {
            std::optional<R> out;
            ((name == First::name && (out.emplace(f(std::type_identity<First>{})), true)) || ... ||
             (name == Rest::name && (out.emplace(f(std::type_identity<Rest>{})), true)));
            if (!out)
                throw std::invalid_argument("unknown layout " + name + " (" + layout_names<List>() +
                                            ")");
            return R(std::move(*out));
        }
    }(List{});
}

/// Calls f(std::type_identity<L>{}) for each layout of List, fastest first, until it returns
/// true; returns whether one did.
template <class List = layouts, class F>
bool any_layout(F&& f) {
    return
        [&]<class... L>(layout_list<L...>) { return (f(std::type_identity<L>{}) || ...); }(List{});
}

} // namespace shell
