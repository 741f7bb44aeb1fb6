/// The SIMD backend: float walks over packets of rays (8 lanes on AVX2, 16 on AVX-512), packets
/// handed out to every CPU core in chunks (shell/parallel.hpp).
///
///     auto cpu = shell::simd::resident(structure);   // on the ISA this translation unit targets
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
/// The packet walks are templates over the xsimd architecture: by default a resident's run on the
/// instruction set its translation unit is compiled for; a program built for a baseline ISA picks
/// a wider one at run time from a translation unit compiled for it (packet_walks::on<Arch>;
/// shell/pipeline/simd_dispatch.hpp does), which links nothing.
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
#include <atomic>
#include <bit>
#include <cstdint>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <tuple>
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

/// Rays of a chunk of the per-ray passes (records, scaling): a few microseconds of work each.
inline constexpr std::size_t ray_chunk = 4096;

/// What a packet walk writes per ray: the path integral (in the ray's parameter) or the counts.
struct packet_out {
    float* sums = nullptr;
    shell_walk_counts* counts = nullptr;
};

/// A mask over one lane type as a mask over another of the same width: the same register (a
/// mask register on AVX-512, a vector of all-ones or all-zeros lanes below it), reinterpreted,
/// since xsimd 8.1 has no batch_bool_cast.
template <class To, class From, class Arch>
xsimd::batch_bool<To, Arch> mask_as(xsimd::batch_bool<From, Arch> m) {
    static_assert(sizeof(To) == sizeof(From));
    using to_register = typename xsimd::batch_bool<To, Arch>::register_type;
    return xsimd::batch_bool<To, Arch>(std::bit_cast<to_register>(m.data));
}

/// values[index] per lane. xsimd 8.1's own gather never reaches the gather instruction (its
/// explicit template arguments miss the per-ISA overloads), so the ISAs that have one call it
/// here; the instruction reads memory as bytes, so a float view of uint32 values aliases nothing.
template <class Arch>
xsimd::batch<float, Arch> gather(const float* values, xsimd::batch<std::int32_t, Arch> index) {
#if XSIMD_WITH_AVX512F
    if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>) {
        return _mm512_i32gather_ps(index, values, sizeof(float));
    } else
#endif
#if XSIMD_WITH_AVX2
        if constexpr (std::is_base_of_v<xsimd::avx2, Arch>) {
        return _mm256_i32gather_ps(values, index, sizeof(float));
    } else
#endif
    {
        return xsimd::batch<float, Arch>::gather(values, index);
    }
}

/// values[index] in the lanes of `live`, 0 in the others, whose index is not read at all.
template <class Arch>
xsimd::batch<float, Arch> gather(const float* values, xsimd::batch<std::int32_t, Arch> index,
                                 xsimd::batch_bool<float, Arch> live) {
    using real = xsimd::batch<float, Arch>;
#if XSIMD_WITH_AVX512F
    if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>) {
        return _mm512_mask_i32gather_ps(real(0.0f), live, index, values, sizeof(float));
    } else
#endif
#if XSIMD_WITH_AVX2
        if constexpr (std::is_base_of_v<xsimd::avx2, Arch>) {
        return _mm256_mask_i32gather_ps(real(0.0f), values, index, live, sizeof(float));
    } else
#endif
    {
        const xsimd::batch<std::int32_t, Arch> none(0);
        return xsimd::select(
            live, real::gather(values, xsimd::select(mask_as<std::int32_t>(live), index, none)),
            real(0.0f));
    }
}

/// A packet's rays as lanes, from their float records (lanes past `count` and rays that miss
/// the grid start inactive): origin, direction and inverse as a device takes them, the entry
/// voxel as whole floats, the entry parameter and the end in the grid.
template <class Arch>
struct lane_rays {
    using real = xsimd::batch<float, Arch>;
    real o[3], d[3], inv[3], voxel[3];
    real t, t_end;
    xsimd::batch_bool<float, Arch> active;
};

/// The lanes of rays [first, first + count) of `records` in grid g. `take(l, start)` sees each
/// ray that meets the grid and answers whether lane l walks it as a packet.
template <class Arch, class Take>
lane_rays<Arch> lanes_of(const grid& g, const shell_ray_record* records, std::size_t first,
                         std::size_t count, Take&& take) {
    using real = xsimd::batch<float, Arch>;
    constexpr std::size_t lanes = real::size;
    alignas(64) float o[3][lanes], d[3][lanes], inv[3][lanes], v[3][lanes], t0[lanes], t1[lanes],
        live[lanes];
    for (std::size_t l = 0; l < lanes; ++l) {
        const bool here = l < count;
        const walk_start start = here ? start_of(g, records[first + l]) : walk_start{};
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
        live[l] = here && e.status != SHELL_ENTRY_MISS && take(l, start) ? 1.0f : 0.0f;
        t0[l] = float(e.t);
        t1[l] = float(e.t_end);
    }
    lane_rays<Arch> r;
    for (int a = 0; a < 3; ++a) {
        r.o[a] = real::load_aligned(o[a]);
        r.d[a] = real::load_aligned(d[a]);
        r.inv[a] = real::load_aligned(inv[a]);
        r.voxel[a] = real::load_aligned(v[a]);
    }
    r.t = real::load_aligned(t0);
    r.t_end = real::load_aligned(t1);
    r.active = real::load_aligned(live) != real(0.0f);
    return r;
}

/// Writes a packet's path integrals and counts (regions, reads, passes: floats, exact up to 2^24)
/// for its first `count` lanes.
template <class Arch>
void store_lanes(std::size_t first, std::size_t count, packet_out out,
                 xsimd::batch<float, Arch> sum, xsimd::batch<float, Arch> regions,
                 xsimd::batch<float, Arch> reads, xsimd::batch<float, Arch> passes) {
    constexpr std::size_t lanes = xsimd::batch<float, Arch>::size;
    alignas(64) float sums[lanes], visits[lanes], read[lanes], passed[lanes];
    sum.store_aligned(sums);
    regions.store_aligned(visits);
    reads.store_aligned(read);
    passes.store_aligned(passed);
    for (std::size_t l = 0; l < count; ++l) {
        if (out.sums) out.sums[first + l] = sums[l];
        if (out.counts)
            out.counts[first + l] = {std::uint32_t(visits[l]), std::uint32_t(read[l]), 0,
                                     std::uint32_t(passed[l])};
    }
}

/// Walks rays [first, first + lanes) of `records` through a DDA grid as one packet. The lanes
/// keep their voxels' linear index, moved by a stride on every axis that steps, and end where
/// their next plane is the grid's far one: the plane parameters of the grid's faces are the very
/// expressions the steps compute there, so a lane leaves at its last voxel's exit, and never
/// walks past the grid. A lane's index stays within the grid for the same reason; a lane that
/// left it all the same (it cannot) would stop, not read.
template <class Arch, attribute A>
void dda_packet(const dda_structure<A>& s, const shell_ray_record* records, std::size_t first,
                std::size_t count, packet_out out) {
    using real = xsimd::batch<float, Arch>;
    using index = xsimd::batch<std::int32_t, Arch>;
    using word = xsimd::batch<std::uint32_t, Arch>;
    const index3 n = s.grid.dims;
    const lane_rays<Arch> r = lanes_of<Arch>(s.grid, records, first, count,
                                             [](std::size_t, const walk_start&) { return true; });
    const real ox = r.o[0], oy = r.o[1], oz = r.o[2];
    const real dx = r.d[0], dy = r.d[1], dz = r.d[2];
    const real ix = r.inv[0], iy = r.inv[1], iz = r.inv[2];
    real x = r.voxel[0], y = r.voxel[1], z = r.voxel[2];
    real t = r.t;
    const real first_plane(0.0f);
    const real t_far = dda_exit_of(shell_axis_exit(ox, dx, ix, first_plane, real(float(n[0] - 1))),
                                   shell_axis_exit(oy, dy, iy, first_plane, real(float(n[1] - 1))),
                                   shell_axis_exit(oz, dz, iz, first_plane, real(float(n[2] - 1))));
    const real t_end = xsimd::min(r.t_end, t_far);
    auto active = r.active;
    const real none_ahead(0.0f), one_ahead(1.0f);
    real tx = dda_plane_after(ox, dx, ix, x, none_ahead),
         ty = dda_plane_after(oy, dy, iy, y, none_ahead),
         tz = dda_plane_after(oz, dz, iz, z, none_ahead);
    real tx2 = dda_plane_after(ox, dx, ix, x, one_ahead),
         ty2 = dda_plane_after(oy, dy, iy, y, one_ahead),
         tz2 = dda_plane_after(oz, dz, iz, z, one_ahead);
    const std::int32_t row = n[0], slice = n[0] * n[1];
    index voxel =
        xsimd::to_int(x) + index(row) * xsimd::to_int(y) + index(slice) * xsimd::to_int(z);
    const auto stride = [](real d, std::int32_t along) {
        return xsimd::select(mask_as<std::int32_t>(d > real(0.0f)), index(along), index(-along));
    };
    const index sx = stride(dx, 1), sy = stride(dy, row), sz = stride(dz, slice);
    const word voxels(std::uint32_t(s.grid.voxel_count()));
    real sum(0.0f);
    real steps(0.0f); // exact in float up to 2^24
    // The lanes take the values' bits as floats (see gather).
    const auto* values = reinterpret_cast<const float*>(s.values.data());
    while (xsimd::any(active)) {
        const real bits = gather<Arch>(values, voxel, active);
        const real t_exit = dda_exit_of(tx, ty, tz);
        const real t_out = shell_step_end(t_exit, t, t_end);
        sum = xsimd::select(active, shell_path_add(sum, lane_attribute<A>::decode(bits), t, t_out),
                            sum);
        steps = xsimd::select(active, steps + real(1.0f), steps);
        // A lane's index moves by its stride on each axis that steps (a masked add).
        const auto move = [&](auto on, index along) {
            voxel = xsimd::select(mask_as<std::int32_t>(on), voxel + along, voxel);
        };
        move(dda_axis_advance(ox, dx, ix, t_exit, &x, &tx, &tx2), sx);
        move(dda_axis_advance(oy, dy, iy, t_exit, &y, &ty, &ty2), sy);
        move(dda_axis_advance(oz, dz, iz, t_exit, &z, &tz, &tz2), sz);
        const auto within = mask_as<float>(xsimd::bitwise_cast<word>(voxel) < voxels);
        active = active & (t_exit < t_end) & within;
        t = t_out;
    }
    store_lanes<Arch>(first, count, out, sum, steps, steps, real(0.0f));
}

/// The unit each lane reads at `cell` of a Shell structure's array (viewed as floats), in layout
/// L: the 16-byte unit there, or in the narrow layout the record its 4-byte word names.
template <class Arch, class L>
struct lane_unit {
    using index = xsimd::batch<std::int32_t, Arch>;
    index lo, hi, base, attribute;

    lane_unit(const float* cells, index cell) {
        if constexpr (L::cell_bytes == sizeof(shell_u32))
            cell = xsimd::bitwise_cast<index>(gather<Arch>(cells, cell));
        const index at = cell * index(4); // a unit is 4 floats
        lo = xsimd::bitwise_cast<index>(gather<Arch>(cells, at));
        hi = xsimd::bitwise_cast<index>(gather<Arch>(cells + 1, at));
        base = xsimd::bitwise_cast<index>(gather<Arch>(cells + 2, at));
        attribute = xsimd::bitwise_cast<index>(gather<Arch>(cells + 3, at));
    }
};

/// Walks rays [first, first + lanes) of `records` through a Shell structure as one packet: the
/// paper's Algorithm 1 in layout L, each step shell_step.h's (the scalar walk's and the OpenCL
/// kernels' text) over lanes, one gather per unit field. A lane whose ray starts inside the grid
/// is walked by the scalar walk instead: its point location is a loop of its own length per lane
/// (shell_locate), and DRR rays, which start at a source outside the volume, never need it.
template <class Arch, attribute A, class L>
void shell_packet(const shell_structure<A, L>& s, const shell_ray_record* records,
                  std::size_t first, std::size_t count, packet_out out) {
    using real = xsimd::batch<float, Arch>;
    using index = xsimd::batch<std::int32_t, Arch>;
    using real_mask = xsimd::batch_bool<float, Arch>;
    constexpr std::size_t lanes = real::size;
    const index3 n = s.grid.dims;
    alignas(64) std::int32_t entry[lanes] = {};
    std::size_t inside[lanes];
    std::size_t insides = 0;
    const lane_rays<Arch> r =
        lanes_of<Arch>(s.grid, records, first, count, [&](std::size_t l, const walk_start& start) {
            const shell_entry& e = start.entry;
            if (e.status == SHELL_ENTRY_INSIDE) {
                inside[insides++] = l;
                return false;
            }
            entry[l] = std::int32_t(shell_entry_offset(e.face, e.x, e.y, e.z, n[0], n[1], n[2]));
            return true;
        });
    // The lanes take the units' bits as floats (see gather).
    const auto* cells = reinterpret_cast<const float*>(s.units.data());
    lane_unit<Arch, L> u(cells, index::load_aligned(entry));
    real v[3] = {r.voxel[0], r.voxel[1], r.voxel[2]};
    real t = r.t;
    real_mask active = r.active;
    real_mask tied(false); // the last exit crossed one of several tied axes
    const real one(1.0f);
    real sum(0.0f), regions(0.0f), reads = xsimd::select(active, one, real(0.0f)), passes(0.0f);
    const int one_face = L::one_face();
    const shell_u32 bound = shell_step_bound(n[0], n[1], n[2]);
    for (shell_u32 steps = 1; xsimd::any(active); ++steps) {
        if (steps > bound) throw std::logic_error("Shell walk exceeded its step bound");
        index c[6];
        L::corners(u.lo, u.hi, c);
        const real box[6] = {xsimd::to_float(c[0]), xsimd::to_float(c[1]), xsimd::to_float(c[2]),
                             xsimd::to_float(c[3]), xsimd::to_float(c[4]), xsimd::to_float(c[5])};
        real next[3], ties;
        const real t_exit = shell_exit_voxel(r.o, r.d, r.inv, box, v, one_face, next, &ties);
        const real t_out = shell_step_end(t_exit, t, r.t_end);
        const real_mask pass = active && shell_is_pass(tied, t_out, t);
        const real_mask visit = active && !pass;
        const real value = lane_attribute<A>::decode(xsimd::bitwise_cast<real>(u.attribute));
        sum = xsimd::select(visit, shell_path_add(sum, value, t, t_out), sum);
        regions = xsimd::select(visit, regions + one, regions);
        passes = xsimd::select(pass, passes + one, passes);
        const real_mask go_on = active && t_exit < r.t_end;
        const index to[3] = {xsimd::to_int(next[0]), xsimd::to_int(next[1]),
                             xsimd::to_int(next[2])};
        const index cell = u.base + L::exit_offset(L::flags(u.lo, u.hi), c, to);
        // A finished lane reads cell 0, wherever its exit has gone.
        u = lane_unit<Arch, L>(cells, xsimd::select(mask_as<std::int32_t>(go_on), cell, index(0)));
        reads = xsimd::select(go_on, reads + one, reads);
        active = go_on && !mask_as<float>(shell_leaves_scene(u.base));
        t = t_out;
        for (int a = 0; a < 3; ++a) v[a] = next[a];
        tied = real_mask(one_face != 0) && ties > one;
    }
    store_lanes<Arch>(first, count, out, sum, regions, reads, passes);
    for (std::size_t i = 0; i < insides; ++i) {
        const std::size_t ray = first + inside[i];
        path_integral<A> q;
        const shell_walk_counts c = count_walk(s, start_of(s.grid, records[ray]), q);
        if (out.sums) out.sums[ray] = float(q.sum);
        if (out.counts) out.counts[ray] = c;
    }
}

/// A structure's packet walk as compiled for one instruction set; a program picks one at run
/// time from those its translation units were compiled for (shell/pipeline/simd_dispatch.hpp).
/// An empty one (walk null) walks ray by ray.
template <class Structure>
struct packet_walk {
    const char* instruction_set = "none";
    std::size_t lanes = 1;
    void (*walk)(const Structure&, const shell_ray_record*, std::size_t, std::size_t,
                 packet_out) = nullptr;
};

/// The packet walk of Structure on Arch: the 3D-DDA's and Shell's (every layout) over an
/// attribute whose lanes decode; an empty one for the rest.
template <class Structure, class Arch>
packet_walk<Structure> packet_walk_on() {
    using A = typename Structure::attribute_type;
    const char* name = Arch::name();
    constexpr std::size_t lanes = xsimd::batch<float, Arch>::size;
    if constexpr (!lane_attribute<A>::decodes)
        return {};
    else if constexpr (is_shell_structure<Structure>)
        return {name, lanes, &shell_packet<Arch, A, typename Structure::layout_type>};
    else if constexpr (std::is_same_v<Structure, dda_structure<A>>)
        return {name, lanes, &dda_packet<Arch, A>};
    else
        return {};
}

/// The structures that have a packet walk, for the built-in attributes, as List<...>.
template <template <class...> class List>
using packet_structures =
    List<dda_structure<density>, dda_structure<label>, shell_structure<density, paper_layout>,
         shell_structure<density, faces_layout>, shell_structure<density, compressed_layout>,
         shell_structure<density, narrow_layout>, shell_structure<label, paper_layout>,
         shell_structure<label, faces_layout>, shell_structure<label, compressed_layout>,
         shell_structure<label, narrow_layout>>;

template <class... Structures>
using packet_walk_table = std::tuple<packet_walk<Structures>...>;

template <class Walk, class Table>
inline constexpr bool in_table = false;
template <class Walk, class... Walks>
inline constexpr bool in_table<Walk, std::tuple<Walks...>> = (std::is_same_v<Walk, Walks> || ...);

/// The packet walks of every structure that has one, on one instruction set: what a backend
/// choice hands each structure it places (shell/backends/choice.hpp).
struct packet_walks {
    using table = packet_structures<packet_walk_table>;
    const char* instruction_set = xsimd::default_arch::name();
    std::size_t lanes = xsimd::batch<float>::size;
    table walks =
        table_on<xsimd::default_arch>(static_cast<packet_structures<std::tuple>*>(nullptr));

    template <class Arch>
    static packet_walks on() {
        return {Arch::name(), xsimd::batch<float, Arch>::size,
                table_on<Arch>(static_cast<packet_structures<std::tuple>*>(nullptr))};
    }
    /// Structure's packet walk, or an empty one.
    template <class Structure>
    packet_walk<Structure> of() const {
        if constexpr (in_table<packet_walk<Structure>, table>)
            return std::get<packet_walk<Structure>>(walks);
        else
            return {};
    }

  private:
    template <class Arch, class... Structures>
    static table table_on(std::tuple<Structures...>*) {
        return {packet_walk_on<Structures, Arch>()...};
    }
};

/// Whether a packet's 32-bit signed lanes address every voxel of s (the DDA's index) and every
/// float of its unit array (Shell's gathers, four floats per unit).
template <class Structure>
bool lanes_address(const Structure& s) {
    if (s.grid.voxel_count() > std::size_t(INT32_MAX)) return false;
    if constexpr (requires { s.units; })
        return s.units.size() <= std::size_t(INT32_MAX) / 4;
    else
        return true;
}

/// A structure held for the SIMD backend: a model of shell::backend. Its packets run on the
/// instruction set of `walk`, by default the one this translation unit is compiled for.
template <class Structure>
class resident {
  public:
    explicit resident(std::shared_ptr<const Structure> s,
                      packet_walk<Structure> walk = packet_walks{}.of<Structure>())
        : structure_(std::move(s)), walk_(walk) {
        // A packet addresses voxels and units with 32-bit signed lanes; a grid or structure
        // beyond them walks ray by ray.
        if (!lanes_address(*structure_)) walk_ = {};
    }
    /// Holds a copy of `s`.
    explicit resident(const Structure& s,
                      packet_walk<Structure> walk = packet_walks{}.of<Structure>())
        : resident(std::make_shared<const Structure>(s), walk) {}

    const Structure& structure() const { return *structure_; }
    /// The instruction set the packets run on ("avx512bw", "fma3+avx2", ...), or "none" where
    /// the structure walks ray by ray.
    const char* instruction_set() const { return walk_.instruction_set; }
    /// Lanes of one packet.
    std::size_t lanes() const { return walk_.lanes; }

    std::vector<float> path_integrals(std::span<const ray> rays) const {
        std::vector<float> out(rays.size());
        const std::vector<shell_ray_record> records = records_of(rays);
        if (walk_.walk) {
            packets(records, {out.data(), nullptr});
        } else {
            parallel_for(rays.size(), [&](std::size_t i) {
                path_integral<typename Structure::attribute_type> q;
                walk_record(*structure_, rays[i], records[i], q);
                out[i] = float(q.sum);
            });
        }
        // The sum is in the ray's parameter; its world length scales it once.
        parallel_for(
            rays.size(),
            [&](std::size_t i) { out[i] = float(double(out[i]) * world_length(rays[i])); },
            ray_chunk);
        return out;
    }

    std::vector<std::vector<region_segment>> region_lists(std::span<const ray> rays) const {
        return per_ray(rays, region_list<Structure>{*structure_});
    }

    /// Label lengths walk ray by ray (in double, from each ray's float record, as region lists
    /// do): no packet walk carries per-lane channels.
    std::vector<float> label_lengths(std::span<const ray> rays, std::uint32_t channels) const {
        const std::vector<std::vector<float>> per = per_ray(rays, label_length(channels));
        std::vector<float> out(rays.size() * channels);
        parallel_for(
            rays.size(),
            [&](std::size_t i) {
                std::copy(per[i].begin(), per[i].end(), out.begin() + std::ptrdiff_t(i * channels));
            },
            ray_chunk);
        return out;
    }

    std::vector<hit> first_hits(std::span<const ray> rays, const mesh_scene& scene,
                                bool any) const {
        return any ? per_ray(rays, any_hit(scene)) : per_ray(rays, closest_hit(scene));
    }

    std::vector<shell_walk_counts> walk_counts(std::span<const ray> rays) const {
        std::vector<shell_walk_counts> out(rays.size());
        const std::vector<shell_ray_record> records = records_of(rays);
        if (walk_.walk) {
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
        for (const shell_walk_counts& c : counts) totals.add(stats_of(c, record, extra));
        return totals;
    }

  private:
    /// Ray i's float record. A ray float cannot carry is named as the OpenCL backend names it:
    /// "ray N is ...".
    shell_ray_record record_of(std::span<const ray> rays, std::size_t i) const {
        try {
            return float_record(structure_->grid, rays[i]);
        } catch (const invalid_ray& e) {
            throw invalid_ray("ray " + std::to_string(i) + " is " + e.what());
        }
    }

    /// Ray i's float record into `out`, in a pass over many rays: a ray float cannot carry lowers
    /// `first_unfit` to i instead, for record_of to name once the pass is done.
    bool record_into(std::span<const ray> rays, std::size_t i, shell_ray_record& out,
                     std::atomic<std::size_t>& first_unfit) const {
        try {
            out = float_record(structure_->grid, rays[i]);
            return true;
        } catch (const invalid_ray&) {
            lower_to(first_unfit, i);
            return false;
        }
    }

    /// The rays' float records, on every core. Throws for the first invalid ray as
    /// require_valid does, else for the first that float cannot carry.
    std::vector<shell_ray_record> records_of(std::span<const ray> rays) const {
        std::vector<shell_ray_record> out(rays.size());
        std::atomic<std::size_t> first_unfit{rays.size()};
        for_each_valid_ray(rays, [&](std::size_t i) { record_into(rays, i, out[i], first_unfit); });
        if (first_unfit < rays.size()) record_of(rays, first_unfit); // throws, naming it
        return out;
    }

    void packets(const std::vector<shell_ray_record>& records, packet_out out) const {
        const std::size_t lanes = walk_.lanes;
        const std::size_t count = (records.size() + lanes - 1) / lanes;
        parallel_for(
            count,
            [&](std::size_t p) {
                walk_.walk(*structure_, records.data(), p * lanes,
                           std::min(lanes, records.size() - p * lanes), out);
            },
            packets_per_chunk);
    }

    /// Each ray's record is made in the pass that walks it: a serial pass making them all first
    /// (and a record array as large as the rays) took a fifth of a mesh trace's time on two
    /// cores. Throws as records_of does, for the first ray that is invalid, else for the first
    /// that float cannot carry.
    template <walk_query Q>
    auto per_ray(std::span<const ray> rays, const Q& prototype) const {
        std::vector<std::decay_t<decltype(prototype.result(rays[0]))>> out(rays.size());
        std::atomic<std::size_t> first_unfit{rays.size()};
        for_each_valid_ray(rays, [&](std::size_t i) {
            shell_ray_record record;
            if (!record_into(rays, i, record, first_unfit)) return;
            Q q = prototype;
            walk_record(*structure_, rays[i], record, q);
            out[i] = q.result(rays[i]);
        });
        if (first_unfit < rays.size()) record_of(rays, first_unfit); // throws, naming it
        return out;
    }

    /// Bytes of a per-region read and of another read, as the scalar backend weighs them.
    std::pair<std::size_t, std::size_t> record_bytes() const {
        if constexpr (requires { Structure::layout_type::read_bytes(); })
            return {Structure::layout_type::read_bytes(), Structure::layout_type::read_bytes()};
        else if constexpr (requires { structure_->leaves; })
            return {sizeof(kdrope_leaf), sizeof(kdrope_node)};
        else
            return {sizeof(std::uint32_t), 0};
    }

    std::shared_ptr<const Structure> structure_;
    packet_walk<Structure> walk_;
};

template <class Structure>
resident(std::shared_ptr<Structure>) -> resident<std::remove_const_t<Structure>>;

static_assert(backend<resident<dda_structure<density>>>);
static_assert(backend<resident<shell_structure<density>>>);

} // namespace shell::simd
