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
#include <cstdint>
#include <vector>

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

/// Per-label chord lengths and their derivatives with respect to the ray, over a structure whose
/// attribute is the channel (shell/labels.hpp; a channel at or above `channels` counts nowhere).
/// Channel c's length is the path integral of c's indicator, so its derivatives are
/// path_gradient's over that indicator: a step of 1 where the ray enters or leaves channel c.
/// A crossing changes two channels at most and only those are stepped, so a region costs the same
/// for any number of channels; over a label Shell a ray pays one term per region it crosses.
struct label_gradient {
    std::uint32_t channels = 0;
    /// Per channel: its sum, jumps and end derivatives. Their value, axes and started are set
    /// from the walk's own just before each step.
    std::vector<shell_gradient_state> states;
    shell_gradient_state walk{}; ///< the walk's last exit axes, where it ended, and started
    std::uint32_t last = 0;      ///< the last region's channel (`channels`: none)

    explicit label_gradient(std::uint32_t channel_count)
        : channels(channel_count), last(channel_count) {
        shell_entry none{};
        none.status = SHELL_ENTRY_MISS;
        states.assign(channel_count, shell_gradient_begin(none));
    }

    void enter(const shell_entry& e) { walk = shell_gradient_begin(e); }
    bool visit(const region_visit& v) {
        if (!(v.t_exit > v.t_enter)) return true; // a zero-length pass, as path_gradient skips it
        const std::uint32_t c = v.attribute < channels ? v.attribute : channels;
        if (c != last) {
            step(last, 0, v.t_enter);
            step(c, 1, v.t_enter);
        }
        if (c < channels)
            states[c].sum = shell_path_add(states[c].sum, shell_real(1), v.t_enter, v.t_exit);
        walk.axes = v.exit_axes;
        walk.t = v.t_exit;
        walk.started = 1u;
        last = c;
        return true;
    }
    /// Per channel, its length in world units and the length's derivatives.
    template <class T>
    std::vector<ray_gradient> result(const basic_ray<T>& r) const {
        label_gradient finished = *this;
        finished.finish();
        std::vector<ray_gradient> out;
        out.reserve(channels);
        for (const shell_gradient_state& g : finished.states) out.push_back(gradient_of(g, r));
        return out;
    }

  private:
    /// Channel k's indicator steps to `next` at t, across the walk's last exit axes.
    void step(std::uint32_t k, shell_real next, shell_real t) {
        if (k >= channels) return;
        shell_gradient_state& g = states[k];
        g.value = 1 - next;
        g.axes = walk.axes;
        g.started = walk.started;
        shell_gradient_step(&g, next, t);
    }
    /// After the last region: the ray leaves the grid out of its channel, or ends at t_max in it.
    void finish() {
        if (!walk.started || last >= channels) return;
        if (walk.axes == 0u)
            states[last].d_t_max = 1;
        else
            step(last, 0, walk.t);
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
