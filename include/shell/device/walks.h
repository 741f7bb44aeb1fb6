/// The walk loops, written once in the C subset of shell_step.h: Shell's (the paper's
/// Algorithm 1, in the layout the caller names), the Kd-rope's and the 3D-DDA's. The scalar
/// backend (shell/walker.hpp, shell/baselines/*.hpp) instantiates them as C++ templates, the
/// OpenCL kernels (backends/opencl/kernels/walks.cl) compile them as OpenCL C.
///
/// A walk starts from a ray already in index space and its grid entry (shell_enter_grid); each
/// region it visits goes to `shell_sink_visit(sink, visit)`, which returns 0 to stop the walk.
/// It counts into *c (regions, per-region reads, other reads, passes) and returns 0, or
/// SHELL_FLAG_STEP_BOUND for a walk that broke its bound (a bug: the tests show no ray comes near
/// it), which the host turns into std::logic_error and a device into its flag word.
///
/// What is a parameter, and how:
/// - The sink: in C++ a template parameter (the walk query itself: `visit` on a
///   shell_region_visit); in OpenCL C the includer defines `shell_sink_t` and
///   `shell_sink_visit` before including this header.
/// - The Shell unit layout: in C++ the template parameter L (shell/shell_layout.hpp's policies,
///   whose static functions wrap the per-layout ones of shell_step.h); in OpenCL C the program
///   defines SHELL_WALK_LAYOUT (paper, faces, compressed or narrow) and SHELL_L picks that layout's
///   functions by name. Either way no walk branches on a layout at run time.
/// - The precision: shell_real, double in C++ (the scalar backend is the exact reference) and
///   float on a device unless SHELL_REAL_DOUBLE. Both sides run the same caps (the step bound,
///   the Kd-rope's reads per region), so a walk fails the same way on either.
#ifndef SHELL_DEVICE_WALKS_H
#define SHELL_DEVICE_WALKS_H

#include "shell/device/dda_step.h"
#include "shell/device/kdrope_step.h"
#include "shell/device/queries.h"
#include "shell/device/records.h"
#include "shell/device/shell_step.h"
#include "shell/device/unit_layouts.h"

#ifdef __OPENCL_C_VERSION__
#define SHELL_PASTE_(a, b) a##b
#define SHELL_PASTE(a, b) SHELL_PASTE_(a, b)
/// The program's layout's function `name`: SHELL_L(unit_box) is shell_unit_box_paper where
/// SHELL_WALK_LAYOUT is paper.
#define SHELL_L(name) SHELL_PASTE(shell_##name##_, SHELL_WALK_LAYOUT)
#define SHELL_LAYOUT_TEMPLATE
#define SHELL_SINK_TEMPLATE
#define SHELL_LAYOUT_SINK_TEMPLATE
#define SHELL_LOCATE shell_locate
#else
#define SHELL_L(name) L::name
#define SHELL_LAYOUT_TEMPLATE template <class L>
#define SHELL_SINK_TEMPLATE template <class shell_sink_t>
#define SHELL_LAYOUT_SINK_TEMPLATE template <class L, class shell_sink_t>
#define SHELL_LOCATE shell_locate<L>

/// A C++ walk's sink is its query.
template <class Query>
inline int shell_sink_visit(Query* q, shell_region_visit v) {
    return q->visit(v) ? 1 : 0;
}
#endif

SHELL_FN shell_region_visit shell_visit_of(shell_u32 base, shell_real t_enter, shell_real t_exit,
                                           shell_u32 attribute, shell_u32 exit_axes) {
    shell_region_visit v;
    v.base = base;
    v.t_enter = t_enter;
    v.t_exit = t_exit;
    v.attribute = attribute;
    v.exit_axes = exit_axes;
    return v;
}

/// The walk loops (shell_walk_loop, dda_walk_loop) are written over *lanes*: one ray (the scalar
/// backend, the OpenCL kernels) or, in C++, a packet of rays (shell/backends/simd.hpp), as a
/// policy P of types and operations:
///   real    a ray parameter          coord   a voxel coordinate as the step functions take it
///   word    a unit field, an offset  ints    a box corner as a layout unpacks it
///   mask    a comparison of reals    counts  the walk's counters (regions, reads, passes)
///   unit    a read unit's four words (lo, hi, base, attribute)
///   any(m); count(&n, m); visit(sink, m, base, t_enter, t_exit, attribute, axes), the lanes of m
///   that go on; read_unit<L>(units, cell, m); load(values, index, m); coord_of(ints);
///   ints_of(coord); word_of(coord); word_mask(m); real_mask(a word comparison); bit(m, k);
///   within(index, count).
/// A lane outside m is neither read, counted nor visited; its other state may run on unused. For
/// one ray a mask is a truth value and each operation the statement it names (shell_one_*
/// below), so the loop does what a loop of branches would. In the loops' bodies shell_real and
/// shell_i32 name P's real and coord (SHELL_LANE_TYPES), so the step functions' lane templates
/// take them as they are.
#ifdef __OPENCL_C_VERSION__
#define SHELL_LANE(name) shell_one_##name
#define SHELL_LANE_T(name) shell_one_##name##_t
#define SHELL_LANE_TYPES
#define SHELL_LAYOUT_LANES_TEMPLATE
#define SHELL_LANES_SINK_TEMPLATE
#define SHELL_LANE_READ_UNIT shell_one_read_unit
#define SHELL_ONE_RAY
#define SHELL_ONE_RAY_OF_LAYOUT
typedef shell_real shell_one_real_t;
typedef shell_i32 shell_one_coord_t;
typedef int shell_one_mask_t;
typedef shell_walk_counts shell_one_counts_t;
typedef shell_unit shell_one_unit_t;
typedef shell_u32 shell_word;
typedef shell_i32 shell_ints;
#else
#define SHELL_LANE(name) P::name
#define SHELL_LANE_T(name) typename P::name
#define SHELL_LANE_TYPES                                                                           \
    using shell_real = typename P::real;                                                           \
    using shell_i32 = typename P::coord;                                                           \
    using shell_word = typename P::word;                                                           \
    using shell_ints [[maybe_unused]] = typename P::ints;
#define SHELL_LAYOUT_LANES_TEMPLATE template <class L, class P, class shell_sink_t>
#define SHELL_LANES_SINK_TEMPLATE template <class P, class shell_sink_t>
#define SHELL_LANE_READ_UNIT P::template read_unit<L>
#define SHELL_ONE_RAY <shell_one_ray>
#define SHELL_ONE_RAY_OF_LAYOUT <L, shell_one_ray>
#endif

/// The operations of one ray's lanes.
SHELL_FN int shell_one_any(SHELL_MASK(shell_real) m) {
    return m;
}

SHELL_FN void shell_one_count(shell_u32* n, SHELL_MASK(shell_real) m) {
    if (m) ++*n;
}

SHELL_SINK_TEMPLATE
SHELL_FN SHELL_MASK(shell_real)
    shell_one_visit(shell_sink_t* sink, SHELL_MASK(shell_real) m, shell_u32 base,
                    shell_real t_enter, shell_real t_exit, shell_u32 attribute, shell_u32 axes) {
    return m && shell_sink_visit(sink, shell_visit_of(base, t_enter, t_exit, attribute, axes));
}

/// values[index]: one ray loads only while it is live.
SHELL_FN shell_u32 shell_one_load(SHELL_GLOBAL const shell_u32* values, shell_u32 index,
                                  SHELL_MASK(shell_real) m) {
    (void)m;
    return values[index];
}

SHELL_FN shell_i32 shell_one_coord_of(shell_i32 c) {
    return c;
}

SHELL_FN shell_i32 shell_one_ints_of(shell_i32 v) {
    return v;
}

SHELL_FN shell_u32 shell_one_word_of(shell_i32 v) {
    return (shell_u32)v;
}

SHELL_FN SHELL_MASK(shell_real) shell_one_word_mask(SHELL_MASK(shell_real) m) {
    return m;
}

SHELL_FN SHELL_MASK(shell_real) shell_one_real_mask(SHELL_MASK(shell_u32) m) {
    return m;
}

SHELL_FN shell_u32 shell_one_bit(SHELL_MASK(shell_real) m, int k) {
    return (shell_u32)(m ? 1u : 0u) << k;
}

SHELL_FN SHELL_MASK(shell_real) shell_one_within(shell_u32 index, shell_u32 count) {
    return index < count;
}

/// The axes whose planes a ray crosses leaving box b into voxel (x,y,z) at t_exit (bit a for
/// axis a: those on which the voxel lies outside the box), or 0 where the ray ends first, at
/// t_end (its t_max).
SHELL_FN shell_u32 shell_axes_left(shell_box b, shell_i32 x, shell_i32 y, shell_i32 z,
                                   shell_real t_exit, shell_real t_end) {
    if (t_exit > t_end) return 0u;
    return (shell_u32)(x < b.lo_x || x > b.hi_x) | ((shell_u32)(y < b.lo_y || y > b.hi_y) << 1) |
           ((shell_u32)(z < b.lo_z || z > b.hi_z) << 2);
}

SHELL_FN int shell_outside_grid(shell_i32 x, shell_i32 y, shell_i32 z, shell_i32 nx, shell_i32 ny,
                                shell_i32 nz) {
    return x < 0 || y < 0 || z < 0 || x >= nx || y >= ny || z >= nz;
}

#if !defined(__OPENCL_C_VERSION__) || defined(SHELL_WALK_LAYOUT)

/// The unit at `cell`, read only where the ray goes on.
SHELL_LAYOUT_TEMPLATE
SHELL_FN shell_unit shell_one_read_unit(SHELL_GLOBAL const shell_unit* units, shell_u32 cell,
                                        SHELL_MASK(shell_real) m) {
    shell_unit u;
    if (m) return SHELL_L(read_unit)(units, cell);
    u.lo = u.hi = u.attribute = 0u;
    u.base = SHELL_OUTSIDE;
    return u;
}

#ifndef __OPENCL_C_VERSION__
/// One ray as lanes: the shell_one_* operations under P's names.
struct shell_one_ray {
    using real = shell_real;
    using coord = shell_i32;
    using word = shell_u32;
    using ints = shell_i32;
    using mask = bool;
    using counts = shell_walk_counts;
    using unit = shell_unit;
    static bool any(bool m) { return shell_one_any(m); }
    static void count(shell_u32* n, bool m) { shell_one_count(n, m); }
    template <class Sink>
    static bool visit(Sink* s, bool m, shell_u32 base, real t0, real t1, word attribute,
                      word axes) {
        return shell_one_visit(s, m, base, t0, t1, attribute, axes);
    }
    template <class L>
    static shell_unit read_unit(const shell_unit* units, shell_u32 cell, bool m) {
        return shell_one_read_unit<L>(units, cell, m);
    }
    static word load(const shell_u32* values, shell_u32 index, bool m) {
        return shell_one_load(values, index, m);
    }
    static coord coord_of(ints c) { return shell_one_coord_of(c); }
    static ints ints_of(coord v) { return shell_one_ints_of(v); }
    static word word_of(coord v) { return shell_one_word_of(v); }
    static bool word_mask(bool m) { return shell_one_word_mask(m); }
    static bool real_mask(bool m) { return shell_one_real_mask(m); }
    static word bit(bool m, int k) { return shell_one_bit(m, k); }
    static bool within(word index, word count) { return shell_one_within(index, count); }
};
#endif

/// Point location for a ray that starts inside the grid: walk a line parallel to one axis from the
/// nearest grid face to voxel (x,y,z), one unit per region on the way. Only integer arithmetic,
/// so it is exact; at most n reads along the chosen axis, added to *reads. Returns the unit naming
/// the region.
SHELL_LAYOUT_TEMPLATE
SHELL_FN shell_unit shell_locate(SHELL_GLOBAL const shell_unit* units, shell_i32 x, shell_i32 y,
                                 shell_i32 z, shell_i32 nx, shell_i32 ny, shell_i32 nz,
                                 shell_u32* reads) {
    shell_i32 dist[6];
    dist[0] = x;
    dist[1] = nx - 1 - x;
    dist[2] = y;
    dist[3] = ny - 1 - y;
    dist[4] = z;
    dist[5] = nz - 1 - z;
    shell_i32 face = 0;
    for (shell_i32 f = 1; f < 6; ++f)
        if (dist[f] < dist[face]) face = f;
    shell_i32 axis = face >> 1;
    shell_i32 high = face & 1;
    shell_i32 v[3];
    v[0] = x;
    v[1] = y;
    v[2] = z;
    shell_i32 target = v[axis];
    v[axis] = high ? (axis == 0 ? nx : (axis == 1 ? ny : nz)) - 1 : 0;
    shell_unit u =
        SHELL_L(read_unit)(units, shell_entry_offset(face, v[0], v[1], v[2], nx, ny, nz));
    *reads += 1;
    for (;;) {
        shell_box b = SHELL_L(unit_box)(u);
        shell_i32 lo[3];
        shell_i32 hi[3];
        lo[0] = b.lo_x;
        lo[1] = b.lo_y;
        lo[2] = b.lo_z;
        hi[0] = b.hi_x;
        hi[1] = b.hi_y;
        hi[2] = b.hi_z;
        if (target >= lo[axis] && target <= hi[axis]) return u;
        v[axis] = high ? lo[axis] - 1 : hi[axis] + 1;
        *reads += 1;
        u = SHELL_L(read_unit)(
            units, u.base + SHELL_L(face_unit)(b, SHELL_L(unit_flags)(u), 2 * axis + (high ? 0 : 1),
                                               v[0] - b.lo_x, v[1] - b.lo_y, v[2] - b.lo_z));
    }
}

/// Shell's loop from the unit u of the region holding voxel v at t: per region compute the exit,
/// address the outside voxel's unit in the region's SR, read it, and continue in the region it
/// names, until the ray reaches t_end or leaves the scene. A faces layout's exit through an edge
/// is a zero-length pass: counted, not visited. Returns 0, or SHELL_FLAG_STEP_BOUND for a walk that
/// broke its bound.
SHELL_LAYOUT_LANES_TEMPLATE
SHELL_FN shell_u32 shell_walk_loop(SHELL_GLOBAL const shell_unit* units,
                                   const SHELL_LANE_T(real) * o, const SHELL_LANE_T(real) * d,
                                   const SHELL_LANE_T(real) * inv, SHELL_LANE_T(unit) u,
                                   SHELL_LANE_T(coord) * v, SHELL_LANE_T(real) t,
                                   SHELL_LANE_T(real) t_end, SHELL_LANE_T(mask) active,
                                   shell_u32 bound, shell_sink_t* sink, SHELL_LANE_T(counts) * c) {
    SHELL_LANE_TYPES
    int one_face = SHELL_L(one_face)();
    SHELL_MASK(shell_real) tied = t < t; // the last exit crossed one of several tied axes
    for (shell_u32 steps = 1; SHELL_LANE(any)(active); ++steps) {
        if (steps > bound) return SHELL_FLAG_STEP_BOUND;
        shell_ints c6[6];
        SHELL_L(unit_corners)(u.lo, u.hi, c6);
        shell_i32 box[6];
        for (int k = 0; k < 6; ++k) box[k] = SHELL_LANE(coord_of)(c6[k]);
        shell_i32 next[3];
        shell_i32 ties;
        shell_real t_exit = shell_exit_voxel(o, d, inv, box, v, one_face, next, &ties);
        shell_real t_out = shell_step_end(t_exit, t, t_end);
        SHELL_MASK(shell_real) pass = active && shell_is_pass(tied, t_out, t);
        SHELL_MASK(shell_real) visit = active && !pass;
        SHELL_LANE(count)(&c->passes, pass);
        SHELL_LANE(count)(&c->regions, visit);
        // The axes whose planes the ray crosses into the next voxel; none where it ends first.
        SHELL_MASK(shell_real) crosses = t_exit <= t_end;
        shell_word axes = SHELL_LANE(bit)(crosses && (next[0] < box[0] || next[0] > box[3]), 0) |
                          SHELL_LANE(bit)(crosses && (next[1] < box[1] || next[1] > box[4]), 1) |
                          SHELL_LANE(bit)(crosses && (next[2] < box[2] || next[2] > box[5]), 2);
        active = pass || SHELL_LANE(visit)(sink, visit, u.base, t, t_out, u.attribute, axes);
        SHELL_MASK(shell_real) go_on = active && t_exit < t_end;
        // Where no lane goes on, out before the next unit's address is computed and read.
        if (!SHELL_LANE(any)(go_on)) return 0;
        shell_ints to[3];
        for (int a = 0; a < 3; ++a) to[a] = SHELL_LANE(ints_of)(next[a]);
        shell_word cell = u.base + SHELL_L(exit_offset)(SHELL_L(flags)(u.lo, u.hi), c6, to);
        u = SHELL_LANE_READ_UNIT(units, cell, go_on);
        SHELL_LANE(count)(&c->reads, go_on);
        active = go_on && !SHELL_LANE(real_mask)(shell_leaves_scene(u.base));
        t = t_out;
        for (int a = 0; a < 3; ++a) v[a] = next[a];
        // Only a one-face layout passes through an edge; elsewhere `ties` is never read.
        if (one_face) tied = ties > (shell_i32)1;
    }
    return 0;
}

/// Shell: enter with one read of the entry table (or locate the start), then Shell's loop.
SHELL_LAYOUT_SINK_TEMPLATE
SHELL_FN shell_u32 shell_walk(SHELL_GLOBAL const shell_unit* units, shell_index_ray r,
                              shell_entry e, shell_i32 nx, shell_i32 ny, shell_i32 nz,
                              shell_sink_t* sink, shell_walk_counts* c) {
    if (e.status == SHELL_ENTRY_MISS) return 0;
    shell_unit u;
    if (e.status == SHELL_ENTRY_FACE) {
        u = SHELL_L(read_unit)(units, shell_entry_offset(e.face, e.x, e.y, e.z, nx, ny, nz));
        c->reads = 1;
    } else {
        u = SHELL_LOCATE(units, e.x, e.y, e.z, nx, ny, nz, &c->extra_reads);
    }
    shell_real o[3] = {r.ox, r.oy, r.oz};
    shell_real d[3] = {r.dx, r.dy, r.dz};
    shell_real inv[3] = {r.ix, r.iy, r.iz};
    shell_i32 v[3] = {e.x, e.y, e.z};
    return shell_walk_loop SHELL_ONE_RAY_OF_LAYOUT(units, o, d, inv, u, v, e.t, e.t_end, 1,
                                                   shell_step_bound(nx, ny, nz), sink, c);
}

#endif

/// Kd-rope: leave a leaf through its exit face, follow that face's rope and descend to the leaf
/// holding the next voxel. An edge or corner exit reaches a face neighbour first, whose rope
/// towards the voxel leads on.
SHELL_SINK_TEMPLATE
SHELL_FN shell_u32 kdrope_walk(SHELL_GLOBAL const kdrope_node* nodes,
                               SHELL_GLOBAL const kdrope_leaf* leaves, shell_index_ray r,
                               shell_entry e, shell_i32 nx, shell_i32 ny, shell_i32 nz,
                               shell_sink_t* sink, shell_walk_counts* c) {
    if (e.status == SHELL_ENTRY_MISS) return 0;
    shell_u32 bound = shell_step_bound(nx, ny, nz);
    shell_i32 vx = e.x, vy = e.y, vz = e.z;
    shell_u32 leaf = kdrope_descend(nodes, 0, vx, vy, vz, &c->extra_reads);
    shell_real t = e.t;
    for (;;) {
        kdrope_head head = kdrope_read_head(leaves, leaf);
        if (++c->reads > KDROPE_READS_PER_REGION * bound) return SHELL_FLAG_STEP_BOUND;
        shell_box b = shell_unpack_box(head.lo, head.hi);
        if (!shell_box_contains(b, vx, vy, vz)) {
            // An edge or corner exit: the rope's subtree holds the face neighbour; one more rope
            // from there reaches the voxel.
            shell_u32 rope = leaves[leaf].rope[kdrope_face_towards(b, vx, vy, vz)];
            leaf = kdrope_descend(nodes, rope, vx, vy, vz, &c->extra_reads);
            continue;
        }
        shell_exit x = shell_exit_box(r, b, vx, vy, vz);
        shell_real t_out = shell_step_end(x.t, t, e.t_end);
        if (++c->regions > bound) return SHELL_FLAG_STEP_BOUND;
        if (!shell_sink_visit(sink,
                              shell_visit_of(leaf, t, t_out, head.attribute,
                                             shell_axes_left(b, x.x, x.y, x.z, x.t, e.t_end))))
            return 0;
        if (x.t >= e.t_end || shell_outside_grid(x.x, x.y, x.z, nx, ny, nz)) return 0;
        shell_u32 rope = leaves[leaf].rope[kdrope_face_towards(b, x.x, x.y, x.z)];
        vx = x.x;
        vy = x.y;
        vz = x.z;
        t = t_out;
        leaf = kdrope_descend(nodes, rope, vx, vy, vz, &c->extra_reads);
    }
}

/// The 3D-DDA's loop from voxel v at t: voxel by voxel over the grid of encoded attributes (x
/// fastest), a region's handle its voxel's linear index, moved by a stride on each axis that
/// steps. It stops where the ray reaches t_end or the grid's far plane, whose parameter is the
/// very expression the steps compute there (shell_axis_exit of the grid's box), so a ray leaves at
/// its last voxel's exit and never walks past the grid; an index outside the grid all the same
/// (it cannot happen) stops the ray, unread.
SHELL_LANES_SINK_TEMPLATE
SHELL_FN void dda_walk_loop(SHELL_GLOBAL const shell_u32* values, const SHELL_LANE_T(real) * o,
                            const SHELL_LANE_T(real) * d, const SHELL_LANE_T(real) * inv,
                            SHELL_LANE_T(coord) * v, SHELL_LANE_T(real) t, SHELL_LANE_T(real) t_end,
                            SHELL_LANE_T(mask) active, shell_i32 nx, shell_i32 ny, shell_i32 nz,
                            shell_sink_t* sink, SHELL_LANE_T(counts) * c) {
    SHELL_LANE_TYPES
    shell_i32 none_ahead = (shell_i32)0, one_ahead = (shell_i32)1, first = (shell_i32)0;
    shell_real tx = dda_plane_after(o[0], d[0], inv[0], v[0], none_ahead);
    shell_real ty = dda_plane_after(o[1], d[1], inv[1], v[1], none_ahead);
    shell_real tz = dda_plane_after(o[2], d[2], inv[2], v[2], none_ahead);
    shell_real tx2 = dda_plane_after(o[0], d[0], inv[0], v[0], one_ahead);
    shell_real ty2 = dda_plane_after(o[1], d[1], inv[1], v[1], one_ahead);
    shell_real tz2 = dda_plane_after(o[2], d[2], inv[2], v[2], one_ahead);
    shell_real t_far = dda_exit_of(shell_axis_exit(o[0], d[0], inv[0], first, (shell_i32)(nx - 1)),
                                   shell_axis_exit(o[1], d[1], inv[1], first, (shell_i32)(ny - 1)),
                                   shell_axis_exit(o[2], d[2], inv[2], first, (shell_i32)(nz - 1)));
    t_end = shell_min(t_end, t_far);
    shell_word row = (shell_word)(shell_u32)nx, slice = (shell_word)((shell_u32)nx * (shell_u32)ny);
    shell_word voxels = (shell_word)((shell_u32)nx * (shell_u32)ny * (shell_u32)nz);
    shell_word one = (shell_word)1u, zero = (shell_word)0u;
    shell_word sx = shell_select(SHELL_LANE(word_mask)(d[0] > (shell_real)0.0f), one, zero - one);
    shell_word sy = shell_select(SHELL_LANE(word_mask)(d[1] > (shell_real)0.0f), row, zero - row);
    shell_word sz =
        shell_select(SHELL_LANE(word_mask)(d[2] > (shell_real)0.0f), slice, zero - slice);
    shell_word index = SHELL_LANE(word_of)(v[0]) + row * SHELL_LANE(word_of)(v[1]) +
                       slice * SHELL_LANE(word_of)(v[2]);
    while (SHELL_LANE(any)(active)) {
        shell_word value = SHELL_LANE(load)(values, index, active);
        SHELL_LANE(count)(&c->regions, active);
        shell_real t_exit = dda_exit_of(tx, ty, tz);
        shell_real t_out = shell_step_end(t_exit, t, t_end);
        // The axes whose planes the ray crosses into the next voxel; none where it ends first.
        SHELL_MASK(shell_real) crosses = t_exit <= t_end;
        shell_word axes = SHELL_LANE(bit)(crosses && tx == t_exit, 0) |
                          SHELL_LANE(bit)(crosses && ty == t_exit, 1) |
                          SHELL_LANE(bit)(crosses && tz == t_exit, 2);
        active = SHELL_LANE(visit)(sink, active, index, t, t_out, value, axes);
        SHELL_MASK(shell_real) on = dda_axis_advance(o[0], d[0], inv[0], t_exit, &v[0], &tx, &tx2);
        index = shell_select(SHELL_LANE(word_mask)(on), index + sx, index);
        on = dda_axis_advance(o[1], d[1], inv[1], t_exit, &v[1], &ty, &ty2);
        index = shell_select(SHELL_LANE(word_mask)(on), index + sy, index);
        on = dda_axis_advance(o[2], d[2], inv[2], t_exit, &v[2], &tz, &tz2);
        index = shell_select(SHELL_LANE(word_mask)(on), index + sz, index);
        active = active && t_exit < t_end && SHELL_LANE(within)(index, voxels);
        t = t_out;
    }
    // One voxel read per region.
    c->reads = c->regions;
}

/// 3D-DDA: the DDA's loop from the ray's first voxel.
SHELL_SINK_TEMPLATE
SHELL_FN shell_u32 dda_walk(SHELL_GLOBAL const shell_u32* values, shell_index_ray r, shell_entry e,
                            shell_i32 nx, shell_i32 ny, shell_i32 nz, shell_sink_t* sink,
                            shell_walk_counts* c) {
    if (e.status == SHELL_ENTRY_MISS) return 0;
    shell_real o[3] = {r.ox, r.oy, r.oz};
    shell_real d[3] = {r.dx, r.dy, r.dz};
    shell_real inv[3] = {r.ix, r.iy, r.iz};
    shell_i32 v[3] = {e.x, e.y, e.z};
    dda_walk_loop SHELL_ONE_RAY(values, o, d, inv, v, e.t, e.t_end, 1, nx, ny, nz, sink, c);
    return 0;
}

#endif
