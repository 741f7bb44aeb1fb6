/// First hits of a ray on the triangles a region lists, in the C subset of shell_step.h, so that
/// the scalar backend and the OpenCL kernels run the same test.
///
/// The ray-triangle test is the watertight one of Woop, Benthin and Wald (JCGT 2013): vertices
/// are moved into a frame where the ray runs along +z from the origin, and a hit is decided by
/// the signs of three 2-D edge functions. Watertightness needs the two triangles sharing an edge
/// to compute that edge's function as exact negatives of each other. Each edge function is
/// therefore evaluated with its two end points in one canonical order (lexicographic in the
/// sheared frame): the same operations on the same operands whichever triangle asks, so the
/// results are bit-for-bit negatives even where a compiler fuses multiply-adds. A ray through a
/// shared edge or vertex sees a zero there and is accepted by every triangle around it.
///
/// Triangles are stored in the grid's index space (an affine image of world space), so the test
/// runs on the walk's own index-space ray: t and the barycentric coordinates are those of the
/// world-space ray.
#ifndef SHELL_DEVICE_TRIANGLE_HIT_H
#define SHELL_DEVICE_TRIANGLE_HIT_H

#include "shell/device/shell_step.h"

#ifndef __OPENCL_C_VERSION__
using std::fabs;
#endif

/// The triangle id of a miss.
#define SHELL_NO_TRIANGLE 0xFFFFFFFFu

/// One triangle: its three vertices x, y, z in index space.
typedef struct {
    float v[9];
} shell_triangle;

/// A first hit as the devices write it back: the ray parameter, the triangle (SHELL_NO_TRIANGLE
/// for a miss) and the barycentric weights of its second and third vertices.
typedef struct SHELL_ALIGN(16) {
    float t;
    shell_u32 triangle;
    float u;
    float v;
} shell_hit_record;

/// A ray prepared for the test: the axis it runs most along (kz), the two others (kx, ky, in
/// the order that keeps the frame right-handed) and the shear that takes it to +z.
typedef struct {
    shell_real ox, oy, oz;
    shell_real sx, sy, sz;
    shell_i32 kx, ky, kz;
} shell_hit_ray;

/// The best hit found so far: t starts at the ray's t_max.
typedef struct {
    shell_real t, u, v;
    shell_u32 triangle;
} shell_hit;

SHELL_FN shell_real shell_pick(shell_real x, shell_real y, shell_real z, shell_i32 k) {
    return k == 0 ? x : (k == 1 ? y : z);
}

SHELL_FN shell_hit_ray shell_hit_setup(shell_index_ray r) {
    shell_hit_ray h;
    shell_real ax = fabs(r.dx), ay = fabs(r.dy), az = fabs(r.dz);
    h.kz = ax >= ay ? (ax >= az ? 0 : 2) : (ay >= az ? 1 : 2);
    h.kx = (h.kz + 1) % 3;
    h.ky = (h.kx + 1) % 3;
    shell_real dz = shell_pick(r.dx, r.dy, r.dz, h.kz);
    if (dz < 0) {
        shell_i32 swap = h.kx;
        h.kx = h.ky;
        h.ky = swap;
    }
    h.sx = shell_pick(r.dx, r.dy, r.dz, h.kx) / dz;
    h.sy = shell_pick(r.dx, r.dy, r.dz, h.ky) / dz;
    h.sz = 1 / dz;
    h.ox = r.ox;
    h.oy = r.oy;
    h.oz = r.oz;
    return h;
}

/// p.x q.y - p.y q.x, with the end points taken in lexicographic order, negated when swapped.
SHELL_FN shell_real shell_edge(shell_real px, shell_real py, shell_real qx, shell_real qy) {
    if (px < qx || (px == qx && py < qy)) return px * qy - py * qx;
    return -(qx * py - qy * px);
}

/// Tests one triangle; on a hit with t in [t_lo, best->t] that is nearer than the best (or as
/// near, with a smaller id, so that every backend picks the same triangle), records it.
SHELL_FN int shell_hit_triangle(const shell_hit_ray* r, SHELL_GLOBAL const shell_triangle* tri,
                                shell_u32 id, shell_real t_lo, shell_hit* best) {
    shell_real x[3], y[3], z[3];
    for (int i = 0; i < 3; ++i) {
        shell_real px = (shell_real)tri->v[3 * i] - r->ox;
        shell_real py = (shell_real)tri->v[3 * i + 1] - r->oy;
        shell_real pz = (shell_real)tri->v[3 * i + 2] - r->oz;
        shell_real along = shell_pick(px, py, pz, r->kz);
        x[i] = shell_pick(px, py, pz, r->kx) - r->sx * along;
        y[i] = shell_pick(px, py, pz, r->ky) - r->sy * along;
        z[i] = r->sz * along;
    }
    shell_real u = shell_edge(x[2], y[2], x[1], y[1]);
    shell_real v = shell_edge(x[0], y[0], x[2], y[2]);
    shell_real w = shell_edge(x[1], y[1], x[0], y[0]);
    if ((u < 0 || v < 0 || w < 0) && (u > 0 || v > 0 || w > 0)) return 0;
    shell_real det = u + v + w;
    if (det == 0) return 0;
    shell_real t = (u * z[0] + v * z[1] + w * z[2]) / det;
    if (!(t >= t_lo && t <= best->t)) return 0;
    if (t == best->t && id >= best->triangle) return 0;
    best->t = t;
    best->u = v / det;
    best->v = w / det;
    best->triangle = id;
    return 1;
}

/// How many triangle ids a ray remembers (a power of two). The voxeliser lists a triangle in
/// every voxel it overlaps, so a ray crossing a run of surface voxels meets the same triangles
/// in list after list; testing one again cannot change the best hit (the test is deterministic,
/// t_lo is fixed per ray and the best t only shrinks), so the mailbox skips it.
#define SHELL_MAILBOX_SIZE 16u

/// The ids a ray has tested, direct-mapped on the id's low bits: one compare per list entry, and
/// the triangles of a mesh region, numbered near each other, fall into different slots. A
/// colliding id evicts the older one, which is then at worst tested again.
typedef struct {
    shell_u32 ids[SHELL_MAILBOX_SIZE];
    shell_u32 tests; ///< triangle tests made (the benchmarks' counter)
} shell_mailbox;

SHELL_FN void shell_mailbox_clear(shell_mailbox* m) {
    for (shell_u32 i = 0; i < SHELL_MAILBOX_SIZE; ++i) m->ids[i] = SHELL_NO_TRIANGLE;
    m->tests = 0;
}

/// Tests every triangle of object list `list` (items[offsets[list]] .. items[offsets[list+1]])
/// that the mailbox has not seen; an any-hit test stops at the first hit. Returns whether one was
/// found.
SHELL_FN int shell_hit_list(const shell_hit_ray* r, SHELL_GLOBAL const shell_triangle* triangles,
                            SHELL_GLOBAL const shell_u32* offsets,
                            SHELL_GLOBAL const shell_u32* items, shell_u32 list, shell_real t_lo,
                            int any, shell_mailbox* seen, shell_hit* best) {
    int found = 0;
    for (shell_u32 k = offsets[list]; k < offsets[list + 1]; ++k) {
        shell_u32 id = items[k];
        shell_u32 slot = id & (SHELL_MAILBOX_SIZE - 1u);
        if (seen->ids[slot] == id) continue;
        seen->ids[slot] = id;
        ++seen->tests;
        found |= shell_hit_triangle(r, triangles + id, id, t_lo, best);
        if (found && any) return 1;
    }
    return found;
}

#endif
