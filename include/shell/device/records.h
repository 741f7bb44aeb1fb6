/// The records that cross between host and device, in the same C subset as shell_step.h: a ray as
/// the host stores it, and what a device walk writes back. SHELL_DEVICE_LAYOUT lists every size
/// and offset the two sides must agree on, once: the host expands it with sizeof/offsetof, a probe
/// kernel with the device's own layout, and the OpenCL backend compares the two before it runs
/// anything.
#ifndef SHELL_DEVICE_RECORDS_H
#define SHELL_DEVICE_RECORDS_H

#include "shell/device/kdrope_step.h"
#include "shell/device/shell_step.h"
#include "shell/device/triangle_hit.h"

/// A ray as a device walks it: origin and direction in the grid's index space, t in the ray's own
/// parameter. The host computes it in double, so a ray on an integer lattice plane, or with a
/// direction of whole voxels, stays exactly so in float.
typedef struct SHELL_ALIGN(16) {
    float origin[3];
    float direction[3];
    float t_min;
    float t_max;
} shell_ray_record;

/// What a counting walk writes per ray. `reads` are the structure's per-region records (Shell
/// units, Kd-rope leaves, DDA voxels), of which `passes` led to a zero-length pass through an
/// edge (Shell's faces layouts); `extra_reads` the rest (Shell point location, Kd-rope nodes).
typedef struct SHELL_ALIGN(16) {
    shell_u32 regions;
    shell_u32 reads;
    shell_u32 extra_reads;
    shell_u32 passes;
} shell_walk_counts;

/// One region a listing walk visited: the walk's handle for it and its interval.
typedef struct SHELL_ALIGN(16) {
    shell_u32 handle;
    float t_enter;
    float t_exit;
    shell_u32 attribute;
} shell_visit_record;

/// What a gradient walk writes per ray: its shell_gradient_state once finished (queries.h), from
/// which the host takes the derivatives with respect to the world ray (shell/gradients.hpp).
typedef struct SHELL_ALIGN(16) {
    float sum;
    float jump[3];
    float jump_t[3];
    float d_t_min;
    float d_t_max;
} shell_gradient_record;

/// Bits of the flag word a device walk raises: a walk that exceeded its step bound (a bug), a ray
/// whose direction vanishes at the device's precision (the host refuses those first).
#define SHELL_FLAG_STEP_BOUND 1u
#define SHELL_FLAG_DEGENERATE_RAY 2u

/// SIZE(type) and FIELD(type, member) for every record above and every structure record.
#define SHELL_DEVICE_LAYOUT(SIZE, FIELD)                                                           \
    SIZE(shell_unit)                                                                               \
    FIELD(shell_unit, lo)                                                                          \
    FIELD(shell_unit, hi)                                                                          \
    FIELD(shell_unit, base)                                                                        \
    FIELD(shell_unit, attribute)                                                                   \
    SIZE(kdrope_node)                                                                              \
    FIELD(kdrope_node, meta)                                                                       \
    FIELD(kdrope_node, left)                                                                       \
    SIZE(kdrope_leaf)                                                                              \
    FIELD(kdrope_leaf, lo)                                                                         \
    FIELD(kdrope_leaf, hi)                                                                         \
    FIELD(kdrope_leaf, attribute)                                                                  \
    FIELD(kdrope_leaf, rope)                                                                       \
    FIELD(kdrope_leaf, padding)                                                                    \
    SIZE(shell_ray_record)                                                                         \
    FIELD(shell_ray_record, origin)                                                                \
    FIELD(shell_ray_record, direction)                                                             \
    FIELD(shell_ray_record, t_min)                                                                 \
    FIELD(shell_ray_record, t_max)                                                                 \
    SIZE(shell_walk_counts)                                                                        \
    FIELD(shell_walk_counts, regions)                                                              \
    FIELD(shell_walk_counts, reads)                                                                \
    FIELD(shell_walk_counts, extra_reads)                                                          \
    FIELD(shell_walk_counts, passes)                                                               \
    SIZE(shell_visit_record)                                                                       \
    FIELD(shell_visit_record, handle)                                                              \
    FIELD(shell_visit_record, t_enter)                                                             \
    FIELD(shell_visit_record, t_exit)                                                              \
    FIELD(shell_visit_record, attribute)                                                           \
    SIZE(shell_gradient_record)                                                                    \
    FIELD(shell_gradient_record, sum)                                                              \
    FIELD(shell_gradient_record, jump)                                                             \
    FIELD(shell_gradient_record, jump_t)                                                           \
    FIELD(shell_gradient_record, d_t_min)                                                          \
    FIELD(shell_gradient_record, d_t_max)                                                          \
    SIZE(shell_triangle)                                                                           \
    FIELD(shell_triangle, v)                                                                       \
    SIZE(shell_hit_record)                                                                         \
    FIELD(shell_hit_record, t)                                                                     \
    FIELD(shell_hit_record, triangle)                                                              \
    FIELD(shell_hit_record, u)                                                                     \
    FIELD(shell_hit_record, v)

#endif
