/// The visit steps of the built-in walk queries, in the C subset of shell_step.h: what a path
/// integral adds per region and how a first-hit query tests a region and decides to stop. The
/// scalar backend's queries (shell/queries.hpp, shell/mesh.hpp) and the OpenCL kernels' sink
/// (backends/opencl/kernels/walks.cl) both call these.
#ifndef SHELL_DEVICE_QUERIES_H
#define SHELL_DEVICE_QUERIES_H

#include "shell/device/shell_step.h"
#include "shell/device/triangle_hit.h"

/// One region on a ray, as a walk hands it to its query: the region's handle (a Shell SR base,
/// a Kd-rope leaf, a DDA voxel), where the ray is inside it, its encoded attribute, and the axes
/// whose planes the ray crosses at t_exit (bit a for axis a; 0 where the ray ends there, at its
/// t_max): what a gradient with respect to the ray differentiates.
typedef struct {
    shell_u32 base;
    shell_real t_enter;
    shell_real t_exit;
    shell_u32 attribute;
    shell_u32 exit_axes;
} shell_region_visit;

/// A path integral's sum after one more region [t_enter, t_exit], whose attribute decodes to
/// `value`: value x length in the ray's parameter (the caller scales the sum to world units
/// once). One expression, so that a device may fuse the multiply and the add as it always has;
/// over lanes too (shell/backends/simd.hpp).
SHELL_LANES_TEMPLATE
SHELL_FN shell_real shell_path_add(shell_real sum, shell_real value, shell_real t_enter,
                                   shell_real t_exit) {
    return sum + value * (t_exit - t_enter);
}

/// The channel of a region's attribute that counts no length (a label outside the chosen set).
#define SHELL_NO_CHANNEL 0xFFFFFFFFu

/// Per-channel chord lengths (a label's attribute is its channel): the run of consecutive regions
/// of one channel the walk is in, from t_start to t_end. Lengths are added per run, as the run's
/// end minus its start, so every structure over the same labels adds the same differences of the
/// same plane crossings: a Shell's channels equal the 3D-DDA's bit for bit.
typedef struct {
    shell_u32 channel;
    shell_real t_start;
    shell_real t_end;
} shell_channel_run;

SHELL_FN shell_channel_run shell_channel_open(void) {
    shell_channel_run r;
    r.channel = SHELL_NO_CHANNEL;
    r.t_start = 0;
    r.t_end = 0;
    return r;
}

/// Feeds one region to the run; returns 1 where a run of a channel below `channels` ended, which
/// *ended then holds. A zero-length pass through an edge or a corner (which some structures make
/// and others step over) neither ends a run nor starts one.
SHELL_FN int shell_channel_visit(shell_channel_run* run, shell_region_visit v, shell_u32 channels,
                                 shell_channel_run* ended) {
    if (!(v.t_exit > v.t_enter)) return 0;
    if (v.attribute == run->channel) {
        run->t_end = v.t_exit;
        return 0;
    }
    *ended = *run;
    run->channel = v.attribute;
    run->t_start = v.t_enter;
    run->t_end = v.t_exit;
    return ended->channel < channels;
}

/// A path integral's derivatives with respect to its ray, taken in the walk: the integral
/// S = sum of value x (t_exit - t_enter) changes only where a plane crossing t_k moves, by
/// (value before - value after) x dt_k. A crossing of axis a's plane P is at t = (P - o_a) / d_a,
/// so dt/do_a = -1/d_a and dt/dd_a = -t/d_a; per axis the walk sums the steps of value at its
/// crossings (jump) and the steps times t (jump_t), and the caller divides by d_a once. The ray's
/// own ends enter through t_min and t_max. Outside the grid the value is 0, so entering and
/// leaving it are steps too; a boundary between regions of one value adds nothing, so over a
/// Shell a ray pays one term per region. At an edge or a corner (several axes at one t: a kink of
/// S, of measure zero) the step goes to the lowest axis.
typedef struct {
    shell_real sum;       ///< S, in value x ray parameter
    shell_real value;     ///< the last region's value (0 before the first)
    shell_real t;         ///< where that region ends
    shell_u32 axes;       ///< the axes crossed there (before the first region: at the entry)
    shell_u32 started;    ///< whether a region was visited
    shell_real d_t_min;   ///< dS/dt_min
    shell_real d_t_max;   ///< dS/dt_max, once finished
    shell_real jump[3];   ///< per axis: sum of (value before - value after) over its crossings
    shell_real jump_t[3]; ///< and of the same times the crossing's t
} shell_gradient_state;

/// Before the first region: a ray entering through a face of the grid crosses that face's axis
/// there; one that starts inside (at t_min) does not.
SHELL_FN shell_gradient_state shell_gradient_begin(shell_entry e) {
    shell_gradient_state g;
    g.sum = 0;
    g.value = 0;
    g.t = 0;
    g.axes = e.status == SHELL_ENTRY_FACE ? 1u << (shell_u32)(e.face >> 1) : 0u;
    g.started = 0;
    g.d_t_min = 0;
    g.d_t_max = 0;
    for (int a = 0; a < 3; ++a) {
        g.jump[a] = 0;
        g.jump_t[a] = 0;
    }
    return g;
}

/// The step of value from g's last region to `next` at parameter t, where g's axes are crossed.
SHELL_FN void shell_gradient_step(shell_gradient_state* g, shell_real next, shell_real t) {
    shell_real step = g->value - next;
    if (g->axes == 0u) {
        if (!g->started) g->d_t_min = -next;
        return;
    }
    int a = (g->axes & 1u) ? 0 : ((g->axes & 2u) ? 1 : 2);
    g->jump[a] += step;
    g->jump_t[a] += step * t;
}

/// Feeds one region, whose attribute decodes to `value`. A zero-length pass through an edge or a
/// corner is left out.
SHELL_FN void shell_gradient_visit(shell_gradient_state* g, shell_real value,
                                   shell_region_visit v) {
    if (!(v.t_exit > v.t_enter)) return;
    shell_gradient_step(g, value, v.t_enter);
    g->sum = shell_path_add(g->sum, value, v.t_enter, v.t_exit);
    g->value = value;
    g->axes = v.exit_axes;
    g->t = v.t_exit;
    g->started = 1u;
}

/// After the last region: the ray leaves the grid (into value 0) or ends at its t_max.
SHELL_FN void shell_gradient_finish(shell_gradient_state* g) {
    if (!g->started) return;
    if (g->axes == 0u) {
        g->d_t_max = g->value;
        return;
    }
    shell_gradient_step(g, 0, g->t);
}

/// A first-hit query's state: the ray prepared for the triangle test, the best hit so far, the
/// start of the ray's interval and the triangles already tested.
typedef struct {
    shell_hit_ray ray;
    shell_hit best;
    shell_real t_min;
    shell_mailbox seen;
} shell_hit_state;

/// The state before the first region: no hit, the best t at the ray's t_max.
SHELL_FN shell_hit_state shell_hit_begin(shell_index_ray r, shell_real t_min, shell_real t_max) {
    shell_hit_state h;
    h.ray = shell_hit_setup(r);
    h.best.t = t_max;
    h.best.u = 0;
    h.best.v = 0;
    h.best.triangle = SHELL_NO_TRIANGLE;
    h.t_min = t_min;
    shell_mailbox_clear(&h.seen);
    return h;
}

/// Tests the object list a region's attribute names; returns 0 where the walk stops: at the
/// first hit (any), or once the best hit lies within the regions walked so far (closest).
SHELL_FN int shell_hit_visit(shell_hit_state* h, SHELL_GLOBAL const shell_triangle* triangles,
                             SHELL_GLOBAL const shell_u32* offsets,
                             SHELL_GLOBAL const shell_u32* items, int any, shell_region_visit v) {
    int found = shell_hit_list(&h->ray, triangles, offsets, items, v.attribute, h->t_min, any,
                               &h->seen, &h->best);
    if (any) return !found;
    return !(h->best.triangle != SHELL_NO_TRIANGLE && h->best.t <= v.t_exit);
}

#endif
