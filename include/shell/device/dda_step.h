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

SHELL_FN shell_real dda_exit_t(dda_state s) {
    return fmin(s.tx, fmin(s.ty, s.tz));
}

/// Moves to the next voxel, leaving at t = dda_exit_t(*s).
SHELL_FN void dda_advance(shell_index_ray r, dda_state* s) {
    shell_real t = dda_exit_t(*s);
    if (s->tx == t) {
        s->x += r.dx > 0 ? 1 : -1;
        s->tx = shell_axis_exit(r.ox, r.dx, r.ix, s->x, s->x);
    }
    if (s->ty == t) {
        s->y += r.dy > 0 ? 1 : -1;
        s->ty = shell_axis_exit(r.oy, r.dy, r.iy, s->y, s->y);
    }
    if (s->tz == t) {
        s->z += r.dz > 0 ? 1 : -1;
        s->tz = shell_axis_exit(r.oz, r.dz, r.iz, s->z, s->z);
    }
}

#endif
