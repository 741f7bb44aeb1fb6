// The device walks of the OpenCL backend: Shell, Kd-rope and 3D-DDA, each in four modes (path
// integrals, per-ray counts, region lists, first hits on a mesh scene's object lists). The per-step arithmetic is the scalar backend's
// (shell/device/*.h, compiled here in float); what this file adds is the loop around it, which
// mirrors walker.hpp, kdrope.hpp and dda.hpp line for line. Rays arrive in index space
// (shell_ray_record); a path integral is scaled to world units at the end. The host prepends
// `#define SHELL_DECODE(bits) ...`, how the attribute policy's 32 bits become the value a path
// integral sums, and `#define SHELL_LAYOUT n`, the Shell unit layout (SHELL_LAYOUT_*). CMake
// embeds this file, its includes inlined, into shell/backends/opencl/walks_source.hpp.
#include "shell/device/dda_step.h"
#include "shell/device/kdrope_step.h"
#include "shell/device/records.h"
#include "shell/device/shell_step.h"
#include "shell/device/triangle_hit.h"

#define SHELL_MODE_INTEGRALS 0
#define SHELL_MODE_COUNTS 1
#define SHELL_MODE_VISITS 2
#define SHELL_MODE_HITS 3

/// What a walk feeds while it runs; its mode is a constant at every call, so the unused parts
/// fold away. A first-hit sink tests each region's object list and stops the walk (mesh.hpp's
/// first_hit_query): at the first hit (any), or once the best hit lies within the regions
/// walked so far (closest).
typedef struct {
    int mode;
    shell_real sum;
    shell_u32 regions, reads, extra_reads, passes;
    shell_u32 visit_at, visit_end;
    __global shell_visit_record* visits;
    __global const shell_triangle* triangles;
    __global const shell_u32* list_offsets;
    __global const shell_u32* list_items;
    int any;
    shell_real t_min;
    shell_hit_ray hit_ray;
    shell_hit best;
} shell_sink;

SHELL_FN shell_sink shell_sink_open(int mode, uint ray, __global const uint* offsets,
                                    __global shell_visit_record* visits) {
    shell_sink s;
    s.mode = mode;
    s.sum = 0;
    s.regions = s.reads = s.extra_reads = s.passes = 0;
    s.visit_at = mode == SHELL_MODE_VISITS ? offsets[ray] : 0;
    s.visit_end = mode == SHELL_MODE_VISITS ? offsets[ray + 1] : 0;
    s.visits = visits;
    s.triangles = 0;
    s.list_offsets = 0;
    s.list_items = 0;
    s.any = 0;
    return s;
}

/// Feeds one region to the sink; returns 0 where the walk stops.
SHELL_FN int shell_sink_visit(shell_sink* s, shell_u32 handle, shell_real t_enter,
                              shell_real t_exit, shell_u32 attribute) {
    if (s->mode == SHELL_MODE_INTEGRALS) {
        shell_u32 bits = attribute;
        s->sum += (shell_real)(SHELL_DECODE(bits)) * (t_exit - t_enter);
    }
    if (s->mode == SHELL_MODE_VISITS && s->visit_at < s->visit_end) {
        shell_visit_record v;
        v.handle = handle;
        v.t_enter = (float)t_enter;
        v.t_exit = (float)t_exit;
        v.attribute = attribute;
        s->visits[s->visit_at++] = v;
    }
    if (s->mode == SHELL_MODE_HITS) {
        int found = shell_hit_list(&s->hit_ray, s->triangles, s->list_offsets, s->list_items,
                                   attribute, s->t_min, s->any, &s->best);
        if (s->any) return !found;
        return !(s->best.triangle != SHELL_NO_TRIANGLE && s->best.t <= t_exit);
    }
    return 1;
}

/// How the ray meets the grid. A direction component whose inverse overflows counts as 0, as on
/// the host; a ray with nothing left raises SHELL_FLAG_DEGENERATE_RAY and is treated as a miss.
typedef struct {
    shell_index_ray ray;
    shell_entry entry;
} shell_device_start;

SHELL_FN shell_real shell_device_axis(shell_real d, shell_real* inv) {
    *inv = shell_inverse(d);
    if (!isfinite(*inv)) *inv = 0;
    return *inv == 0 ? 0 : d;
}

SHELL_FN shell_device_start shell_device_start_walk(shell_ray_record r, int4 dims, shell_sink* s,
                                                    __global uint* flags) {
    shell_device_start st;
    st.ray.ox = r.origin[0];
    st.ray.oy = r.origin[1];
    st.ray.oz = r.origin[2];
    st.ray.dx = shell_device_axis(r.direction[0], &st.ray.ix);
    st.ray.dy = shell_device_axis(r.direction[1], &st.ray.iy);
    st.ray.dz = shell_device_axis(r.direction[2], &st.ray.iz);
    if (st.ray.dx == 0 && st.ray.dy == 0 && st.ray.dz == 0) {
        atomic_or(flags, SHELL_FLAG_DEGENERATE_RAY);
        st.entry.status = SHELL_ENTRY_MISS;
        return st;
    }
    if (s->mode == SHELL_MODE_HITS) {
        s->hit_ray = shell_hit_setup(st.ray);
        s->t_min = r.t_min;
        s->best.t = r.t_max;
    }
    st.entry = shell_enter_grid(st.ray, dims.x, dims.y, dims.z, r.t_min, r.t_max);
    return st;
}

SHELL_FN shell_u32 shell_device_step_bound(int4 dims) {
    return (shell_u32)(dims.x + dims.y + dims.z + 3);
}

/// Shell: walker.hpp's walk, in the layout SHELL_LAYOUT.
SHELL_FN void shell_walk(__global const shell_unit* units, shell_ray_record r, int4 dims,
                         shell_sink* s, __global uint* flags) {
    shell_device_start st = shell_device_start_walk(r, dims, s, flags);
    shell_entry e = st.entry;
    if (e.status == SHELL_ENTRY_MISS) return;
    shell_unit u;
    if (e.status == SHELL_ENTRY_FACE) {
        u = units[shell_entry_offset(e.face, e.x, e.y, e.z, dims.x, dims.y, dims.z)];
        s->reads = 1;
    } else {
        u = shell_locate(SHELL_LAYOUT, units, e.x, e.y, e.z, dims.x, dims.y, dims.z,
                         &s->extra_reads);
    }
    shell_u32 bound = shell_device_step_bound(dims);
    int one_face = SHELL_LAYOUT != SHELL_LAYOUT_PAPER;
    shell_real t = e.t;
    shell_i32 vx = e.x, vy = e.y, vz = e.z;
    int tied = 0;
    for (shell_u32 steps = 1;; ++steps) {
        shell_box b = shell_unit_box(SHELL_LAYOUT, u);
        shell_exit x = shell_exit_through(st.ray, b, vx, vy, vz, one_face);
        shell_real t_out = fmin(fmax(x.t, t), e.t_end);
        if (steps > bound) {
            atomic_or(flags, SHELL_FLAG_STEP_BOUND);
            return;
        }
        if (tied && t_out == t) {
            ++s->passes;
        } else {
            ++s->regions;
            if (!shell_sink_visit(s, u.base, t, t_out, u.attribute)) return;
        }
        if (x.t >= e.t_end) return;
        shell_unit next = units[u.base + shell_next_offset(SHELL_LAYOUT, u, b, x)];
        ++s->reads;
        if (next.base == SHELL_OUTSIDE) return;
        u = next;
        t = t_out;
        vx = x.x;
        vy = x.y;
        vz = x.z;
        tied = one_face && x.ties > 1;
    }
}

/// Kd-rope: kdrope.hpp's walk. A leaf read loads its first 16 bytes (box and attribute) and then
/// only the one rope it leaves by.
SHELL_FN void kdrope_walk(__global const kdrope_node* nodes, __global const kdrope_leaf* leaves,
                          shell_ray_record r, int4 dims, shell_sink* s, __global uint* flags) {
    shell_device_start st = shell_device_start_walk(r, dims, s, flags);
    shell_entry e = st.entry;
    if (e.status == SHELL_ENTRY_MISS) return;
    __global const uint4* heads = (__global const uint4*)leaves;
    shell_u32 bound = shell_device_step_bound(dims);
    shell_i32 vx = e.x, vy = e.y, vz = e.z;
    shell_u32 leaf = kdrope_descend(nodes, 0, vx, vy, vz, &s->extra_reads);
    shell_real t = e.t;
    for (;;) {
        uint4 head = heads[3 * leaf];
        if (++s->reads > 4 * bound) {
            atomic_or(flags, SHELL_FLAG_STEP_BOUND);
            return;
        }
        shell_box b = shell_unpack_box(head.x, head.y);
        if (!shell_box_contains(b, vx, vy, vz)) {
            shell_u32 rope = leaves[leaf].rope[kdrope_face_towards(b, vx, vy, vz)];
            leaf = kdrope_descend(nodes, rope, vx, vy, vz, &s->extra_reads);
            continue;
        }
        shell_exit x = shell_exit_box(st.ray, b, vx, vy, vz);
        shell_real t_out = fmin(fmax(x.t, t), e.t_end);
        if (++s->regions > bound) {
            atomic_or(flags, SHELL_FLAG_STEP_BOUND);
            return;
        }
        if (!shell_sink_visit(s, leaf, t, t_out, head.z)) return;
        if (x.t >= e.t_end) return;
        if (x.x < 0 || x.y < 0 || x.z < 0 || x.x >= dims.x || x.y >= dims.y || x.z >= dims.z)
            return;
        shell_u32 rope = leaves[leaf].rope[kdrope_face_towards(b, x.x, x.y, x.z)];
        vx = x.x;
        vy = x.y;
        vz = x.z;
        t = t_out;
        leaf = kdrope_descend(nodes, rope, vx, vy, vz, &s->extra_reads);
    }
}

/// 3D-DDA: dda.hpp's walk over the grid of encoded voxels.
SHELL_FN void dda_walk(__global const uint* values, shell_ray_record r, int4 dims, shell_sink* s,
                       __global uint* flags) {
    shell_device_start st = shell_device_start_walk(r, dims, s, flags);
    shell_entry e = st.entry;
    if (e.status == SHELL_ENTRY_MISS) return;
    dda_state state = dda_start(st.ray, e.x, e.y, e.z);
    shell_real t = e.t;
    for (;;) {
        shell_u32 index =
            (shell_u32)state.x +
            (shell_u32)dims.x * ((shell_u32)state.y + (shell_u32)dims.y * (shell_u32)state.z);
        shell_u32 value = values[index];
        ++s->reads;
        ++s->regions;
        shell_real t_exit = dda_exit_t(state);
        shell_real t_out = fmin(fmax(t_exit, t), e.t_end);
        if (!shell_sink_visit(s, index, t, t_out, value)) return;
        if (t_exit >= e.t_end) return;
        dda_advance(st.ray, &state);
        if (state.x < 0 || state.y < 0 || state.z < 0 || state.x >= dims.x || state.y >= dims.y ||
            state.z >= dims.z)
            return;
        t = t_out;
    }
}

/// Each structure's buffers as kernel parameters, and their names as a walk's arguments.
#define SHELL_PARAMS_shell __global const shell_unit* units
#define SHELL_ARGS_shell units
#define SHELL_PARAMS_kdrope __global const kdrope_node *nodes, __global const kdrope_leaf *leaves
#define SHELL_ARGS_kdrope nodes, leaves
#define SHELL_PARAMS_dda __global const shell_u32* values
#define SHELL_ARGS_dda values

/// The four entry points of one structure's walk: NAME_integrals, NAME_counts, NAME_visits,
/// NAME_hits.
#define SHELL_WALK_KERNELS(NAME)                                                                   \
    __kernel void NAME##_integrals(SHELL_PARAMS_##NAME, __global const shell_ray_record* rays,     \
                                   uint n, int4 dims, float4 spacing, __global float* integrals,   \
                                   __global uint* flags) {                                         \
        uint i = get_global_id(0);                                                                 \
        if (i >= n) return;                                                                        \
        shell_sink s = shell_sink_open(SHELL_MODE_INTEGRALS, i, 0, 0);                             \
        shell_ray_record r = rays[i];                                                              \
        NAME##_walk(SHELL_ARGS_##NAME, r, dims, &s, flags);                                        \
        float3 world = (float3)(r.direction[0], r.direction[1], r.direction[2]) * spacing.xyz;     \
        integrals[i] = (float)s.sum * length(world);                                               \
    }                                                                                              \
    __kernel void NAME##_counts(SHELL_PARAMS_##NAME, __global const shell_ray_record* rays,        \
                                uint n, int4 dims, float4 spacing,                                 \
                                __global shell_walk_counts* counts, __global uint* flags) {        \
        uint i = get_global_id(0);                                                                 \
        if (i >= n) return;                                                                        \
        shell_sink s = shell_sink_open(SHELL_MODE_COUNTS, i, 0, 0);                                \
        NAME##_walk(SHELL_ARGS_##NAME, rays[i], dims, &s, flags);                                  \
        shell_walk_counts c;                                                                       \
        c.regions = s.regions;                                                                     \
        c.reads = s.reads;                                                                         \
        c.extra_reads = s.extra_reads;                                                             \
        c.passes = s.passes;                                                                       \
        counts[i] = c;                                                                             \
    }                                                                                              \
    __kernel void NAME##_visits(SHELL_PARAMS_##NAME, __global const shell_ray_record* rays,        \
                                uint n, int4 dims, float4 spacing, __global const uint* offsets,   \
                                __global shell_visit_record* visits, __global uint* flags) {       \
        uint i = get_global_id(0);                                                                 \
        if (i >= n) return;                                                                        \
        shell_sink s = shell_sink_open(SHELL_MODE_VISITS, i, offsets, visits);                     \
        NAME##_walk(SHELL_ARGS_##NAME, rays[i], dims, &s, flags);                                  \
    }                                                                                              \
    __kernel void NAME##_hits(SHELL_PARAMS_##NAME, __global const shell_ray_record* rays, uint n,  \
                              int4 dims, float4 spacing, __global const shell_triangle* triangles, \
                              __global const uint* list_offsets, __global const uint* list_items,  \
                              int any, __global shell_hit_record* hits, __global uint* flags) {    \
        uint i = get_global_id(0);                                                                 \
        if (i >= n) return;                                                                        \
        shell_sink s = shell_sink_open(SHELL_MODE_HITS, i, 0, 0);                                  \
        s.triangles = triangles;                                                                   \
        s.list_offsets = list_offsets;                                                             \
        s.list_items = list_items;                                                                 \
        s.any = any;                                                                               \
        s.best.triangle = SHELL_NO_TRIANGLE;                                                       \
        s.best.t = INFINITY;                                                                       \
        s.best.u = s.best.v = 0;                                                                   \
        NAME##_walk(SHELL_ARGS_##NAME, rays[i], dims, &s, flags);                                  \
        shell_hit_record h;                                                                        \
        h.triangle = s.best.triangle;                                                              \
        h.t = h.triangle == SHELL_NO_TRIANGLE ? INFINITY : (float)s.best.t;                        \
        h.u = h.triangle == SHELL_NO_TRIANGLE ? 0.0f : (float)s.best.u;                            \
        h.v = h.triangle == SHELL_NO_TRIANGLE ? 0.0f : (float)s.best.v;                            \
        hits[i] = h;                                                                               \
    }

SHELL_WALK_KERNELS(shell)
SHELL_WALK_KERNELS(kdrope)
SHELL_WALK_KERNELS(dda)

/// Writes the device's sizes and offsets of every shared record, in SHELL_DEVICE_LAYOUT's order.
#define SHELL_PROBE_SIZE(type) out[k++] = (uint)sizeof(type);
#define SHELL_PROBE_FIELD(type, member)                                                            \
    out[k++] = (uint)((__global const char*)&((__global const type*)out)->member -                 \
                      (__global const char*)out);
__kernel void shell_layout_probe(__global uint* out) {
    uint k = 0;
    SHELL_DEVICE_LAYOUT(SHELL_PROBE_SIZE, SHELL_PROBE_FIELD)
}
