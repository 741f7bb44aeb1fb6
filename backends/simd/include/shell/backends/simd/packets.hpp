/// The SIMD backend's packet walks (shell/backends/simd.hpp): a packet's rays as lanes, the
/// lanes policy the walk loops of shell/device/walks.h are instantiated with, the 3D-DDA's and
/// Shell's packet walks, and the table of them per instruction set that a backend choice hands
/// each structure it places.
#pragma once

#include "shell/baselines/dda.hpp"
#include "shell/queries.hpp"
#include "shell/ray.hpp"
#include "shell/walker.hpp"

#include <xsimd/xsimd.hpp>

#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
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
    /// Label lengths instead of a sum: `channels` per ray, in the ray's parameter.
    float* lengths = nullptr;
    std::uint32_t channels = 0;
    /// With `lengths`, over a 3D-DDA: the voxels' channels (one per voxel), and `lengths` gets
    /// each channel's line integral instead of its chord length (shell::voxel_label_integral).
    const std::int32_t* channel_of = nullptr;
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

/// A packet of rays as the lanes the walk loops of shell/device/walks.h are written over (their
/// policy P): floats for parameters and voxel coordinates (whole floats, exact up to 2^24),
/// int32 for unit fields and indices, whose arithmetic wraps as uint32's does; gathers for reads,
/// masked so that a lane that has finished reads nothing.
template <class Arch>
struct packet_lanes {
    using real = xsimd::batch<float, Arch>;
    using coord = real;
    using word = xsimd::batch<std::int32_t, Arch>;
    using ints = word;
    using mask = xsimd::batch_bool<float, Arch>;
    using word_bool = xsimd::batch_bool<std::int32_t, Arch>;
    /// Counts in floats, exact up to 2^24.
    struct counts {
        real regions = real(0.0f), reads = real(0.0f), extra_reads = real(0.0f),
             passes = real(0.0f);
    };
    struct unit {
        word lo, hi, base, attribute;
    };

    static bool any(mask m) { return xsimd::any(m); }
    static void count(real* n, mask m) { *n = xsimd::select(m, *n + real(1.0f), *n); }
    template <class Sink>
    static mask visit(Sink* s, mask m, word base, real t_enter, real t_exit, word attribute, word) {
        s->add(m, base, t_enter, t_exit, attribute);
        return m;
    }
    /// The unit each lane of m reads at `cell` (the 16-byte unit, or in the narrow layout the
    /// record its 4-byte word names): a gather per field. The other lanes read cell 0, wherever
    /// their exit has gone.
    template <class L>
    static unit read_unit(const shell_unit* units, word cell, mask m) {
        // The lanes take the units' bits as floats (see gather).
        const auto* cells = reinterpret_cast<const float*>(units);
        cell = xsimd::select(word_mask(m), cell, word(0));
        if constexpr (L::cell_bytes == sizeof(shell_u32))
            cell = xsimd::bitwise_cast<word>(gather<Arch>(cells, cell));
        const word at = cell * word(4); // a unit is 4 floats
        return {xsimd::bitwise_cast<word>(gather<Arch>(cells, at)),
                xsimd::bitwise_cast<word>(gather<Arch>(cells + 1, at)),
                xsimd::bitwise_cast<word>(gather<Arch>(cells + 2, at)),
                xsimd::bitwise_cast<word>(gather<Arch>(cells + 3, at))};
    }
    static word load(const shell_u32* values, word index, mask m) {
        return xsimd::bitwise_cast<word>(
            gather<Arch>(reinterpret_cast<const float*>(values), index, m));
    }
    static coord coord_of(ints c) { return xsimd::to_float(c); }
    static ints ints_of(coord v) { return xsimd::to_int(v); }
    static word word_of(coord v) { return xsimd::to_int(v); }
    static word_bool word_mask(mask m) { return mask_as<std::int32_t>(m); }
    static mask real_mask(word_bool m) { return mask_as<float>(m); }
    static word bit(mask m, int k) { return xsimd::select(word_mask(m), word(1 << k), word(0)); }
    /// Whether each lane's index is below count, as unsigned values.
    static mask within(word index, word count) {
        using unsigned_word = xsimd::batch<std::uint32_t, Arch>;
        return mask_as<float>(xsimd::bitwise_cast<unsigned_word>(index) <
                              xsimd::bitwise_cast<unsigned_word>(count));
    }
};

/// A packet walk's sink: each lane's path integral, in the ray's parameter.
template <class Arch, attribute A>
struct packet_sum {
    using real = xsimd::batch<float, Arch>;
    real sum = real(0.0f);
    void add(xsimd::batch_bool<float, Arch> m, xsimd::batch<std::int32_t, Arch>, real t_enter,
             real t_exit, xsimd::batch<std::int32_t, Arch> attribute) {
        const real value = lane_attribute<A>::decode(xsimd::bitwise_cast<real>(attribute));
        sum = xsimd::select(m, shell_path_add(sum, value, t_enter, t_exit), sum);
    }
};

/// A packet walk's sink for label lengths: each lane's run of one channel (as shell_channel_visit
/// keeps a ray's), moved on in all lanes at once while the channel stays, and closed into the
/// lane's sums, lane by lane, where it changes. Sums in double, in the ray's parameter, as the
/// scalar label_length query adds them, so that every structure over the same labels adds the
/// same differences of the same plane crossings.
template <class Arch>
struct packet_channels {
    using real = xsimd::batch<float, Arch>;
    using word = xsimd::batch<std::int32_t, Arch>;
    static constexpr std::size_t lanes = real::size;
    std::uint32_t channels = 0;
    double* sums = nullptr; ///< lanes x channels
    word channel = word(std::int32_t(SHELL_NO_CHANNEL));
    real start = real(0.0f), end = real(0.0f);

    void add(xsimd::batch_bool<float, Arch> m, word, real t_enter, real t_exit, word attribute) {
        const auto positive = m && t_exit > t_enter;
        const auto same = positive && mask_as<float>(attribute == channel);
        end = xsimd::select(same, t_exit, end);
        const auto change = positive && !same;
        if (!xsimd::any(change)) return;
        close(change);
        channel = xsimd::select(mask_as<std::int32_t>(change), attribute, channel);
        start = xsimd::select(change, t_enter, start);
        end = xsimd::select(change, t_exit, end);
    }
    /// Adds the runs of the lanes of m to their channels (a run of no chosen channel adds
    /// nothing).
    void close(xsimd::batch_bool<float, Arch> m) const {
        alignas(64) std::int32_t at[lanes];
        alignas(64) float from[lanes], to[lanes], live[lanes];
        channel.store_aligned(at);
        start.store_aligned(from);
        end.store_aligned(to);
        xsimd::select(m, real(1.0f), real(0.0f)).store_aligned(live);
        for (std::size_t l = 0; l < lanes; ++l)
            if (live[l] != 0.0f && std::uint32_t(at[l]) < channels)
                sums[l * channels + std::uint32_t(at[l])] += double(to[l]) - double(from[l]);
    }
};

/// A 3D-DDA packet walk's sink for line integrals by label (shell::voxel_label_integral): each
/// lane's sum over its run of one channel, gathered from the voxels' channels by the visit's
/// voxel index and added in all lanes at once while the channel stays, and closed into the
/// lane's double sums, lane by lane, where it changes.
template <class Arch, attribute A>
struct packet_label_integrals {
    using real = xsimd::batch<float, Arch>;
    using word = xsimd::batch<std::int32_t, Arch>;
    static constexpr std::size_t lanes = real::size;
    const std::int32_t* channel_of = nullptr;
    std::uint32_t channels = 0;
    double* sums = nullptr; ///< lanes x channels
    word channel = word(std::int32_t(SHELL_NO_CHANNEL));
    real run = real(0.0f);

    void add(xsimd::batch_bool<float, Arch> m, word voxel, real t_enter, real t_exit,
             word attribute) {
        const real value = lane_attribute<A>::decode(xsimd::bitwise_cast<real>(attribute));
        const real part = shell_path_add(real(0.0f), value, t_enter, t_exit);
        const word at =
            word::gather(channel_of, xsimd::select(mask_as<std::int32_t>(m), voxel, word(0)));
        const auto same = m && mask_as<float>(at == channel);
        run = xsimd::select(same, run + part, run);
        const auto change = m && !same;
        if (!xsimd::any(change)) return;
        close(change);
        channel = xsimd::select(mask_as<std::int32_t>(change), at, channel);
        run = xsimd::select(change, part, run);
    }
    /// Adds the runs of the lanes of m to their channels (a run of no chosen channel adds
    /// nothing).
    void close(xsimd::batch_bool<float, Arch> m) const {
        alignas(64) std::int32_t at[lanes];
        alignas(64) float sum[lanes], live[lanes];
        channel.store_aligned(at);
        run.store_aligned(sum);
        xsimd::select(m, real(1.0f), real(0.0f)).store_aligned(live);
        for (std::size_t l = 0; l < lanes; ++l)
            if (live[l] != 0.0f && std::uint32_t(at[l]) < channels)
                sums[l * channels + std::uint32_t(at[l])] += double(sum[l]);
    }
};

/// Writes a packet's path integrals and counts for its first `count` lanes.
template <class Arch>
void store_lanes(std::size_t first, std::size_t count, packet_out out,
                 xsimd::batch<float, Arch> sum, const typename packet_lanes<Arch>::counts& c) {
    constexpr std::size_t lanes = xsimd::batch<float, Arch>::size;
    alignas(64) float sums[lanes], visits[lanes], read[lanes], passed[lanes];
    sum.store_aligned(sums);
    c.regions.store_aligned(visits);
    c.reads.store_aligned(read);
    c.passes.store_aligned(passed);
    for (std::size_t l = 0; l < count; ++l) {
        if (out.sums) out.sums[first + l] = sums[l];
        if (out.counts)
            out.counts[first + l] = {std::uint32_t(visits[l]), std::uint32_t(read[l]), 0,
                                     std::uint32_t(passed[l])};
    }
}

/// Writes a packet's label lengths (channel sums of packet_channels, lane by lane) for its first
/// `count` lanes.
inline void store_lengths(std::size_t first, std::size_t count, packet_out out,
                          const double* sums) {
    for (std::size_t l = 0; l < count; ++l)
        for (std::uint32_t c = 0; c < out.channels; ++c)
            out.lengths[(first + l) * out.channels + c] = float(sums[l * out.channels + c]);
}

/// Runs a packet walk `walk(sink, counts)` with the sink `out` asks for: label lengths, or (a
/// 3D-DDA's) line integrals by label where it names them, else the path integral, and writes what
/// the packet found for its first `count` lanes.
template <class Arch, attribute A, class Walk>
void packet_into(std::size_t first, std::size_t count, packet_out out, Walk&& walk) {
    typename packet_lanes<Arch>::counts c;
    constexpr std::size_t lanes = xsimd::batch<float, Arch>::size;
    if (out.channel_of) {
        std::vector<double> sums(lanes * out.channels, 0.0);
        packet_label_integrals<Arch, A> sink;
        sink.channel_of = out.channel_of;
        sink.channels = out.channels;
        sink.sums = sums.data();
        walk(sink, c);
        sink.close(xsimd::batch_bool<float, Arch>(true));
        store_lengths(first, count, out, sums.data());
    } else if (out.lengths) {
        std::vector<double> sums(lanes * out.channels, 0.0);
        packet_channels<Arch> sink;
        sink.channels = out.channels;
        sink.sums = sums.data();
        walk(sink, c);
        sink.close(xsimd::batch_bool<float, Arch>(true));
        store_lengths(first, count, out, sums.data());
    } else {
        packet_sum<Arch, A> sink;
        walk(sink, c);
        store_lanes<Arch>(first, count, out, sink.sum, c);
    }
}

/// Walks the rays `inside[0..insides)` of a packet (lanes past `first`) with the scalar walk, in
/// double from their float records, writing what `out` asks for.
template <class Structure>
void walk_lanes_apart(const Structure& s, const shell_ray_record* records, std::size_t first,
                      const std::size_t* inside, std::size_t insides, packet_out out) {
    using A = typename Structure::attribute_type;
    for (std::size_t i = 0; i < insides; ++i) {
        const std::size_t ray = first + inside[i];
        const walk_start start = start_of(s.grid, records[ray]);
        if (out.lengths) {
            label_length q(out.channels);
            count_walk(s, start, q);
            const std::vector<double> sums = q.totals();
            for (std::uint32_t k = 0; k < out.channels; ++k)
                out.lengths[ray * out.channels + k] = float(sums[k]);
            continue;
        }
        path_integral<A> q;
        const shell_walk_counts counts = count_walk(s, start, q);
        if (out.sums) out.sums[ray] = float(q.sum);
        if (out.counts) out.counts[ray] = counts;
    }
}

/// Walks rays [first, first + lanes) of `records` through a DDA grid as one packet: the 3D-DDA's
/// loop of shell/device/walks.h (the scalar walk's and the OpenCL kernels' text) over lanes. For
/// label lengths a ray that starts inside the grid is walked apart, by the scalar walk, as Shell's
/// packets walk it: every structure then adds its lengths in the same precision, bit for bit.
template <class Arch, attribute A>
void dda_packet(const dda_structure<A>& s, const shell_ray_record* records, std::size_t first,
                std::size_t count, packet_out out) {
    const index3 n = s.grid.dims;
    std::size_t inside[xsimd::batch<float, Arch>::size];
    std::size_t insides = 0;
    lane_rays<Arch> r =
        lanes_of<Arch>(s.grid, records, first, count, [&](std::size_t l, const walk_start& start) {
            if (!out.lengths || out.channel_of || start.entry.status != SHELL_ENTRY_INSIDE)
                return true;
            inside[insides++] = l;
            return false;
        });
    packet_into<Arch, A>(first, count, out, [&](auto& sink, auto& c) {
        dda_walk_loop<packet_lanes<Arch>>(s.values.data(), r.o, r.d, r.inv, r.voxel, r.t, r.t_end,
                                          r.active, n[0], n[1], n[2], &sink, &c);
    });
    walk_lanes_apart(s, records, first, inside, insides, out);
}

/// Walks rays [first, first + lanes) of `records` through a Shell structure as one packet:
/// Shell's loop of shell/device/walks.h in layout L over lanes, one gather per unit field. A
/// lane whose ray starts inside the grid is walked by the scalar walk instead: its point location
/// is a loop of its own length per lane (shell_locate), and DRR rays, which start at a source
/// outside the volume, never need it.
template <class Arch, attribute A, class L>
void shell_packet(const shell_structure<A, L>& s, const shell_ray_record* records,
                  std::size_t first, std::size_t count, packet_out out) {
    using P = packet_lanes<Arch>;
    constexpr std::size_t lanes = xsimd::batch<float, Arch>::size;
    if (out.channel_of)
        throw std::logic_error("line integrals by voxel label walk a 3D-DDA, not a Shell");
    const index3 n = s.grid.dims;
    alignas(64) std::int32_t entry[lanes] = {};
    std::size_t inside[lanes];
    std::size_t insides = 0;
    lane_rays<Arch> r =
        lanes_of<Arch>(s.grid, records, first, count, [&](std::size_t l, const walk_start& start) {
            const shell_entry& e = start.entry;
            if (e.status == SHELL_ENTRY_INSIDE) {
                inside[insides++] = l;
                return false;
            }
            entry[l] = std::int32_t(shell_entry_offset(e.face, e.x, e.y, e.z, n[0], n[1], n[2]));
            return true;
        });
    const typename P::unit u =
        P::template read_unit<L>(s.units.data(), P::word::load_aligned(entry), r.active);
    packet_into<Arch, A>(first, count, out, [&](auto& sink, auto& c) {
        P::count(&c.reads, r.active); // the entry table's read
        if (shell_walk_loop<L, P>(s.units.data(), r.o, r.d, r.inv, u, r.voxel, r.t, r.t_end,
                                  r.active, shell_step_bound(n[0], n[1], n[2]), &sink, &c) &
            SHELL_FLAG_STEP_BOUND)
            throw std::logic_error("Shell walk exceeded its step bound");
    });
    walk_lanes_apart(s, records, first, inside, insides, out);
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

/// The structures that have a packet walk, for the built-in attributes, as List<...>: the 3D-DDA
/// and Shell in every layout (shell::layouts).
template <template <class...> class List, class Layouts = layouts>
struct packet_structures_of;
template <template <class...> class List, class... L>
struct packet_structures_of<List, layout_list<L...>> {
    using type = List<dda_structure<density>, dda_structure<label>, shell_structure<density, L>...,
                      shell_structure<label, L>...>;
};
template <template <class...> class List>
using packet_structures = typename packet_structures_of<List>::type;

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

} // namespace shell::simd
