/// Derivatives of the path integral, taken in the walk: with respect to the ray (its origin,
/// direction and ends, from which a pose's or a detector's follow by the chain rule) and with
/// respect to the volume (the matched adjoint: the back projection of one weight per ray).
///
/// The exact line integral is continuous in the ray and smooth except where the ray meets an
/// edge or a corner of a region, or a face edge-on (a set of rays of measure zero). Elsewhere its
/// derivative with respect to the ray is a sum over the plane crossings the walk makes (device/
/// queries.h's shell_gradient_state), one term per change of value: over a Shell one per region.
/// Over a lossy structure (a tolerance) these are the derivatives of the approximated volume's
/// integral.
#pragma once

#include "shell/attributes.hpp"
#include "shell/device/records.h"
#include "shell/ray.hpp"
#include "shell/walker.hpp"

#include <array>
#include <atomic>

namespace shell {

/// A ray's path integral in world units and its derivatives with respect to the ray's origin,
/// direction (both in world units) and parameter bounds.
struct ray_gradient {
    double value = 0.0;
    std::array<double, 3> d_origin{0.0, 0.0, 0.0};
    std::array<double, 3> d_direction{0.0, 0.0, 0.0};
    double d_t_min = 0.0;
    double d_t_max = 0.0;
};

/// The derivatives of a ray's integral from its walk's finished gradient state (the walk may have
/// run on a device, in index space: t is the same parameter there). I = |d| S; a crossing of axis
/// a's plane moves by -1/d_a with o_a and by -t/d_a with d_a, and |d| moves with d as d/|d|.
template <class T>
ray_gradient gradient_of(const shell_gradient_state& g, const basic_ray<T>& r) {
    const double length = world_length(r);
    ray_gradient out;
    out.value = double(g.sum) * length;
    for (int a = 0; a < 3; ++a) {
        const double d = double(r.direction[a]);
        // An axis with no crossing (among them one the ray runs along) adds nothing.
        out.d_origin[a] = g.jump[a] == 0 ? 0.0 : -length * double(g.jump[a]) / d;
        out.d_direction[a] = (g.jump_t[a] == 0 ? 0.0 : -length * double(g.jump_t[a]) / d) +
                             double(g.sum) * d / length;
    }
    out.d_t_min = length * double(g.d_t_min);
    out.d_t_max = length * double(g.d_t_max);
    return out;
}

/// A device's gradient record (device/records.h) as the finished state it was written from.
inline shell_gradient_state gradient_state_of(const shell_gradient_record& r) {
    shell_gradient_state g{};
    g.sum = r.sum;
    for (int a = 0; a < 3; ++a) {
        g.jump[a] = r.jump[a];
        g.jump_t[a] = r.jump_t[a];
    }
    g.d_t_min = r.d_t_min;
    g.d_t_max = r.d_t_max;
    return g;
}

/// The walk query for ray_gradient: the path integral, and per axis the steps of value at the
/// planes it crosses.
template <attribute A = density>
struct path_gradient {
    shell_gradient_state state{};

    void enter(const shell_entry& e) { state = shell_gradient_begin(e); }
    bool visit(const region_visit& v) {
        shell_gradient_visit(&state, shell_real(A::decode(v.attribute)), v);
        return true;
    }
    template <class T>
    ray_gradient result(const basic_ray<T>& r) const {
        shell_gradient_state g = state;
        shell_gradient_finish(&g);
        return gradient_of(g, r);
    }
};

/// The matched adjoint's walk query over the 3D-DDA (whose handles are voxels): adds weight x
/// the ray's length in each voxel into `out` (x fastest), by atomic adds, so that rays on every
/// core may share one volume.
struct back_projection {
    double* out = nullptr;
    double weight = 0.0; ///< per unit of the ray parameter: the ray's weight x |d|

    bool visit(const region_visit& v) {
        if (v.t_exit > v.t_enter)
            std::atomic_ref<double>(out[v.base])
                .fetch_add(weight * (v.t_exit - v.t_enter), std::memory_order_relaxed);
        return true;
    }
    template <class T>
    int result(const basic_ray<T>&) const {
        return 0;
    }
};

} // namespace shell
