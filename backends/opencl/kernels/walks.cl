// The device walks of the OpenCL backend: Shell, Kd-rope and 3D-DDA, each in six modes (path
// integrals, per-ray counts, region lists, first hits on a mesh scene's object lists, per-label
// chord lengths, path integrals with their derivatives with respect to the ray), and the 3D-DDA's
// back projection (the adjoint of its path integrals). The walks
// themselves are shell/device/walks.h, the scalar backend's, compiled here in float; what this
// file adds is the sink the walks feed (the query visit steps of shell/device/queries.h) and the
// kernels around them. Rays arrive in index space (shell_ray_record); a path integral is scaled
// to world units at the end. The host prepends `#define SHELL_DECODE(bits) ...`, how the
// attribute policy's 32 bits become the value a path integral sums, and `#define
// SHELL_WALK_LAYOUT paper` (or faces, compressed, narrow), the Shell unit layout the program
// walks. CMake embeds this file, its includes inlined, into shell/backends/opencl/walks_source.hpp.
#include "shell/device/queries.h"
#include "shell/device/records.h"
#include "shell/device/shell_step.h"

#define SHELL_MODE_INTEGRALS 0
#define SHELL_MODE_COUNTS 1
#define SHELL_MODE_VISITS 2
#define SHELL_MODE_HITS 3
#define SHELL_MODE_CHANNELS 4
#define SHELL_MODE_GRADIENTS 5
#define SHELL_MODE_BACK_PROJECT 6
#define SHELL_MODE_LABEL_INTEGRALS 7

/// What a walk feeds while it runs; its mode is a constant at every call, so the unused parts
/// fold away.
typedef struct {
    int mode;
    shell_real sum;
    shell_u32 visit_at, visit_end;
    __global shell_visit_record* visits;
    __global const shell_triangle* triangles;
    __global const shell_u32* list_offsets;
    __global const shell_u32* list_items;
    int any;
    shell_hit_state hit;
    shell_channel_run run;
    shell_u32 channels;
    __global float* lengths; ///< this ray's channels
    shell_real scale;        ///< from the ray's parameter to world units
    shell_gradient_state gradient;
    __global volatile uint* volume; ///< the back projection's float voxels, added to atomically
    shell_real weight;              ///< the ray's weight x its world length per unit of t
    __global const shell_u32* voxel_channels; ///< line integrals by label: each voxel's channel
    shell_real run_sum; ///< line integrals by label: the sum over the run of run.channel
} shell_sink;
typedef shell_sink shell_sink_t;

SHELL_FN shell_sink shell_sink_open(int mode, uint ray, __global const uint* offsets,
                                    __global shell_visit_record* visits) {
    shell_sink s;
    s.mode = mode;
    s.sum = 0;
    s.visit_at = mode == SHELL_MODE_VISITS ? offsets[ray] : 0;
    s.visit_end = mode == SHELL_MODE_VISITS ? offsets[ray + 1] : 0;
    s.visits = visits;
    s.triangles = 0;
    s.list_offsets = 0;
    s.list_items = 0;
    s.any = 0;
    s.run = shell_channel_open();
    s.channels = 0;
    s.lengths = 0;
    s.scale = 0;
    s.volume = 0;
    s.weight = 0;
    s.voxel_channels = 0;
    s.run_sum = 0;
    return s;
}

/// *p += x on a float held as its bits. OpenCL 1.2 has no float atomics: NVIDIA's compiler
/// (which defines cl_nv_pragma_unroll) takes the PTX reduction inline, one fire-and-forget
/// operation; elsewhere a compare-and-swap loop, whose retries are few since rays that share a
/// voxel at one time are few (they diverge from a source).
SHELL_FN void shell_atomic_add_float(__global volatile uint* p, float x) {
#ifdef cl_nv_pragma_unroll
    asm volatile("red.global.add.f32 [%0], %1;" ::"l"(p), "f"(x) : "memory");
#else
    uint seen = *p, old;
    for (;;) {
        old = atomic_cmpxchg(p, seen, as_uint(as_float(seen) + x));
        if (old == seen) return;
        seen = old;
    }
#endif
}

/// A run of one channel ended: its length goes to the ray's channel.
SHELL_FN void shell_sink_add_run(shell_sink* s, shell_channel_run r) {
    s->lengths[r.channel] += (float)((r.t_end - r.t_start) * s->scale);
}

/// Line integrals by label: the run of one channel ended, its sum goes to the ray's channel (a
/// run of no chosen channel adds nothing).
SHELL_FN void shell_sink_add_label_run(shell_sink* s) {
    if (s->run.channel < s->channels)
        s->lengths[s->run.channel] += (float)(s->run_sum * s->scale);
}

/// Feeds one region to the sink; returns 0 where the walk stops.
SHELL_FN int shell_sink_visit(shell_sink* s, shell_region_visit v) {
    if (s->mode == SHELL_MODE_INTEGRALS) {
        shell_u32 bits = v.attribute;
        s->sum = shell_path_add(s->sum, (shell_real)(SHELL_DECODE(bits)), v.t_enter, v.t_exit);
    }
    if (s->mode == SHELL_MODE_VISITS && s->visit_at < s->visit_end) {
        shell_visit_record r;
        r.handle = v.base;
        r.t_enter = (float)v.t_enter;
        r.t_exit = (float)v.t_exit;
        r.attribute = v.attribute;
        s->visits[s->visit_at++] = r;
    }
    if (s->mode == SHELL_MODE_CHANNELS) {
        shell_channel_run ended;
        if (shell_channel_visit(&s->run, v, s->channels, &ended)) shell_sink_add_run(s, ended);
    }
    if (s->mode == SHELL_MODE_GRADIENTS) {
        shell_u32 bits = v.attribute;
        shell_gradient_visit(&s->gradient, (shell_real)(SHELL_DECODE(bits)), v);
    }
    if (s->mode == SHELL_MODE_LABEL_INTEGRALS) {
        // Over the 3D-DDA, whose visits name their voxel (shell::voxel_label_integral).
        shell_u32 channel = s->voxel_channels[v.base];
        shell_u32 bits = v.attribute;
        shell_real part =
            shell_path_add((shell_real)0, (shell_real)(SHELL_DECODE(bits)), v.t_enter, v.t_exit);
        if (channel != s->run.channel) {
            shell_sink_add_label_run(s);
            s->run.channel = channel;
            s->run_sum = 0;
        }
        s->run_sum += part;
    }
    if (s->mode == SHELL_MODE_BACK_PROJECT && v.t_exit > v.t_enter)
        shell_atomic_add_float(s->volume + v.base, (float)(s->weight * (v.t_exit - v.t_enter)));
    if (s->mode == SHELL_MODE_HITS)
        return shell_hit_visit(&s->hit, s->triangles, s->list_offsets, s->list_items, s->any, v);
    return 1;
}

#include "shell/device/walks.h"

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
    } else {
        if (s->mode == SHELL_MODE_HITS) s->hit = shell_hit_begin(st.ray, r.t_min, r.t_max);
        st.entry = shell_enter_grid(st.ray, dims.x, dims.y, dims.z, r.t_min, r.t_max);
    }
    if (s->mode == SHELL_MODE_GRADIENTS) s->gradient = shell_gradient_begin(st.entry);
    return st;
}

/// The factor from a ray's parameter to world units: |direction| once the index-space direction
/// is scaled back by the grid's spacing.
SHELL_FN float shell_world_length(shell_ray_record r, float4 spacing) {
    return length((float3)(r.direction[0], r.direction[1], r.direction[2]) * spacing.xyz);
}

/// Each structure's two buffers as kernel parameters (Shell and the DDA have one: the second is
/// a placeholder, so that every kernel's arguments stand where opencl::kernel_arg says), and
/// their names as a walk's arguments.
#define SHELL_PARAMS_shell __global const shell_unit *units, __global const uint *unused
#define SHELL_ARGS_shell units
#define SHELL_PARAMS_kdrope __global const kdrope_node *nodes, __global const kdrope_leaf *leaves
#define SHELL_ARGS_kdrope nodes, leaves
#define SHELL_PARAMS_dda __global const shell_u32 *values, __global const uint *unused
#define SHELL_ARGS_dda values

/// Walks one ray: its start, the structure's walk, the flags it raised.
#define SHELL_RUN_WALK(NAME, record, s, c)                                                         \
    {                                                                                              \
        shell_device_start st = shell_device_start_walk(record, dims, s, flags);                   \
        shell_u32 raised =                                                                         \
            NAME##_walk(SHELL_ARGS_##NAME, st.ray, st.entry, dims.x, dims.y, dims.z, s, c);        \
        if (raised) atomic_or(flags, raised);                                                      \
    }

/// The six entry points of one structure's walk: NAME_integrals, NAME_counts, NAME_visits,
/// NAME_hits, NAME_channels, NAME_gradients. Their parameters stand at the positions and carry the
/// names of opencl::kernel_arg (shell/backends/opencl/device_traits.hpp), by which the host binds
/// them and checks each program it builds: the structure's two buffers, the rays, their count,
/// the grid's size and spacing, the flag word, the output, then the inputs of the mode.
#define SHELL_WALK_PREFIX(NAME)                                                                    \
    SHELL_PARAMS_##NAME, __global const shell_ray_record *rays, uint n, int4 dims, float4 spacing, \
        __global uint *flags
#define SHELL_WALK_KERNELS(NAME)                                                                   \
    __kernel void NAME##_integrals(SHELL_WALK_PREFIX(NAME), __global float* output) {              \
        uint i = get_global_id(0);                                                                 \
        if (i >= n) return;                                                                        \
        shell_sink s = shell_sink_open(SHELL_MODE_INTEGRALS, i, 0, 0);                             \
        shell_walk_counts c = {0, 0, 0, 0};                                                        \
        shell_ray_record r = rays[i];                                                              \
        SHELL_RUN_WALK(NAME, r, &s, &c)                                                            \
        output[i] = (float)s.sum * shell_world_length(r, spacing);                                 \
    }                                                                                              \
    __kernel void NAME##_counts(SHELL_WALK_PREFIX(NAME), __global shell_walk_counts* output) {     \
        uint i = get_global_id(0);                                                                 \
        if (i >= n) return;                                                                        \
        shell_sink s = shell_sink_open(SHELL_MODE_COUNTS, i, 0, 0);                                \
        shell_walk_counts c = {0, 0, 0, 0};                                                        \
        SHELL_RUN_WALK(NAME, rays[i], &s, &c)                                                      \
        output[i] = c;                                                                             \
    }                                                                                              \
    __kernel void NAME##_visits(SHELL_WALK_PREFIX(NAME), __global shell_visit_record* output,      \
                                __global const uint* offsets) {                                    \
        uint i = get_global_id(0);                                                                 \
        if (i >= n) return;                                                                        \
        shell_sink s = shell_sink_open(SHELL_MODE_VISITS, i, offsets, output);                     \
        shell_walk_counts c = {0, 0, 0, 0};                                                        \
        SHELL_RUN_WALK(NAME, rays[i], &s, &c)                                                      \
    }                                                                                              \
    __kernel void NAME##_hits(SHELL_WALK_PREFIX(NAME), __global shell_hit_record* output,          \
                              __global const shell_triangle* triangles,                            \
                              __global const uint* list_offsets, __global const uint* list_items,  \
                              int any_hit) {                                                       \
        uint i = get_global_id(0);                                                                 \
        if (i >= n) return;                                                                        \
        shell_sink s = shell_sink_open(SHELL_MODE_HITS, i, 0, 0);                                  \
        s.triangles = triangles;                                                                   \
        s.list_offsets = list_offsets;                                                             \
        s.list_items = list_items;                                                                 \
        s.any = any_hit;                                                                           \
        s.hit.best.triangle = SHELL_NO_TRIANGLE;                                                   \
        s.hit.best.t = INFINITY;                                                                   \
        s.hit.best.u = s.hit.best.v = 0;                                                           \
        shell_walk_counts c = {0, 0, 0, 0};                                                        \
        SHELL_RUN_WALK(NAME, rays[i], &s, &c)                                                      \
        shell_hit_record h;                                                                        \
        h.triangle = s.hit.best.triangle;                                                          \
        h.t = h.triangle == SHELL_NO_TRIANGLE ? INFINITY : (float)s.hit.best.t;                    \
        h.u = h.triangle == SHELL_NO_TRIANGLE ? 0.0f : (float)s.hit.best.u;                        \
        h.v = h.triangle == SHELL_NO_TRIANGLE ? 0.0f : (float)s.hit.best.v;                        \
        output[i] = h;                                                                             \
    }                                                                                              \
    __kernel void NAME##_channels(SHELL_WALK_PREFIX(NAME), __global float* output,                 \
                                  uint channels) {                                                 \
        uint i = get_global_id(0);                                                                 \
        if (i >= n) return;                                                                        \
        shell_sink s = shell_sink_open(SHELL_MODE_CHANNELS, i, 0, 0);                              \
        s.channels = channels;                                                                     \
        s.lengths = output + (size_t)i * channels;                                                 \
        for (uint k = 0; k < channels; ++k) s.lengths[k] = 0.0f;                                   \
        shell_ray_record r = rays[i];                                                              \
        s.scale = shell_world_length(r, spacing);                                                  \
        shell_walk_counts c = {0, 0, 0, 0};                                                        \
        SHELL_RUN_WALK(NAME, r, &s, &c)                                                            \
        if (s.run.channel < channels) shell_sink_add_run(&s, s.run);                               \
    }                                                                                              \
    __kernel void NAME##_gradients(SHELL_WALK_PREFIX(NAME),                                        \
                                   __global shell_gradient_record* output) {                       \
        uint i = get_global_id(0);                                                                 \
        if (i >= n) return;                                                                        \
        shell_sink s = shell_sink_open(SHELL_MODE_GRADIENTS, i, 0, 0);                             \
        shell_walk_counts c = {0, 0, 0, 0};                                                        \
        SHELL_RUN_WALK(NAME, rays[i], &s, &c)                                                      \
        shell_gradient_finish(&s.gradient);                                                        \
        shell_gradient_record g;                                                                   \
        g.sum = (float)s.gradient.sum;                                                             \
        for (int a = 0; a < 3; ++a) {                                                              \
            g.jump[a] = (float)s.gradient.jump[a];                                                 \
            g.jump_t[a] = (float)s.gradient.jump_t[a];                                             \
        }                                                                                          \
        g.d_t_min = (float)s.gradient.d_t_min;                                                     \
        g.d_t_max = (float)s.gradient.d_t_max;                                                     \
        output[i] = g;                                                                             \
    }

SHELL_WALK_KERNELS(shell)
SHELL_WALK_KERNELS(kdrope)
SHELL_WALK_KERNELS(dda)

/// The adjoint of dda_integrals: adds weights[i] x ray i's world length in each voxel into the
/// float voxels of `output` (x fastest; the DDA's handles are voxels), which the host zeroes.
__kernel void dda_back_project(SHELL_WALK_PREFIX(dda), __global volatile uint* output,
                               __global const float* weights) {
    uint i = get_global_id(0);
    if (i >= n) return;
    shell_sink s = shell_sink_open(SHELL_MODE_BACK_PROJECT, i, 0, 0);
    shell_ray_record r = rays[i];
    s.volume = output;
    s.weight = weights[i] * shell_world_length(r, spacing);
    shell_walk_counts c = {0, 0, 0, 0};
    SHELL_RUN_WALK(dda, r, &s, &c)
}

/// Line integrals by label over the 3D-DDA's voxels (shell::voxel_label_integral): `channels`
/// per ray into `output`, ray-major, each voxel's channel read from `voxel_channels`.
__kernel void dda_label_integrals(SHELL_WALK_PREFIX(dda), __global float* output, uint channels,
                                  __global const uint* voxel_channels) {
    uint i = get_global_id(0);
    if (i >= n) return;
    shell_sink s = shell_sink_open(SHELL_MODE_LABEL_INTEGRALS, i, 0, 0);
    s.channels = channels;
    s.voxel_channels = voxel_channels;
    s.lengths = output + (size_t)i * channels;
    for (uint k = 0; k < channels; ++k) s.lengths[k] = 0.0f;
    shell_ray_record r = rays[i];
    s.scale = shell_world_length(r, spacing);
    shell_walk_counts c = {0, 0, 0, 0};
    SHELL_RUN_WALK(dda, r, &s, &c)
    shell_sink_add_label_run(&s);
}

/// Writes the device's sizes and offsets of every shared record, in SHELL_DEVICE_LAYOUT's order.
#define SHELL_PROBE_SIZE(type) out[k++] = (uint)sizeof(type);
#define SHELL_PROBE_FIELD(type, member)                                                            \
    out[k++] = (uint)((__global const char*)&((__global const type*)out)->member -                 \
                      (__global const char*)out);
__kernel void shell_layout_probe(__global uint* out) {
    uint k = 0;
    SHELL_DEVICE_LAYOUT(SHELL_PROBE_SIZE, SHELL_PROBE_FIELD)
}
