/// The per-step arithmetic of the 3D-DDA baseline (Amanatides and Woo 1987) over the raw voxel
/// grid, in the same C subset as shell_step.h. Each axis keeps the parameter of its next plane;
/// a step leaves the voxel at the smallest of them, through every axis that reaches it (so exact
/// edge and corner crossings step diagonally, as Shell does). Plane parameters are recomputed from
/// the voxel index rather than accumulated, so they carry no drift.
///
/// Each axis also keeps the parameter of the plane after its next one, computed a step ahead: a
/// step then only picks it, and the one after it is computed off the walk's critical path (the
/// smallest parameter, the axes that reach it, their next parameters), which is what limits a
/// packet walk.
#ifndef SHELL_DEVICE_DDA_STEP_H
#define SHELL_DEVICE_DDA_STEP_H

#include "shell/device/shell_step.h"

/// The parameter of the plane `planes` planes after the one a ray along d reaches first from
/// voxel v (0: that one, as shell_axis_exit finds it); +inf where the ray does not move along d.
SHELL_LANES_TEMPLATE
SHELL_FN shell_real dda_plane_after(shell_real o, shell_real d, shell_real inv, shell_i32 v,
                                    shell_i32 planes) {
    shell_i32 ahead = shell_select(d > (shell_real)0.0f, v + planes, v - planes);
    return shell_axis_exit(o, d, inv, ahead, ahead);
}

SHELL_LANES_TEMPLATE
SHELL_FN shell_real dda_exit_of(shell_real tx, shell_real ty, shell_real tz) {
    return shell_min(tx, shell_min(ty, tz));
}

/// One axis of a step that leaves the voxel at t: where this axis's plane is the one reached, the
/// voxel moves on by one along d, its next plane is the one after, and the plane after that is
/// computed from the new index (a positive direction's is 2 above it, a negative one's 1 below;
/// the sign tests on d do not change along a ray, and a packet's compiler hoists them out of its
/// loop). An axis the ray does not move along keeps +inf, so it is never the one reached.
/// Branch-free, so that a packet walk steps every lane with it; returns whether the axis moved.
SHELL_LANES_TEMPLATE
SHELL_FN SHELL_MASK(shell_real)
    dda_axis_advance(shell_real o, shell_real d, shell_real inv, shell_real t, shell_i32* v,
                     shell_real* t_axis, shell_real* t_after) {
    SHELL_MASK(shell_real) on = *t_axis == t;
    SHELL_MASK(shell_real) up = d > (shell_real)0.0f;
    *v = shell_select(on, *v + shell_select(up, (shell_i32)1, (shell_i32)-1), *v);
    *t_axis = shell_select(on, *t_after, *t_axis);
    *t_after = shell_select(
        on, ((shell_real)(*v + shell_select(up, (shell_i32)2, (shell_i32)-1)) - o) * inv, *t_after);
    return on;
}

#endif
