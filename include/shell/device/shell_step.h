/// The per-step arithmetic of a Shell walk, written once in a C subset that compiles both as
/// C++ (the scalar backend, the builder) and as OpenCL C 1.2 (the device backend).
///
/// Everything here works on values: no allocation, no recursion, no library calls beyond
/// floor/rint/fmin/fmax. Coordinates are in *index space*: voxel (i,j,k) covers
/// [i,i+1) x [j,j+1) x [k,k+1). Here: the precision and the lane templates, the shared records
/// (a unit, a box, a ray, an exit, an entry), where a ray leaves a box and how it meets the grid.
/// Each unit layout's own arithmetic is shell/device/unit_layouts.h.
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

/// 1/d, or 0 where the ray does not move along the axis.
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

/// Longest possible walk: every step raises sum(sign(d) * voxel) by at least one.
SHELL_FN shell_u32 shell_step_bound(shell_i32 nx, shell_i32 ny, shell_i32 nz) {
    return (shell_u32)(nx + ny + nz + 3);
}

#endif
