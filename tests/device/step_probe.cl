// Compiled as OpenCL C 1.2 by the test suite (no device needed): the per-step headers and the
// walks of Shell, the Kd-rope and the 3D-DDA must stay inside the C subset both languages share,
// in float and in double.
#define SHELL_WALK_LAYOUT compressed
#include "shell/device/queries.h"

/// The simplest sink: sums the path.
typedef struct {
    shell_real sum;
} shell_sink_t;

SHELL_FN int shell_sink_visit(shell_sink_t* s, shell_region_visit v) {
    s->sum = shell_path_add(s->sum, 1, v.t_enter, v.t_exit);
    return 1;
}

#include "shell/device/walks.h"

__kernel void step_probe(__global const shell_unit* units, __global const float* rays,
                         __global float* out) {
    size_t i = get_global_id(0);
    shell_index_ray r;
    r.ox = rays[6 * i];
    r.oy = rays[6 * i + 1];
    r.oz = rays[6 * i + 2];
    r.dx = rays[6 * i + 3];
    r.dy = rays[6 * i + 4];
    r.dz = rays[6 * i + 5];
    r.ix = shell_inverse(r.dx);
    r.iy = shell_inverse(r.dy);
    r.iz = shell_inverse(r.dz);
    shell_entry e = shell_enter_grid(r, 4, 4, 4, 0, SHELL_INFINITY);
    shell_sink_t sink = {0};
    shell_walk_counts c = {0, 0, 0, 0};
    shell_u32 raised = shell_walk(units, r, e, 4, 4, 4, &sink, &c);
    shell_unit u = units[shell_entry_offset(e.face, e.x, e.y, e.z, 4, 4, 4)];
    shell_box b = shell_unpack_box(u.lo, u.hi);
    shell_exit x = shell_exit_box(r, b, e.x, e.y, e.z);
    out[i] = (float)sink.sum + (float)raised + (float)x.t +
             (float)shell_unit_offset(
                 x.x - b.lo_x, x.y - b.lo_y, x.z - b.lo_z, (shell_u32)(b.hi_x - b.lo_x + 1),
                 (shell_u32)(b.hi_y - b.lo_y + 1), (shell_u32)(b.hi_z - b.lo_z + 1));
}

__kernel void baseline_probe(__global const kdrope_node* nodes, __global const kdrope_leaf* leaves,
                             __global float* out) {
    size_t i = get_global_id(0);
    shell_index_ray r;
    r.ox = -1;
    r.oy = 0.5f;
    r.oz = 0.5f;
    r.dx = 1;
    r.dy = 0.25f;
    r.dz = 0;
    r.ix = shell_inverse(r.dx);
    r.iy = shell_inverse(r.dy);
    r.iz = shell_inverse(r.dz);
    shell_u32 reads = 0;
    shell_u32 leaf = kdrope_descend(nodes, 0u, 0, 0, (shell_i32)i, &reads);
    shell_entry e = shell_enter_grid(r, 4, 4, 4, 0, SHELL_INFINITY);
    shell_sink_t sink = {0};
    shell_walk_counts c = {0, 0, 0, 0};
    shell_u32 raised = kdrope_walk(nodes, leaves, r, e, 4, 4, 4, &sink, &c);
    kdrope_leaf l = leaves[leaf];
    shell_box b = shell_unpack_box(l.lo, l.hi);
    raised |= dda_walk((__global const shell_u32*)leaves, r, e, 4, 4, 4, &sink, &c);
    out[i] = (float)sink.sum + (float)raised + (float)c.reads +
             (float)l.rope[kdrope_face_towards(b, 1, 2, 3)];
}
