/// The per-step arithmetic of a Shell walk, written once in a C subset that compiles both as
/// C++ (the scalar backend, the builder) and as OpenCL C 1.2 (the device backend).
///
/// Everything here works on values: no allocation, no recursion, no library calls beyond
/// floor/rint/fmin/fmax. Coordinates are in *index space*: voxel (i,j,k) covers
/// [i,i+1) x [j,j+1) x [k,k+1). The layout these formulas address is explained once, with a
/// diagram, in shell/shell_layout.hpp.
#ifndef SHELL_DEVICE_SHELL_STEP_H
#define SHELL_DEVICE_SHELL_STEP_H

/// shell_real is the precision of a walk's arithmetic: double in C++ (the scalar backend is the
/// reference), float on a device unless SHELL_REAL_DOUBLE is defined for one with fp64.
#ifdef __OPENCL_C_VERSION__
#define SHELL_FN static inline
#define SHELL_STEP_FN static inline
#define SHELL_GLOBAL __global
#define SHELL_ALIGN(n) __attribute__((aligned(n)))
typedef uint shell_u32;
typedef int shell_i32;
#ifdef SHELL_REAL_DOUBLE
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double shell_real;
#else
typedef float shell_real;
#endif
#define SHELL_INFINITY ((shell_real)INFINITY)
#define SHELL_LANES_TEMPLATE
#define SHELL_INT_LANES_TEMPLATE
#define SHELL_U32_LANES_TEMPLATE
#define SHELL_I32_LANES_TEMPLATE
#define SHELL_MASK(real) int
#define shell_select(c, a, b) ((c) ? (a) : (b))
#define shell_min fmin
#else
#include <cmath>
#include <cstdint>
#include <limits>
#include <type_traits>
#define SHELL_FN inline
/// A walk's per-step function, which the host compiler must inline into each walk: out of line,
/// its ray and box travel through memory at every step (GCC 12 leaves shell_exit_through out of
/// line otherwise, halving the scalar walks' speed).
#define SHELL_STEP_FN [[gnu::always_inline]] inline
#define SHELL_GLOBAL
#define SHELL_ALIGN(n) alignas(n)
typedef std::uint32_t shell_u32;
typedef std::int32_t shell_i32;
typedef double shell_real;
#define SHELL_INFINITY (std::numeric_limits<shell_real>::infinity())
using std::floor;
using std::fmax;
using std::fmin;
using std::rint;

/// The step functions marked SHELL_LANES_TEMPLATE serve a walk of one ray and a walk of a packet
/// of rays (shell/backends/simd.hpp) with the same text: in C++ they are templates whose
/// parameters shadow shell_real and shell_i32, so that a packet walk instantiates them with SIMD
/// batches of floats (voxel coordinates as whole floats, exact up to 2^24). Their text therefore
/// never branches on a value: a choice is shell_select(condition, if_true, if_false), a conversion
/// a cast to the parameter type, and their infinity is SHELL_LANES_INFINITY.
#define SHELL_LANES_TEMPLATE template <class shell_real, class shell_i32 = shell_real>

/// The same for the integer steps (packed boxes, offsets into an SR): a packet instantiates them
/// with one batch of int32 for both parameters, whose arithmetic wraps as uint32's does, so they
/// mask every shift that shell_u32 would shift in zeros. SHELL_U32_LANES_TEMPLATE is for a
/// function of unsigned values only.
#define SHELL_INT_LANES_TEMPLATE template <class shell_u32, class shell_i32>
#define SHELL_U32_LANES_TEMPLATE template <class shell_u32>
#define SHELL_I32_LANES_TEMPLATE template <class shell_i32>

/// The type of a comparison of two `real`s: bool, a batch's mask, int in OpenCL C.
#define SHELL_MASK(real) decltype((real)0.0f == (real)0.0f)

/// `c ? a : b`. For a scalar condition only the chosen operand is evaluated, as OpenCL C's
/// ternary does, so that the scalar walk computes no more than its branches would (an exit axis
/// skips shell_voxel_after); for a batch's mask both are, and the lane-wise select its library
/// finds by argument-dependent lookup (xsimd::select) chooses.
template <class C, class A, class B>
inline auto shell_select_of(C c, A&& a, B&& b) {
    if constexpr (std::is_arithmetic_v<C>)
        return c ? a() : b();
    else
        return select(c, a(), b());
}
#define shell_select(c, a, b) shell_select_of((c), [&] { return (a); }, [&] { return (b); })

/// The smaller of two parameters that are never NaN (plane crossings, +inf where parallel): a
/// compare on one ray, where std::fmin is a call into libm (it must order NaNs too, which no
/// exit meets); fmin over lanes, and on a device.
template <class T>
[[gnu::always_inline]] inline T shell_min(T a, T b) {
    if constexpr (std::is_arithmetic_v<T>)
        return b < a ? b : a;
    else
        return fmin(a, b);
}
#endif

/// +inf in any real type of a SHELL_LANES_TEMPLATE function (numeric_limits knows no batch).
#define SHELL_LANES_INFINITY ((shell_real)HUGE_VALF)

/// Bits of a packed voxel coordinate: x in bits 0-9, y in 10-20, z in 21-31 (docs/design.md §3.2).
#define SHELL_BITS_X 10
#define SHELL_BITS_Y 11
#define SHELL_BITS_Z 11
#define SHELL_MAX_NX (1 << SHELL_BITS_X)
#define SHELL_MAX_NY (1 << SHELL_BITS_Y)
#define SHELL_MAX_NZ (1 << SHELL_BITS_Z)

/// Base of an out-of-scene shell unit (OSU): the voxel lies outside the grid.
#define SHELL_OUTSIDE 0xFFFFFFFFu

/// One shell unit: 16 bytes, aligned so that a device reads it with one 16-byte load.
typedef struct SHELL_ALIGN(16) {
    shell_u32 lo;        ///< packed lower corner of the neighbour region's box (inclusive)
    shell_u32 hi;        ///< packed upper corner (inclusive)
    shell_u32 base;      ///< first unit of the neighbour's shell region, or SHELL_OUTSIDE
    shell_u32 attribute; ///< 32 bits of attribute: shell_real bits of a density, or a table index
} shell_unit;

/// An inclusive voxel box [lo, hi].
typedef struct {
    shell_i32 lo_x, lo_y, lo_z, hi_x, hi_y, hi_z;
} shell_box;

/// A ray in index space; inverse components are 0 where the direction component is 0.
typedef struct {
    shell_real ox, oy, oz;
    shell_real dx, dy, dz;
    shell_real ix, iy, iz;
} shell_index_ray;

/// Where a ray leaves a box: the parameter, the outside voxel it enters next, and how many axes
/// tie there (1: a face, 2: an edge, 3: a corner).
typedef struct {
    shell_real t;
    shell_i32 x, y, z;
    shell_i32 ties;
} shell_exit;

#define SHELL_ENTRY_MISS 0
#define SHELL_ENTRY_FACE 1
#define SHELL_ENTRY_INSIDE 2

/// How a ray meets the grid: a miss, an entry through a face at t (with the face, 0..5 as
/// x-,x+,y-,y+,z-,z+), or a start inside the grid at t = t_min. t_end is where it leaves the
/// grid or reaches t_max; (x,y,z) is the first voxel.
typedef struct {
    shell_i32 status;
    shell_i32 face;
    shell_real t;
    shell_real t_end;
    shell_i32 x, y, z;
} shell_entry;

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

SHELL_FN shell_real shell_inverse(shell_real d) {
    return d != 0 ? (shell_real)1 / d : 0;
}

/// The voxel a ray is in just after parameter t on one axis: for a ray on a voxel boundary, the
/// voxel it moves into; for a ray parallel to the axis, the voxel of its origin. The position
/// o + t d only finds the nearest plane k; which side of it the ray is on follows from k's
/// crossing parameter (k - o) * inv, the one every exit uses, so that a ray running within
/// rounding of a plane (a small d over a long stretch) is put where its crossings say, not where
/// its rounded position says. Clamped to [lo, hi] in shell_real, before the conversion to int
/// (p is never NaN: o and t are finite, so the clamp compares instead of calling fmin/fmax).
/// One rint serves every case: for a parallel ray the voxel is floor(p) = k - (k > p).
SHELL_LANES_TEMPLATE
SHELL_FN shell_i32 shell_voxel_after(shell_real o, shell_real d, shell_real inv, shell_real t,
                                     shell_i32 lo, shell_i32 hi) {
    shell_real zero = (shell_real)0.0f, one = (shell_real)1.0f;
    shell_real below = (shell_real)lo - one, above = (shell_real)hi + (shell_real)2.0f;
    shell_real p = shell_select(d == zero, o, o + t * d);
    p = shell_select(p < below, below, shell_select(p > above, above, p));
    shell_real k = rint(p);
    shell_real short_of = shell_select((k - o) * inv <= t, zero, one); // not yet across plane k
    shell_real back = shell_select(d == zero, shell_select(k > p, one, zero),
                                   shell_select(d > zero, short_of, one - short_of));
    shell_i32 v = (shell_i32)(k - back);
    return shell_select(v < lo, lo, shell_select(v > hi, hi, v));
}

/// Parameter where the ray crosses the far plane of [lo, hi+1] on one axis; +inf if parallel.
SHELL_LANES_TEMPLATE
SHELL_FN shell_real shell_axis_exit(shell_real o, shell_real d, shell_real inv, shell_i32 lo,
                                    shell_i32 hi) {
    shell_real plane =
        shell_select(d > (shell_real)0.0f, (shell_real)(hi + (shell_i32)1), (shell_real)lo);
    return shell_select(d != (shell_real)0.0f, (plane - o) * inv, SHELL_LANES_INFINITY);
}

/// Next voxel on one axis. On an exit axis it is the outside neighbour; on another axis it is the
/// voxel after t, clamped between the entry voxel e and the box's far side: a walk never moves
/// backwards on any axis, so every step raises sum(sign(d) * voxel) by at least one and no walk
/// can loop (the step bound nx + ny + nz + 3 follows).
SHELL_LANES_TEMPLATE
SHELL_FN shell_i32 shell_axis_next(shell_real o, shell_real d, shell_real inv, shell_real t,
                                   shell_i32 lo, shell_i32 hi, shell_i32 e,
                                   SHELL_MASK(shell_real) is_exit) {
    SHELL_MASK(shell_real) ahead = d > (shell_real)0.0f;
    shell_i32 after =
        shell_voxel_after(o, d, inv, t, shell_select(ahead, e, lo), shell_select(ahead, hi, e));
    shell_i32 on = shell_select(d == (shell_real)0.0f, e, after);
    return shell_select(is_exit, shell_select(ahead, hi + (shell_i32)1, lo - (shell_i32)1), on);
}

/// Where a ray (o, d, inv per axis) leaves the box c (lo x,y,z then hi x,y,z), having entered it
/// in voxel e: returns the parameter, writes the outside voxel it enters next and how many axes
/// tie there (1: a face, 2: an edge, 3: a corner; exact equality of the computed parameters).
/// Ties leave through an edge or a corner, unless `one_face` (a layout's constant, the same for
/// every lane): then only the first tied axis (x, y, z) is crossed and the ray stays in the box's
/// range on the others, so the next voxel is a face neighbour. A ray that touches that neighbour
/// only at the edge leaves it again at the same t through the next tied axis: a zero-length
/// *pass*.
SHELL_LANES_TEMPLATE
SHELL_STEP_FN shell_real shell_exit_voxel(const shell_real* o, const shell_real* d,
                                          const shell_real* inv, const shell_i32* c,
                                          const shell_i32* e, int one_face, shell_i32* next,
                                          shell_i32* ties) {
    shell_real tx = shell_axis_exit(o[0], d[0], inv[0], c[0], c[3]);
    shell_real ty = shell_axis_exit(o[1], d[1], inv[1], c[1], c[4]);
    shell_real tz = shell_axis_exit(o[2], d[2], inv[2], c[2], c[5]);
    shell_real t = shell_min(tx, shell_min(ty, tz));
    SHELL_MASK(shell_real) on_x = tx == t;
    SHELL_MASK(shell_real) on_y = ty == t;
    SHELL_MASK(shell_real) on_z = tz == t;
    shell_i32 zero = (shell_i32)0, one = (shell_i32)1;
    *ties = shell_select(on_x, one, zero) + shell_select(on_y, one, zero) +
            shell_select(on_z, one, zero);
    if (one_face) {
        on_z = on_z && !on_x && !on_y;
        on_y = on_y && !on_x;
    }
    next[0] = shell_axis_next(o[0], d[0], inv[0], t, c[0], c[3], e[0], on_x);
    next[1] = shell_axis_next(o[1], d[1], inv[1], t, c[1], c[4], e[1], on_y);
    next[2] = shell_axis_next(o[2], d[2], inv[2], t, c[2], c[5], e[2], on_z);
    return t;
}

/// shell_exit_voxel for one ray and a box: where the ray leaves box b, having entered it in voxel
/// (ex,ey,ez).
SHELL_STEP_FN shell_exit shell_exit_through(shell_index_ray r, shell_box b, shell_i32 ex,
                                            shell_i32 ey, shell_i32 ez, int one_face) {
    shell_real o[3] = {r.ox, r.oy, r.oz};
    shell_real d[3] = {r.dx, r.dy, r.dz};
    shell_real inv[3] = {r.ix, r.iy, r.iz};
    shell_i32 c[6] = {b.lo_x, b.lo_y, b.lo_z, b.hi_x, b.hi_y, b.hi_z};
    shell_i32 e[3] = {ex, ey, ez};
    shell_i32 next[3];
    shell_exit out;
    out.t = shell_exit_voxel(o, d, inv, c, e, one_face, next, &out.ties);
    out.x = next[0];
    out.y = next[1];
    out.z = next[2];
    return out;
}

/// Algorithm 1's step: where the ray leaves box b, through a face, an edge or a corner.
SHELL_FN shell_exit shell_exit_box(shell_index_ray r, shell_box b, shell_i32 ex, shell_i32 ey,
                                   shell_i32 ez) {
    return shell_exit_through(r, b, ex, ey, ez, 0);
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

/// shell_exit_offset_LAYOUT for one ray: after exit x from the region of unit u (box b).
#define SHELL_NEXT_OFFSET(layout)                                                                  \
    SHELL_FN shell_u32 shell_next_offset_##layout(shell_unit u, shell_box b, shell_exit x) {       \
        shell_i32 c[6] = {b.lo_x, b.lo_y, b.lo_z, b.hi_x, b.hi_y, b.hi_z};                         \
        shell_i32 v[3] = {x.x, x.y, x.z};                                                          \
        return shell_exit_offset_##layout(shell_flags_##layout(u.lo, u.hi), c, v);                 \
    }
SHELL_NEXT_OFFSET(paper)
SHELL_NEXT_OFFSET(faces)
SHELL_NEXT_OFFSET(compressed)
SHELL_NEXT_OFFSET(narrow)

/// Whether a unit's base is the out-of-scene sentinel: the ray has left the grid.
SHELL_U32_LANES_TEMPLATE
SHELL_FN SHELL_MASK(shell_u32) shell_leaves_scene(shell_u32 base) {
    return base == (shell_u32)SHELL_OUTSIDE;
}

/// Whether a step is a faces layout's zero-length pass: the exit before it crossed one of several
/// tied axes (`tied`), and the ray leaves this region at the t it entered.
SHELL_LANES_TEMPLATE
SHELL_FN SHELL_MASK(shell_real)
    shell_is_pass(SHELL_MASK(shell_real) tied, shell_real t_out, shell_real t) {
    return tied && t_out == t;
}

/// Where a step's visit ends: the exit, clamped to [t, t_end] (the ray's end in the grid).
SHELL_LANES_TEMPLATE
SHELL_FN shell_real shell_step_end(shell_real t_exit, shell_real t, shell_real t_end) {
    return fmin(fmax(t_exit, t), t_end);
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

/// Parameter where the ray enters the slab [0, n] on one axis; -inf if parallel.
SHELL_FN shell_real shell_slab_near(shell_real o, shell_real d, shell_real inv, shell_i32 n) {
    if (d > 0) return (0 - o) * inv;
    if (d < 0) return ((shell_real)n - o) * inv;
    return -SHELL_INFINITY;
}

/// A ray parallel to an axis misses the grid unless its origin lies in [0, n) on that axis.
SHELL_FN int shell_slab_misses(shell_real o, shell_real d, shell_i32 n) {
    return d == 0 && !(o >= 0 && o < (shell_real)n);
}

/// How the ray [t_min, t_max] meets the grid (nx,ny,nz). An entry through an edge or a corner
/// takes the first tied face in the order x, y, z: the entry table holds the voxel on each.
SHELL_FN shell_entry shell_enter_grid(shell_index_ray r, shell_i32 nx, shell_i32 ny, shell_i32 nz,
                                      shell_real t_min, shell_real t_max) {
    shell_real near_x = shell_slab_near(r.ox, r.dx, r.ix, nx);
    shell_real near_y = shell_slab_near(r.oy, r.dy, r.iy, ny);
    shell_real near_z = shell_slab_near(r.oz, r.dz, r.iz, nz);
    shell_real t_near = fmax(near_x, fmax(near_y, near_z));
    shell_real t_far = fmin(shell_axis_exit(r.ox, r.dx, r.ix, 0, nx - 1),
                            fmin(shell_axis_exit(r.oy, r.dy, r.iy, 0, ny - 1),
                                 shell_axis_exit(r.oz, r.dz, r.iz, 0, nz - 1)));
    shell_entry e;
    e.status = SHELL_ENTRY_MISS;
    e.face = 0;
    e.t = fmax(t_near, t_min);
    e.t_end = fmin(t_far, t_max);
    e.x = e.y = e.z = 0;
    if (shell_slab_misses(r.ox, r.dx, nx) || shell_slab_misses(r.oy, r.dy, ny) ||
        shell_slab_misses(r.oz, r.dz, nz) || !(e.t < e.t_end))
        return e;
    e.x = shell_voxel_after(r.ox, r.dx, r.ix, e.t, 0, nx - 1);
    e.y = shell_voxel_after(r.oy, r.dy, r.iy, e.t, 0, ny - 1);
    e.z = shell_voxel_after(r.oz, r.dz, r.iz, e.t, 0, nz - 1);
    if (t_min > t_near) {
        e.status = SHELL_ENTRY_INSIDE;
        return e;
    }
    e.status = SHELL_ENTRY_FACE;
    if (r.dx != 0 && near_x == t_near) {
        e.face = r.dx > 0 ? 0 : 1;
        e.x = r.dx > 0 ? 0 : nx - 1;
    } else if (r.dy != 0 && near_y == t_near) {
        e.face = r.dy > 0 ? 2 : 3;
        e.y = r.dy > 0 ? 0 : ny - 1;
    } else {
        e.face = r.dz > 0 ? 4 : 5;
        e.z = r.dz > 0 ? 0 : nz - 1;
    }
    return e;
}

/// Offset in the entry table of the boundary voxel (x,y,z) on the given face of the grid.
SHELL_FN shell_u32 shell_entry_offset(shell_i32 face, shell_i32 x, shell_i32 y, shell_i32 z,
                                      shell_i32 nx, shell_i32 ny, shell_i32 nz) {
    return shell_face_offset(face, x, y, z, (shell_u32)nx, (shell_u32)ny, (shell_u32)nz);
}

/// Longest possible walk: every step raises sum(sign(d) * voxel) by at least one.
SHELL_FN shell_u32 shell_step_bound(shell_i32 nx, shell_i32 ny, shell_i32 nz) {
    return (shell_u32)(nx + ny + nz + 3);
}

#endif
