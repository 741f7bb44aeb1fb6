/// The SIMD backend: float walks over packets of rays (8 lanes on AVX2, 16 on AVX-512), packets
/// handed out to every CPU core in chunks (shell/parallel.hpp).
///
///     auto cpu = shell::simd::resident(structure);   // on the ISA this translation unit targets
///     std::vector<float> drr = cpu.path_integrals(rays);
///
/// Each ray is taken to index space in double and rounded once to float (float_record), as the
/// OpenCL kernels take it. Path integrals, walk counts and label lengths through the 3D-DDA and
/// Shell (every layout) walk a whole packet at once: the walk loops of shell/device/walks.h, the
/// scalar walk's and the OpenCL kernels' text, over xsimd batches
/// (shell/backends/simd/packets.hpp). The other queries (region lists, first hits), the Kd-rope
/// and rays that start inside a Shell's grid (and, for label lengths, a DDA's) walk each ray with
/// the scalar walk, in double, over the same float record, so that every query agrees with the
/// float conformance tolerances.
///
/// The packet walks are templates over the xsimd architecture: by default a resident's run on the
/// instruction set its translation unit is compiled for; a program built for a baseline ISA picks
/// a wider one at run time from a translation unit compiled for it (packet_walks::on<Arch>;
/// shell/pipeline/simd_dispatch.hpp does), which links nothing.
#pragma once

#include "shell/backend.hpp"
#include "shell/backends/simd/packets.hpp"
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

    /// Per-label chord lengths, `channels` per ray, in world units: as packets where the structure
    /// has a packet walk, else ray by ray (in double, from each ray's float record, as region
    /// lists do).
    std::vector<float> label_lengths(std::span<const ray> rays, std::uint32_t channels) const {
        std::vector<float> out(rays.size() * channels);
        if (walk_.walk && channels > 0) {
            const std::vector<shell_ray_record> records = records_of(rays);
            packets(records, {nullptr, nullptr, out.data(), channels});
            scale_channels(rays, out, channels);
            return out;
        }
        return flattened(per_ray(rays, label_length(channels)), channels);
    }

    /// Over a 3D-DDA: per ray, `channels` line integrals by label (shell::voxel_label_integral;
    /// one channel per voxel in `channel_of`), ray-major, in world units: as packets, else ray by
    /// ray.
    std::vector<float> label_integrals(std::span<const ray> rays,
                                       std::span<const std::uint32_t> channel_of,
                                       std::uint32_t channels) const requires is_dda<Structure> {
        require_voxel_channels(channel_of.size(), structure_->values.size());
        if (!walk_.walk || channels == 0)
            return flattened(per_ray(rays, voxel_label_integral<typename Structure::attribute_type>(
                                               channel_of.data(), channels)),
                             channels);
        std::vector<float> out(rays.size() * channels);
        const std::vector<shell_ray_record> records = records_of(rays);
        // The channels as lanes gather them; every one is below 2^31 (a channel volume's).
        packets(records, {nullptr, nullptr, out.data(), channels,
                          reinterpret_cast<const std::int32_t*>(channel_of.data())});
        scale_channels(rays, out, channels);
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
        return totals_of<Structure>(walk_counts(rays));
    }

  private:
    /// Packets' channels are in the ray's parameter: each ray's world length scales its own once.
    static void scale_channels(std::span<const ray> rays, std::vector<float>& out,
                               std::uint32_t channels) {
        parallel_for(
            rays.size(),
            [&](std::size_t i) {
                const double length = world_length(rays[i]);
                for (std::uint32_t c = 0; c < channels; ++c)
                    out[i * channels + c] = float(double(out[i * channels + c]) * length);
            },
            ray_chunk);
    }
    /// Per-ray channel vectors, ray-major in one.
    static std::vector<float> flattened(const std::vector<std::vector<float>>& per,
                                        std::uint32_t channels) {
        std::vector<float> out(per.size() * channels);
        parallel_for(
            per.size(),
            [&](std::size_t i) {
                std::copy(per[i].begin(), per[i].end(), out.begin() + std::ptrdiff_t(i * channels));
            },
            ray_chunk);
        return out;
    }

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

    std::shared_ptr<const Structure> structure_;
    packet_walk<Structure> walk_;
};

template <class Structure>
resident(std::shared_ptr<Structure>) -> resident<std::remove_const_t<Structure>>;

static_assert(backend<resident<dda_structure<density>>>);
static_assert(backend<resident<shell_structure<density>>>);

} // namespace shell::simd
