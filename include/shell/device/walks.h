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

/// Shell: enter with one read of the entry table (or locate the start), then per region compute
/// the exit, address the outside voxel's unit in the region's SR, read it, and continue in the
/// region it names. A faces layout's exit through an edge is a zero-length pass: counted, not
/// visited.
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
    shell_u32 bound = shell_step_bound(nx, ny, nz);
    int one_face = SHELL_L(one_face)();
    shell_real t = e.t;
    shell_i32 vx = e.x, vy = e.y, vz = e.z;
    int tied = 0; // the last exit crossed one of several tied axes
    for (shell_u32 steps = 1;; ++steps) {
        shell_box b = SHELL_L(unit_box)(u);
        shell_exit x = shell_exit_through(r, b, vx, vy, vz, one_face);
        shell_real t_out = shell_step_end(x.t, t, e.t_end);
        if (steps > bound) return SHELL_FLAG_STEP_BOUND;
        if (shell_is_pass(tied, t_out, t)) {
            ++c->passes;
        } else {
            ++c->regions;
            if (!shell_sink_visit(sink,
                                  shell_visit_of(u.base, t, t_out, u.attribute,
                                                 shell_axes_left(b, x.x, x.y, x.z, x.t, e.t_end))))
                return 0;
        }
        if (x.t >= e.t_end) return 0;
        shell_unit next = SHELL_L(read_unit)(units, u.base + SHELL_L(next_offset)(u, b, x));
        ++c->reads;
        if (shell_leaves_scene(next.base)) return 0;
        u = next;
        t = t_out;
        vx = x.x;
        vy = x.y;
        vz = x.z;
        tied = one_face && x.ties > 1;
    }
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

/// 3D-DDA: voxel by voxel over the grid of encoded attributes (x fastest); a region's handle is
/// its voxel's linear index.
SHELL_SINK_TEMPLATE
SHELL_FN shell_u32 dda_walk(SHELL_GLOBAL const shell_u32* values, shell_index_ray r, shell_entry e,
                            shell_i32 nx, shell_i32 ny, shell_i32 nz, shell_sink_t* sink,
                            shell_walk_counts* c) {
    if (e.status == SHELL_ENTRY_MISS) return 0;
    dda_state state = dda_start(r, e.x, e.y, e.z);
    shell_real t = e.t;
    for (;;) {
        shell_u32 index = (shell_u32)state.x +
                          (shell_u32)nx * ((shell_u32)state.y + (shell_u32)ny * (shell_u32)state.z);
        shell_u32 value = values[index];
        ++c->reads;
        ++c->regions;
        shell_real t_exit = dda_exit_t(state);
        shell_real t_out = shell_step_end(t_exit, t, e.t_end);
        shell_u32 axes = t_exit > e.t_end ? 0u
                                          : (shell_u32)(state.tx == t_exit) |
                                                ((shell_u32)(state.ty == t_exit) << 1) |
                                                ((shell_u32)(state.tz == t_exit) << 2);
        if (!shell_sink_visit(sink, shell_visit_of(index, t, t_out, value, axes))) return 0;
        if (t_exit >= e.t_end) return 0;
        dda_advance(r, &state);
        if (shell_outside_grid(state.x, state.y, state.z, nx, ny, nz)) return 0;
        t = t_out;
    }
}

#endif
