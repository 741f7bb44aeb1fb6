/// The per-step arithmetic of the 3D-DDA baseline (Amanatides and Woo 1987) over the raw voxel
/// grid, in the same C subset as shell_step.h. Each axis keeps the parameter of its next plane;
/// a step leaves the voxel at the smallest of them, through every axis that reaches it (so exact
/// edge and corner crossings step diagonally, as Shell does). Plane parameters are recomputed from
/// the voxel index rather than accumulated, so they carry no drift.
#ifndef SHELL_DEVICE_DDA_STEP_H
#define SHELL_DEVICE_DDA_STEP_H

#include "shell/device/shell_step.h"

typedef struct {
    shell_i32 x, y, z;
    shell_real tx, ty, tz; ///< parameter of the next plane on each axis
} dda_state;

SHELL_FN dda_state dda_start(shell_index_ray r, shell_i32 x, shell_i32 y, shell_i32 z) {
    dda_state s;
    s.x = x;
    s.y = y;
    s.z = z;
    s.tx = shell_axis_exit(r.ox, r.dx, r.ix, x, x);
    s.ty = shell_axis_exit(r.oy, r.dy, r.iy, y, y);
    s.tz = shell_axis_exit(r.oz, r.dz, r.iz, z, z);
    return s;
}

SHELL_LANES_TEMPLATE
SHELL_FN shell_real dda_exit_of(shell_real tx, shell_real ty, shell_real tz) {
    return fmin(tx, fmin(ty, tz));
}

SHELL_FN shell_real dda_exit_t(dda_state s) {
    return dda_exit_of(s.tx, s.ty, s.tz);
}

/// One axis of a step that leaves the voxel at t: where this axis's plane is the one reached, the
/// voxel moves on by one and the axis's next plane parameter is recomputed from the new index.
/// Branch-free, so that a packet walk steps every lane with it.
SHELL_LANES_TEMPLATE
SHELL_FN void dda_axis_advance(shell_real o, shell_real d, shell_real inv, shell_real t,
                               shell_i32* v, shell_real* t_axis) {
    shell_i32 moved = *v + shell_select(d > (shell_real)0.0f, (shell_i32)1, (shell_i32)-1);
    *v = shell_select(*t_axis == t, moved, *v);
    *t_axis = shell_select(*t_axis == t, shell_axis_exit(o, d, inv, moved, moved), *t_axis);
}

/// Moves to the next voxel, leaving at t = dda_exit_t(*s).
SHELL_FN void dda_advance(shell_index_ray r, dda_state* s) {
    shell_real t = dda_exit_t(*s);
    dda_axis_advance(r.ox, r.dx, r.ix, t, &s->x, &s->tx);
    dda_axis_advance(r.oy, r.dy, r.iy, t, &s->y, &s->ty);
    dda_axis_advance(r.oz, r.dz, r.iz, t, &s->z, &s->tz);
}

#endif
