/// The unit layouts' arithmetic, in the C subset of shell_step.h: each layout's packing of a
/// unit's box, its face flags, its reads, the offsets inside its SRs and its entry table, as
/// functions named shell_FUNCTION_LAYOUT (what shell/shell_layout.hpp's SHELL_LAYOUT_WALK and an
/// OpenCL program's SHELL_L pick by name). The layouts themselves, with a diagram, are explained
/// once in shell/shell_layout.hpp.
#ifndef SHELL_DEVICE_UNIT_LAYOUTS_H
#define SHELL_DEVICE_UNIT_LAYOUTS_H

#include "shell/device/shell_step.h"

/// The unit layouts of shell/shell_layout.hpp, as a scene file records them. A walk never
/// branches on these: each layout has its own functions below (NAME_paper, NAME_faces,
/// NAME_compressed, NAME_narrow), and shell/device/walks.h instantiates the walk once per layout.
#define SHELL_LAYOUT_PAPER 0
#define SHELL_LAYOUT_FACES 1
#define SHELL_LAYOUT_COMPRESSED 2
#define SHELL_LAYOUT_NARROW 3

/// The compressed layout packs coordinates into 9/10/10 bits and keeps the top 3 bits of lo and hi
/// for its face flags: bit f set means face f of the region stores one unit.
#define SHELL_CBITS_X 9
#define SHELL_CBITS_Y 10
#define SHELL_CBITS_Z 10
#define SHELL_CMAX_NX (1 << SHELL_CBITS_X)
#define SHELL_CMAX_NY (1 << SHELL_CBITS_Y)
#define SHELL_CMAX_NZ (1 << SHELL_CBITS_Z)
#define SHELL_CFLAG_SHIFT (SHELL_CBITS_X + SHELL_CBITS_Y + SHELL_CBITS_Z)

SHELL_FN shell_u32 shell_pack_voxel(shell_i32 x, shell_i32 y, shell_i32 z) {
    return (shell_u32)x | ((shell_u32)y << SHELL_BITS_X) |
           ((shell_u32)z << (SHELL_BITS_X + SHELL_BITS_Y));
}

/// The corner packed in p with bx, by, bz bits for x, y, z (x lowest) into c[0..2].
SHELL_INT_LANES_TEMPLATE
SHELL_FN void shell_unpack_corner(shell_u32 p, int bx, int by, int bz, shell_i32* c) {
    c[0] = (shell_i32)(p & (shell_u32)((1u << bx) - 1u));
    c[1] = (shell_i32)((p >> bx) & (shell_u32)((1u << by) - 1u));
    c[2] = (shell_i32)((p >> (bx + by)) & (shell_u32)((1u << bz) - 1u));
}

/// A box as six coordinates, lo then hi (what a packet walk keeps per lane).
SHELL_FN shell_box shell_box_of(const shell_i32* c) {
    shell_box b;
    b.lo_x = c[0];
    b.lo_y = c[1];
    b.lo_z = c[2];
    b.hi_x = c[3];
    b.hi_y = c[4];
    b.hi_z = c[5];
    return b;
}

/// Both corners of a box packed in lo and hi, into c[0..5].
SHELL_INT_LANES_TEMPLATE
SHELL_FN void shell_unpack_corners(shell_u32 lo, shell_u32 hi, int bx, int by, int bz,
                                   shell_i32* c) {
    shell_unpack_corner(lo, bx, by, bz, c);
    shell_unpack_corner(hi, bx, by, bz, c + 3);
}

/// The box of a unit's lo and hi into c[0..5], per packing: the paper's 10/11/11 bits (the paper
/// and faces layouts), the compressed one's 9/10/10 under its face flags (the compressed and
/// narrow layouts, whose region records pack as compressed units).
SHELL_INT_LANES_TEMPLATE
SHELL_FN void shell_unit_corners_paper(shell_u32 lo, shell_u32 hi, shell_i32* c) {
    shell_unpack_corners(lo, hi, SHELL_BITS_X, SHELL_BITS_Y, SHELL_BITS_Z, c);
}

SHELL_INT_LANES_TEMPLATE
SHELL_FN void shell_unit_corners_compressed(shell_u32 lo, shell_u32 hi, shell_i32* c) {
    shell_unpack_corners(lo, hi, SHELL_CBITS_X, SHELL_CBITS_Y, SHELL_CBITS_Z, c);
}

SHELL_INT_LANES_TEMPLATE
SHELL_FN void shell_unit_corners_faces(shell_u32 lo, shell_u32 hi, shell_i32* c) {
    shell_unit_corners_paper(lo, hi, c);
}

SHELL_INT_LANES_TEMPLATE
SHELL_FN void shell_unit_corners_narrow(shell_u32 lo, shell_u32 hi, shell_i32* c) {
    shell_unit_corners_compressed(lo, hi, c);
}

SHELL_FN shell_box shell_unpack_box(shell_u32 lo, shell_u32 hi) {
    shell_i32 c[6];
    shell_unit_corners_paper(lo, hi, c);
    return shell_box_of(c);
}

/// A compressed layout's packed corner with three face flags in its top bits.
SHELL_FN shell_u32 shell_pack_compressed(shell_i32 x, shell_i32 y, shell_i32 z, shell_u32 flags) {
    return (shell_u32)x | ((shell_u32)y << SHELL_CBITS_X) |
           ((shell_u32)z << (SHELL_CBITS_X + SHELL_CBITS_Y)) | (flags << SHELL_CFLAG_SHIFT);
}

/// The box a unit names, per layout.
SHELL_FN shell_box shell_unit_box_paper(shell_unit u) {
    return shell_unpack_box(u.lo, u.hi);
}

SHELL_FN shell_box shell_unit_box_faces(shell_unit u) {
    return shell_unpack_box(u.lo, u.hi);
}

SHELL_FN shell_box shell_unit_box_compressed(shell_unit u) {
    shell_i32 c[6];
    shell_unit_corners_compressed(u.lo, u.hi, c);
    return shell_box_of(c);
}

SHELL_FN shell_box shell_unit_box_narrow(shell_unit u) {
    return shell_unit_box_compressed(u);
}

/// The six face flags of a unit's lo and hi, per layout: in the compressed layout bit f set means
/// face f of the region stores one unit; the other layouts have none.
SHELL_U32_LANES_TEMPLATE
SHELL_FN shell_u32 shell_flags_paper(shell_u32 lo, shell_u32 hi) {
    (void)lo;
    (void)hi;
    return (shell_u32)0u;
}

SHELL_U32_LANES_TEMPLATE
SHELL_FN shell_u32 shell_flags_faces(shell_u32 lo, shell_u32 hi) {
    return shell_flags_paper(lo, hi);
}

SHELL_U32_LANES_TEMPLATE
SHELL_FN shell_u32 shell_flags_compressed(shell_u32 lo, shell_u32 hi) {
    return ((lo >> SHELL_CFLAG_SHIFT) & (shell_u32)7u) |
           (((hi >> SHELL_CFLAG_SHIFT) & (shell_u32)7u) << 3);
}

SHELL_U32_LANES_TEMPLATE
SHELL_FN shell_u32 shell_flags_narrow(shell_u32 lo, shell_u32 hi) {
    return shell_flags_compressed(lo, hi);
}

SHELL_FN shell_u32 shell_unit_flags_paper(shell_unit u) {
    return shell_flags_paper(u.lo, u.hi);
}

SHELL_FN shell_u32 shell_unit_flags_faces(shell_unit u) {
    return shell_flags_faces(u.lo, u.hi);
}

SHELL_FN shell_u32 shell_unit_flags_compressed(shell_unit u) {
    return shell_flags_compressed(u.lo, u.hi);
}

SHELL_FN shell_u32 shell_unit_flags_narrow(shell_unit u) {
    return shell_flags_narrow(u.lo, u.hi);
}

/// The unit a walk finds at position `index` of an SR or the entry table, per layout: the 16-byte
/// unit stored there, or in the narrow layout the region record (16 bytes, in the table at the
/// array's end) that the 4-byte word there names: a second read, dependent on the first.
SHELL_FN shell_unit shell_read_unit_paper(SHELL_GLOBAL const shell_unit* units, shell_u32 index) {
    return units[index];
}

SHELL_FN shell_unit shell_read_unit_faces(SHELL_GLOBAL const shell_unit* units, shell_u32 index) {
    return units[index];
}

SHELL_FN shell_unit shell_read_unit_compressed(SHELL_GLOBAL const shell_unit* units,
                                               shell_u32 index) {
    return units[index];
}

SHELL_FN shell_unit shell_read_unit_narrow(SHELL_GLOBAL const shell_unit* units, shell_u32 index) {
    return units[((SHELL_GLOBAL const shell_u32*)units)[index]];
}

SHELL_FN int shell_box_contains(shell_box b, shell_i32 x, shell_i32 y, shell_i32 z) {
    return x >= b.lo_x && x <= b.hi_x && y >= b.lo_y && y <= b.hi_y && z >= b.lo_z && z <= b.hi_z;
}

/// Units in the shell region of a box of extent (dx,dy,dz): (Dx+2)(Dy+2)(Dz+2) - DxDyDz.
SHELL_FN shell_u32 shell_region_units(shell_u32 dx, shell_u32 dy, shell_u32 dz) {
    return 2u * (dy * dz + dx * dz + dx * dy) + 4u * (dx + dy + dz) + 8u;
}

/// Position of an outside voxel within a face: the two coordinates off the face's axis, the
/// lower axis fastest. (rx,ry,rz) is relative to the box's lower corner.
SHELL_INT_LANES_TEMPLATE
SHELL_FN shell_u32 shell_face_position(shell_i32 face, shell_i32 rx, shell_i32 ry, shell_i32 rz,
                                       shell_u32 dx, shell_u32 dy) {
    shell_i32 axis = face >> 1;
    return shell_select(axis == (shell_i32)0, (shell_u32)ry + dy * (shell_u32)rz,
                        shell_select(axis == (shell_i32)1, (shell_u32)rx + dx * (shell_u32)rz,
                                     (shell_u32)rx + dx * (shell_u32)ry));
}

/// Offset of a face unit. Faces come in the order x-, x+, y-, y+, z-, z+ (face = 2*axis+side);
/// within a face the two remaining coordinates increase, the lower axis fastest.
/// (rx,ry,rz) is relative to the box's lower corner; the coordinate on the face's axis is unused.
SHELL_INT_LANES_TEMPLATE
SHELL_FN shell_u32 shell_face_offset(shell_i32 face, shell_i32 rx, shell_i32 ry, shell_i32 rz,
                                     shell_u32 dx, shell_u32 dy, shell_u32 dz) {
    shell_i32 axis = face >> 1;
    shell_u32 side = (shell_u32)(face & (shell_i32)1);
    shell_u32 two = (shell_u32)2u;
    shell_u32 start =
        shell_select(axis == (shell_i32)0, side * dy * dz,
                     shell_select(axis == (shell_i32)1, two * dy * dz + side * dx * dz,
                                  two * (dy * dz + dx * dz) + side * dx * dy));
    return start + shell_face_position(face, rx, ry, rz, dx, dy);
}

/// Where face `face` starts in a compressed SR: the faces before it hold one unit each where
/// their flag is set, else their area (ax = DyDz for x faces, ay = DxDz, az = DxDy). Branch-free:
/// a walk computes it at every step.
SHELL_INT_LANES_TEMPLATE
SHELL_FN shell_u32 shell_compressed_face_start(shell_u32 ax, shell_u32 ay, shell_u32 az,
                                               shell_u32 flags, shell_i32 face) {
    shell_u32 zero = (shell_u32)0u, one = (shell_u32)1u;
    shell_u32 s0 = shell_select((flags & (shell_u32)1u) != zero, one, ax);
    shell_u32 s1 = shell_select((flags & (shell_u32)2u) != zero, one, ax);
    shell_u32 s2 = shell_select((flags & (shell_u32)4u) != zero, one, ay);
    shell_u32 s3 = shell_select((flags & (shell_u32)8u) != zero, one, ay);
    shell_u32 s4 = shell_select((flags & (shell_u32)16u) != zero, one, az);
    return shell_select(face > (shell_i32)0, s0, zero) +
           shell_select(face > (shell_i32)1, s1, zero) +
           shell_select(face > (shell_i32)2, s2, zero) +
           shell_select(face > (shell_i32)3, s3, zero) +
           shell_select(face > (shell_i32)4, s4, zero);
}

/// Offset of the unit beyond face `face` at relative (rx,ry,rz) in a compressed SR of extent
/// (dx,dy,dz) with face flags `flags`: the face's one unit where its flag is set.
SHELL_INT_LANES_TEMPLATE
SHELL_FN shell_u32 shell_compressed_face_unit(shell_u32 flags, shell_i32 face, shell_i32 rx,
                                              shell_i32 ry, shell_i32 rz, shell_u32 dx,
                                              shell_u32 dy, shell_u32 dz) {
    shell_u32 start = shell_compressed_face_start(dy * dz, dx * dz, dx * dy, flags, face);
    return shell_select(((flags >> face) & (shell_u32)1u) != (shell_u32)0u, start,
                        start + shell_face_position(face, rx, ry, rz, dx, dy));
}

/// Offset from the SR base of the unit beyond face `face` at relative (rx,ry,rz), per layout
/// (every layout opens its SR with the faces, in the same order; `flags` are the compressed
/// layout's face flags, unused by the others).
SHELL_FN shell_u32 shell_face_unit_paper(shell_box b, shell_u32 flags, shell_i32 face, shell_i32 rx,
                                         shell_i32 ry, shell_i32 rz) {
    (void)flags;
    return shell_face_offset(face, rx, ry, rz, (shell_u32)(b.hi_x - b.lo_x + 1),
                             (shell_u32)(b.hi_y - b.lo_y + 1), (shell_u32)(b.hi_z - b.lo_z + 1));
}

SHELL_FN shell_u32 shell_face_unit_faces(shell_box b, shell_u32 flags, shell_i32 face, shell_i32 rx,
                                         shell_i32 ry, shell_i32 rz) {
    return shell_face_unit_paper(b, flags, face, rx, ry, rz);
}

SHELL_FN shell_u32 shell_face_unit_compressed(shell_box b, shell_u32 flags, shell_i32 face,
                                              shell_i32 rx, shell_i32 ry, shell_i32 rz) {
    return shell_compressed_face_unit(flags, face, rx, ry, rz, (shell_u32)(b.hi_x - b.lo_x + 1),
                                      (shell_u32)(b.hi_y - b.lo_y + 1),
                                      (shell_u32)(b.hi_z - b.lo_z + 1));
}

/// A narrow SR is a compressed SR of 4-byte words: the same positions, in words.
SHELL_FN shell_u32 shell_face_unit_narrow(shell_box b, shell_u32 flags, shell_i32 face,
                                          shell_i32 rx, shell_i32 ry, shell_i32 rz) {
    return shell_face_unit_compressed(b, flags, face, rx, ry, rz);
}

/// Side of one relative coordinate r in [-1, d]: 0 below the box, 1 above it, 2 within it.
SHELL_INT_LANES_TEMPLATE
SHELL_FN shell_i32 shell_side(shell_i32 r, shell_u32 d) {
    return shell_select(r < (shell_i32)0, (shell_i32)0,
                        shell_select(r >= (shell_i32)d, (shell_i32)1, (shell_i32)2));
}

/// The face an outside voxel of sides (sx,sy,sz) lies beyond, where only one side is outside.
SHELL_I32_LANES_TEMPLATE
SHELL_FN shell_i32 shell_face_of_sides(shell_i32 sx, shell_i32 sy, shell_i32 sz) {
    shell_i32 two = (shell_i32)2;
    return shell_select(sx != two, sx, shell_select(sy != two, two + sy, (shell_i32)4 + sz));
}

/// Offset, inside a box's shell region, of the unit at the outside voxel lo + (rx,ry,rz), each
/// r in [-1, D] and at least one of them outside [0, D-1]. Faces, then the 12 edges (4 along x,
/// 4 along y, 4 along z; within a group ordered by the sides of the two other axes, the lower axis
/// fastest), then the 8 corners (sx + 2 sy + 4 sz). The paper's equations 1-3 are three cases,
/// all computed and one selected, so that lanes take them together.
SHELL_INT_LANES_TEMPLATE
SHELL_STEP_FN shell_u32 shell_unit_offset(shell_i32 rx, shell_i32 ry, shell_i32 rz, shell_u32 dx,
                                          shell_u32 dy, shell_u32 dz) {
    shell_i32 sx = shell_side(rx, dx);
    shell_i32 sy = shell_side(ry, dy);
    shell_i32 sz = shell_side(rz, dz);
    shell_i32 zero = (shell_i32)0, one = (shell_i32)1, two = (shell_i32)2;
    shell_i32 outside = shell_select(sx != two, one, zero) + shell_select(sy != two, one, zero) +
                        shell_select(sz != two, one, zero);
    shell_u32 four = (shell_u32)4u;
    shell_u32 faces = (shell_u32)2u * (dy * dz + dx * dz + dx * dy);
    shell_u32 face = shell_face_offset(shell_face_of_sides(sx, sy, sz), rx, ry, rz, dx, dy, dz);
    shell_u32 edge = shell_select(
        sx == two, (shell_u32)(sy + two * sz) * dx + (shell_u32)rx,
        shell_select(sy == two, four * dx + (shell_u32)(sx + two * sz) * dy + (shell_u32)ry,
                     four * (dx + dy) + (shell_u32)(sx + two * sy) * dz + (shell_u32)rz));
    shell_u32 corner = four * (dx + dy + dz) + (shell_u32)(sx + two * sy + (shell_i32)4 * sz);
    return shell_select(outside == one, face, faces + shell_select(outside == two, edge, corner));
}

/// Units of the entry table: the six faces of the grid's boundary layer, seen from inside.
SHELL_FN shell_u32 shell_entry_units(shell_u32 nx, shell_u32 ny, shell_u32 nz) {
    return 2u * (ny * nz + nx * nz + nx * ny);
}

/// Offset from the SR base of the unit a walk reads after leaving box c (lo then hi) into the
/// outside voxel v, per layout (`flags` are the unit's, shell_flags_LAYOUT). It works from the
/// exit voxel alone (which face it lies beyond follows from its coordinates), as the paper's
/// formula does: carrying the exit face through the step costs the NVIDIA compiler some 20
/// registers per thread.
SHELL_INT_LANES_TEMPLATE
SHELL_FN shell_u32 shell_exit_offset_paper(shell_u32 flags, const shell_i32* c,
                                           const shell_i32* v) {
    (void)flags;
    shell_i32 one = (shell_i32)1;
    return shell_unit_offset(v[0] - c[0], v[1] - c[1], v[2] - c[2], (shell_u32)(c[3] - c[0] + one),
                             (shell_u32)(c[4] - c[1] + one), (shell_u32)(c[5] - c[2] + one));
}

/// The faces layout is the paper's SR cut after the faces; a one-face exit addresses a face.
SHELL_INT_LANES_TEMPLATE
SHELL_FN shell_u32 shell_exit_offset_faces(shell_u32 flags, const shell_i32* c,
                                           const shell_i32* v) {
    return shell_exit_offset_paper(flags, c, v);
}

SHELL_INT_LANES_TEMPLATE
SHELL_FN shell_u32 shell_exit_offset_compressed(shell_u32 flags, const shell_i32* c,
                                                const shell_i32* v) {
    shell_i32 one = (shell_i32)1;
    shell_i32 rx = v[0] - c[0], ry = v[1] - c[1], rz = v[2] - c[2];
    shell_u32 dx = (shell_u32)(c[3] - c[0] + one);
    shell_u32 dy = (shell_u32)(c[4] - c[1] + one);
    shell_u32 dz = (shell_u32)(c[5] - c[2] + one);
    shell_i32 face =
        shell_face_of_sides(shell_side(rx, dx), shell_side(ry, dy), shell_side(rz, dz));
    return shell_compressed_face_unit(flags, face, rx, ry, rz, dx, dy, dz);
}

SHELL_INT_LANES_TEMPLATE
SHELL_FN shell_u32 shell_exit_offset_narrow(shell_u32 flags, const shell_i32* c,
                                            const shell_i32* v) {
    return shell_exit_offset_compressed(flags, c, v);
}

/// Whether a layout leaves through one face only (it has no edge or corner units): the faces
/// layouts, whose edge exits become zero-length passes.
SHELL_FN int shell_one_face_paper(void) {
    return 0;
}

SHELL_FN int shell_one_face_faces(void) {
    return 1;
}

SHELL_FN int shell_one_face_compressed(void) {
    return 1;
}

SHELL_FN int shell_one_face_narrow(void) {
    return 1;
}

/// Offset in the entry table of the boundary voxel (x,y,z) on the given face of the grid.
SHELL_FN shell_u32 shell_entry_offset(shell_i32 face, shell_i32 x, shell_i32 y, shell_i32 z,
                                      shell_i32 nx, shell_i32 ny, shell_i32 nz) {
    return shell_face_offset(face, x, y, z, (shell_u32)nx, (shell_u32)ny, (shell_u32)nz);
}

#endif
