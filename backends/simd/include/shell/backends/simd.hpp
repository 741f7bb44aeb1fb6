/// The SIMD backend: float walks over packets of rays (8 lanes on AVX2, 16 on AVX-512), packets
/// handed out to every CPU core in chunks (shell/parallel.hpp).
///
///     auto cpu = shell::simd::resident(structure);   // xsimd::default_arch: what the TU targets
///     std::vector<float> drr = cpu.path_integrals(rays);
///
/// Each ray is taken to index space in double and rounded once to float (float_record), as the
/// OpenCL kernels take it. The 3D-DDA's path integrals and walk counts walk a whole packet at
/// once: the per-axis step is shell/device/dda_step.h's dda_axis_advance, the same text the scalar
/// walk and the OpenCL kernels run, instantiated with xsimd batches; a lane that has left the grid
/// is masked until the packet's last lane is done. Everything else (Shell in every layout, the
/// Kd-rope, region lists, first hits) walks each ray with the shared scalar walk, in double, over
/// the same float record, so that every query agrees with the float conformance tolerances.
///
/// The header is a template over the xsimd architecture; a program built for a baseline ISA picks
/// a wider one at run time by instantiating resident<S, xsimd::avx2> (or avx512bw) in a
/// translation unit compiled for it (tools/shellrt/simd_dispatch.hpp does).
#pragma once

#include "shell/backend.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/mesh.hpp"
#include "shell/parallel.hpp"
#include "shell/queries.hpp"
#include "shell/ray.hpp"
#include "shell/walker.hpp"

#include <xsimd/xsimd.hpp>

#include <algorithm>
#include <cstdint>
#include <memory>
#include <span>
#include <type_traits>
#include <vector>

namespace shell::simd {

/// How a packet walk turns an attribute's 32 bits (as a float batch's bits) into the value a path
/// integral sums. Specialise it for your own attribute policy; without one, the policy's path
/// integrals walk ray by ray.
template <attribute A>
struct lane_attribute {
    static constexpr bool decodes = false;
};
template <>
struct lane_attribute<density> {
    static constexpr bool decodes = true;
    template <class Arch>
    static xsimd::batch<float, Arch> decode(xsimd::batch<float, Arch> bits) {
        return bits;
    }
};
template <>
struct lane_attribute<label> {
    static constexpr bool decodes = true;
    template <class Arch>
    static xsimd::batch<float, Arch> decode(xsimd::batch<float, Arch> bits) {
        return xsimd::batch_cast<float>(
            xsimd::bitwise_cast<xsimd::batch<std::int32_t, Arch>>(bits));
    }
};

/// A ray's walk start from its float record, in double: the scalar walk of the same ray a float
/// walk takes. A direction component whose float inverse overflows counts as 0, as on a device.
inline walk_start start_of(const grid& g, const shell_ray_record& rec) {
    shell_real o[3], d[3], inv[3];
    for (int a = 0; a < 3; ++a) {
        o[a] = rec.origin[a];
        d[a] = std::isfinite(1.0f / rec.direction[a]) ? shell_real(rec.direction[a]) : 0;
        inv[a] = shell_inverse(d[a]);
    }
    const shell_index_ray ir{o[0], o[1], o[2], d[0], d[1], d[2], inv[0], inv[1], inv[2]};
    return {ir, shell_enter_grid(ir, g.dims[0], g.dims[1], g.dims[2], rec.t_min, rec.t_max)};
}

/// Walks ray r (float record rec) through s with the scalar walk, feeding q.
template <class Structure, walk_query Q>
shell_walk_counts walk_record(const Structure& s, const ray& r, const shell_ray_record& rec, Q& q) {
    const walk_start start = start_of(s.grid, rec);
    if constexpr (requires { q.begin(start.ray, r); }) q.begin(start.ray, r);
    return count_walk(s, start, q);
}

/// Packets of this many rays share a chunk of the work queue: enough per hand-out that the
/// atomic counter costs nothing, few enough that two cores end together on a DRR.
inline constexpr std::size_t packets_per_chunk = 4;

/// What a packet walk writes per ray: the path integral (in the ray's parameter) or the counts.
struct packet_out {
    float* sums = nullptr;
    shell_walk_counts* counts = nullptr;
};

/// Walks rays [first, first + lanes) of `records` through a DDA grid as one packet.
template <class Arch, attribute A>
void dda_packet(const dda_structure<A>& s, const shell_ray_record* records, std::size_t first,
                std::size_t count, packet_out out) {
    using real = xsimd::batch<float, Arch>;
    using index = xsimd::batch<std::int32_t, Arch>;
    constexpr std::size_t lanes = real::size;
    alignas(64) float o[3][lanes], d[3][lanes], inv[3][lanes], v[3][lanes], t0[lanes], t1[lanes],
        live[lanes];
    const index3 n = s.grid.dims;
    for (std::size_t l = 0; l < lanes; ++l) {
        const bool here = l < count;
        const walk_start start = here ? start_of(s.grid, records[first + l]) : walk_start{};
        const shell_entry& e = start.entry;
        const int voxel[3] = {e.x, e.y, e.z};
        for (int a = 0; a < 3; ++a) {
            // As start_of: a component whose float inverse overflows is 0.
            const float oa = here ? records[first + l].origin[a] : 0.0f;
            const float da = here ? records[first + l].direction[a] : 0.0f;
            const float ia = 1.0f / da;
            o[a][l] = oa;
            d[a][l] = std::isfinite(ia) ? da : 0.0f;
            inv[a][l] = std::isfinite(ia) ? ia : 0.0f;
            v[a][l] = float(voxel[a]);
        }
        live[l] = here && e.status != SHELL_ENTRY_MISS ? 1.0f : 0.0f;
        t0[l] = float(e.t);
        t1[l] = float(e.t_end);
    }
    const real ox = real::load_aligned(o[0]), oy = real::load_aligned(o[1]),
               oz = real::load_aligned(o[2]);
    const real dx = real::load_aligned(d[0]), dy = real::load_aligned(d[1]),
               dz = real::load_aligned(d[2]);
    const real ix = real::load_aligned(inv[0]), iy = real::load_aligned(inv[1]),
               iz = real::load_aligned(inv[2]);
    real x = real::load_aligned(v[0]), y = real::load_aligned(v[1]), z = real::load_aligned(v[2]);
    real t = real::load_aligned(t0);
    const real t_end = real::load_aligned(t1);
    auto active = real::load_aligned(live) != real(0.0f);
    real tx = shell_axis_exit(ox, dx, ix, x, x), ty = shell_axis_exit(oy, dy, iy, y, y),
         tz = shell_axis_exit(oz, dz, iz, z, z);
    real sum(0.0f);
    real steps(0.0f); // exact in float up to 2^24
    const real nx = real(float(n[0])), ny = real(float(n[1])), nz = real(float(n[2]));
    // int32 may alias the uint32 values; the lanes take their bits as floats.
    const auto* values = reinterpret_cast<const std::int32_t*>(s.values.data());
    while (xsimd::any(active)) {
        // A finished lane reads voxel 0, whatever its coordinates have become.
        const real zero(0.0f);
        const index voxel =
            xsimd::to_int(xsimd::select(active, x, zero)) +
            index(n[0]) * (xsimd::to_int(xsimd::select(active, y, zero)) +
                           index(n[1]) * xsimd::to_int(xsimd::select(active, z, zero)));
        const real bits = xsimd::bitwise_cast<real>(index::gather(values, voxel));
        const real t_exit = dda_exit_of(tx, ty, tz);
        const real t_out = xsimd::fmin(xsimd::fmax(t_exit, t), t_end);
        sum = xsimd::select(active, shell_path_add(sum, lane_attribute<A>::decode(bits), t, t_out),
                            sum);
        steps = xsimd::select(active, steps + real(1.0f), steps);
        dda_axis_advance(ox, dx, ix, t_exit, &x, &tx);
        dda_axis_advance(oy, dy, iy, t_exit, &y, &ty);
        dda_axis_advance(oz, dz, iz, t_exit, &z, &tz);
        const auto inside = (x >= real(0.0f)) & (y >= real(0.0f)) & (z >= real(0.0f)) & (x < nx) &
                            (y < ny) & (z < nz);
        active = active & (t_exit < t_end) & inside;
        t = t_out;
    }
    alignas(64) float sums[lanes];
    alignas(64) float counted[lanes];
    sum.store_aligned(sums);
    steps.store_aligned(counted);
    for (std::size_t l = 0; l < count; ++l) {
        if (out.sums) out.sums[first + l] = sums[l];
        if (out.counts) {
            const auto c = std::uint32_t(counted[l]);
            out.counts[first + l] = {c, c, 0, 0};
        }
    }
}

/// The packet walk of a structure, where it has one: the 3D-DDA's over an attribute whose lanes
/// decode.
template <class Structure, class Arch>
concept packet_walked = requires(const Structure& s, const shell_ray_record* r, packet_out o) {
    requires lane_attribute<typename Structure::attribute_type>::decodes;
    dda_packet<Arch>(s, r, std::size_t(0), std::size_t(0), o);
};

/// A structure held for the SIMD backend on instruction set Arch: a model of shell::backend.
template <class Structure, class Arch = xsimd::default_arch>
class resident {
  public:
    using arch_type = Arch;
    /// Lanes of one packet.
    static constexpr std::size_t lanes = xsimd::batch<float, Arch>::size;

    explicit resident(std::shared_ptr<const Structure> s) : structure_(std::move(s)) {}
    /// Holds a copy of `s`.
    explicit resident(const Structure& s) : structure_(std::make_shared<const Structure>(s)) {}

    const Structure& structure() const { return *structure_; }
    /// The instruction set the packets run on ("avx512bw", "fma3+avx2", ...).
    static const char* instruction_set() { return Arch::name(); }

    std::vector<float> path_integrals(std::span<const ray> rays) const {
        std::vector<float> out(rays.size());
        const std::vector<shell_ray_record> records = records_of(rays);
        if constexpr (packet_walked<Structure, Arch>) {
            packets(records, {out.data(), nullptr});
        } else {
            parallel_for(rays.size(), [&](std::size_t i) {
                path_integral<typename Structure::attribute_type> q;
                walk_record(*structure_, rays[i], records[i], q);
                out[i] = float(q.sum);
            });
        }
        // The sum is in the ray's parameter; its world length scales it once.
        for (std::size_t i = 0; i < rays.size(); ++i)
            out[i] = float(double(out[i]) * world_length(rays[i]));
        return out;
    }

    std::vector<std::vector<region_segment>> region_lists(std::span<const ray> rays) const {
        return per_ray(rays, region_list<Structure>{*structure_});
    }

    std::vector<hit> first_hits(std::span<const ray> rays, const mesh_scene& scene,
                                bool any) const {
        return any ? per_ray(rays, any_hit(scene)) : per_ray(rays, closest_hit(scene));
    }

    std::vector<shell_walk_counts> walk_counts(std::span<const ray> rays) const {
        std::vector<shell_walk_counts> out(rays.size());
        const std::vector<shell_ray_record> records = records_of(rays);
        if constexpr (packet_walked<Structure, Arch>) {
            packets(records, {nullptr, out.data()});
        } else {
            parallel_for(rays.size(), [&](std::size_t i) {
                path_integral<typename Structure::attribute_type> q;
                out[i] = walk_record(*structure_, rays[i], records[i], q);
            });
        }
        return out;
    }

    walk_totals count_walks(std::span<const ray> rays) const {
        const std::vector<shell_walk_counts> counts = walk_counts(rays);
        const auto [record, extra] = record_bytes();
        walk_totals totals;
        totals.rays = rays.size();
        for (const shell_walk_counts& c : counts) {
            totals.regions += c.regions;
            totals.reads += c.reads + c.extra_reads;
            totals.passes += c.passes;
            totals.bytes += std::uint64_t(c.reads) * record + std::uint64_t(c.extra_reads) * extra;
        }
        return totals;
    }

  private:
    std::vector<shell_ray_record> records_of(std::span<const ray> rays) const {
        require_valid(rays);
        std::vector<shell_ray_record> out(rays.size());
        for (std::size_t i = 0; i < rays.size(); ++i)
            out[i] = float_record(structure_->grid, rays[i]);
        return out;
    }

    void packets(const std::vector<shell_ray_record>& records, packet_out out) const {
        const std::size_t count = (records.size() + lanes - 1) / lanes;
        parallel_for(
            count,
            [&](std::size_t p) {
                dda_packet<Arch>(*structure_, records.data(), p * lanes,
                                 std::min(lanes, records.size() - p * lanes), out);
            },
            packets_per_chunk);
    }

    template <walk_query Q>
    auto per_ray(std::span<const ray> rays, const Q& prototype) const {
        const std::vector<shell_ray_record> records = records_of(rays);
        std::vector<std::decay_t<decltype(prototype.result(rays[0]))>> out(rays.size());
        parallel_for(rays.size(), [&](std::size_t i) {
            Q q = prototype;
            walk_record(*structure_, rays[i], records[i], q);
            out[i] = q.result(rays[i]);
        });
        return out;
    }

    /// Bytes of a per-region read and of another read, as the scalar backend weighs them.
    std::pair<std::size_t, std::size_t> record_bytes() const {
        if constexpr (requires { structure_->units; })
            return {sizeof(shell_unit), sizeof(shell_unit)};
        else if constexpr (requires { structure_->leaves; })
            return {sizeof(kdrope_leaf), sizeof(kdrope_node)};
        else
            return {sizeof(std::uint32_t), 0};
    }

    std::shared_ptr<const Structure> structure_;
};

template <class Structure>
resident(std::shared_ptr<Structure>) -> resident<std::remove_const_t<Structure>>;

static_assert(backend<resident<dda_structure<density>>>);
static_assert(backend<resident<shell_structure<density>>>);

} // namespace shell::simd
