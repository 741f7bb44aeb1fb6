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
/// are shell_unit_offset and shell_entry_offset in shell/device/shell_step.h.
#pragma once

#include "shell/box.hpp"
#include "shell/device/shell_step.h"
#include "shell/grid.hpp"

#include <cstdint>
#include <stdexcept>
#include <string>

namespace shell {

static_assert(sizeof(shell_unit) == 16, "a shell unit is one 16-byte load");

/// A grid or structure that the layout cannot address.
struct layout_error : std::length_error {
    using std::length_error::length_error;
};

/// The paper layout: faces, edges and corners for every region.
struct paper_layout {
    static constexpr const char* name = "paper";
    static constexpr index3 max_dims{SHELL_MAX_NX, SHELL_MAX_NY, SHELL_MAX_NZ};

    static std::uint64_t region_units(const index3& d) {
        const std::uint64_t x = std::uint64_t(d[0]), y = std::uint64_t(d[1]),
                            z = std::uint64_t(d[2]);
        return 2 * (y * z + x * z + x * y) + 4 * (x + y + z) + 8;
    }
    static std::uint64_t entry_units(const index3& n) {
        const std::uint64_t x = std::uint64_t(n[0]), y = std::uint64_t(n[1]),
                            z = std::uint64_t(n[2]);
        return 2 * (y * z + x * z + x * y);
    }
    /// Largest number of units one structure may hold: offsets are 32-bit, one value is the OSU.
    static constexpr std::uint64_t max_units = SHELL_OUTSIDE;

    /// Throws layout_error unless the grid's coordinates fit the packed box fields.
    static void check_grid(const grid& g) {
        for (int a = 0; a < 3; ++a)
            if (g.dims[a] > max_dims[a])
                throw layout_error("grid " + to_string(g.dims) +
                                   " exceeds the paper layout's packing limit " +
                                   to_string(max_dims));
    }
};

} // namespace shell
