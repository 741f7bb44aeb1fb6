/// Checks of a scene's walks (Shell, Kd-rope, 3D-DDA) against the oracle, with doctest assertions.
#pragma once

#include "shell/testing/scenes.hpp"

#include "shell/backends/scalar.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/device/records.h"

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <string>
#include <type_traits>

namespace shell::testing {

/// Error bound of a float walk against a double oracle: relative to the integral of magnitudes.
inline constexpr double lossless_tolerance = 1e-5;

/// The ray a backend walks, as the oracle is to judge it, and the factor from the oracle's lengths
/// to the backend's world lengths.
struct judged_ray {
    oracle::ray ray;
    double scale = 1.0;
};

/// What every backend policy shares: a check places the structure on the backend
/// (`Policy::place`, a model of shell::backend) and asks it through that interface only.
template <class Policy>
struct through_backend {
    template <class Structure>
    static std::vector<float> path_integrals(const Structure& s, std::span<const ray> rays) {
        return Policy::place(s).path_integrals(rays);
    }
    template <class Structure>
    static std::vector<std::vector<region_segment>> region_lists(const Structure& s,
                                                                 std::span<const ray> rays) {
        return Policy::place(s).region_lists(rays);
    }
    template <class Structure>
    static std::vector<shell_walk_counts> walk_counts(const Structure& s,
                                                      std::span<const ray> rays) {
        return Policy::place(s).walk_counts(rays);
    }
    template <class Structure>
    static std::vector<float> label_lengths(const Structure& s, std::span<const ray> rays,
                                            std::uint32_t channels) {
        return Policy::place(s).label_lengths(rays, channels);
    }
};

/// The scalar backend as a policy of the checks; other backends provide the same members.
/// `tolerance` bounds a path integral's error relative to the integral of magnitudes,
/// `t_tolerance` a region list's parameters relative to 1 + |t|, `sliver` the shortest segment (in
/// voxels) a region list must agree on. `oracle_grid` and `judged` say
/// which ray the backend really walks: the scalar backend walks the world ray as given.
struct scalar_backend : through_backend<scalar_backend> {
    static constexpr const char* name = "scalar";
    static constexpr double tolerance = lossless_tolerance;
    static constexpr double t_tolerance = 1e-9;
    static constexpr double sliver = 1e-3;
    static oracle::raw_grid oracle_grid(const volume<float>& v) { return raw(v); }
    static judged_ray judged(const grid&, const ray& r) { return {to_oracle(r), 1.0}; }
    template <class Structure>
    static scalar::resident<Structure> place(const Structure& s) {
        return scalar::resident<Structure>(s);
    }
};

/// What a float walk takes (an OpenCL device, the SIMD backend): float rays in index space,
/// judged as such.
struct float_walks {
    /// Each boundary parameter carries a float rounding of the index-space ray.
    static constexpr double tolerance = 1e-4;
    static constexpr double t_tolerance = 1e-5;
    static constexpr double sliver = 1e-2;

    /// The oracle judges the ray as the walk takes it, in float index space (see
    /// float_record): on a grid whose world coordinates are index coordinates, so that
    /// a ray the walk sees exactly on a lattice plane is exactly on it for the oracle too.
    static oracle::raw_grid oracle_grid(const volume<float>& v) {
        return {{v.grid.dims[0], v.grid.dims[1], v.grid.dims[2]},
                {1.0, 1.0, 1.0},
                {0.5, 0.5, 0.5},
                v.values};
    }
    static judged_ray judged(const grid& g, const ray& r) {
        const shell_ray_record d = float_record(g, r);
        double index_length = 0.0, world_length = 0.0;
        for (int a = 0; a < 3; ++a) {
            index_length += double(d.direction[a]) * d.direction[a];
            world_length += double(d.direction[a]) * g.spacing[a] * d.direction[a] * g.spacing[a];
        }
        return {{{d.origin[0], d.origin[1], d.origin[2]},
                 {d.direction[0], d.direction[1], d.direction[2]},
                 d.t_min,
                 d.t_max},
                std::sqrt(world_length / index_length)};
    }

    /// A structure and rays as the float walk takes them, for the scalar backend to walk the same:
    /// the structure over a grid whose world is index space, the rays as their float records,
    /// and each ray's factor from index lengths to world lengths.
    template <class Structure>
    struct walked {
        Structure structure;
        std::vector<ray> rays;
        std::vector<double> scale;
    };
    template <class Structure>
    static walked<Structure> as_walked(const Structure& s, std::span<const ray> rays) {
        walked<Structure> w{s, {}, {}};
        w.structure.grid.spacing = {1.0, 1.0, 1.0};
        w.structure.grid.origin = {0.5, 0.5, 0.5};
        for (const ray& r : rays) {
            const judged_ray j = judged(s.grid, r);
            ray index;
            for (int a = 0; a < 3; ++a) {
                index.origin[a] = float(j.ray.origin[a]);
                index.direction[a] = float(j.ray.direction[a]);
            }
            index.t_min = float(j.ray.t_min);
            index.t_max = float(j.ray.t_max);
            w.rays.push_back(index);
            w.scale.push_back(j.scale);
        }
        return w;
    }
};

/// A walk's path integrals equal the oracle's over the partition's piecewise-constant volume
/// (exact for any partition) and, within epsilon x length, over the original volume. epsilon 0
/// means the partition is lossless and both must agree within the relative tolerance; an
/// infinite epsilon (a criterion without a bound) checks the first only.
template <class Backend = scalar_backend, attribute A, class Structure>
void check_path_integrals(const scene<A>& s, const Structure& structure, std::span<const ray> rays,
                          double epsilon) {
    const std::vector<float> shell = Backend::path_integrals(structure, rays);
    const oracle::raw_grid piecewise = Backend::oracle_grid(s.piecewise),
                           original = Backend::oracle_grid(s.original);
    auto scaled = [](oracle::integral in, double scale) {
        return oracle::integral{in.value * scale, in.magnitude * scale, in.length * scale};
    };
    std::size_t failures = 0;
    for (std::size_t i = 0; i < rays.size(); ++i) {
        const judged_ray r = Backend::judged(s.original.grid, rays[i]);
        const oracle::integral exact = scaled(oracle::line_integral(piecewise, r.ray), r.scale);
        const oracle::integral truth = scaled(oracle::line_integral(original, r.ray), r.scale);
        const double float_error = Backend::tolerance * exact.magnitude + 1e-6;
        const bool exact_ok = std::fabs(shell[i] - exact.value) <= float_error;
        const double bound = epsilon * truth.length + Backend::tolerance * truth.magnitude + 1e-6;
        const bool bound_ok = std::isinf(epsilon) || std::fabs(shell[i] - truth.value) <= bound;
        if ((!exact_ok || !bound_ok) && ++failures <= 5) {
            INFO("ray ", i, " origin (", rays[i].origin[0], ",", rays[i].origin[1], ",",
                 rays[i].origin[2], ") direction (", rays[i].direction[0], ",",
                 rays[i].direction[1], ",", rays[i].direction[2], ") t [", rays[i].t_min, ",",
                 rays[i].t_max, "]");
            CHECK(shell[i] == doctest::Approx(exact.value).epsilon(Backend::tolerance));
            CHECK(bound_ok);
        }
    }
    CHECK(failures == 0);
}

/// Per-label chord lengths equal the oracle's (its voxel walk over the label map, each voxel's
/// length added to its label's channel) within the backend's tolerance of the ray's length. Two
/// of the suite's three labels are channels, so the third must count nowhere.
template <class Backend = scalar_backend, class Structure>
void check_label_lengths(const scene<label>& s, const Structure& structure,
                         std::span<const ray> rays) {
    constexpr std::uint32_t channels = 2;
    const std::vector<float> mine = Backend::label_lengths(structure, rays, channels);
    REQUIRE(mine.size() == rays.size() * channels);
    const oracle::raw_grid g = Backend::oracle_grid(s.original);
    std::size_t failures = 0;
    for (std::size_t i = 0; i < rays.size(); ++i) {
        const judged_ray r = Backend::judged(s.original.grid, rays[i]);
        const auto& d = r.ray.direction;
        const double scale = r.scale * std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        double exact[channels] = {0.0, 0.0}, length = 0.0;
        for (const oracle::voxel_segment& v : oracle::voxel_walk(g, r.ray)) {
            const std::size_t at = std::size_t(v.voxel[0]) +
                                   std::size_t(g.dims[0]) * (std::size_t(v.voxel[1]) +
                                                             std::size_t(g.dims[1]) * v.voxel[2]);
            const double l = (v.t_exit - v.t_enter) * scale;
            length += l;
            if (g.values[at] < float(channels)) exact[std::size_t(g.values[at])] += l;
        }
        for (std::uint32_t c = 0; c < channels; ++c)
            if (std::fabs(mine[i * channels + c] - exact[c]) > Backend::tolerance * length + 1e-6 &&
                ++failures <= 5) {
                INFO("ray ", i, " channel ", c);
                CHECK(mine[i * channels + c] == doctest::Approx(exact[c]));
            }
    }
    CHECK(failures == 0);
}

/// A walk's region list in partition region ids: the 3D-DDA's regions are voxels.
template <attribute A, class Structure>
std::vector<region_segment> partition_regions(const scene<A>&, const Structure&,
                                              std::vector<region_segment> list) {
    return list;
}
template <attribute A>
std::vector<region_segment> partition_regions(const scene<A>& s, const dda_structure<A>&,
                                              const std::vector<region_segment>& voxels) {
    std::vector<region_segment> out;
    for (const region_segment& v : voxels) {
        const std::uint32_t id = s.region_of_voxel[v.region];
        if (!out.empty() && out.back().region == id && out.back().t_exit == v.t_enter)
            out.back().t_exit = v.t_exit;
        else
            out.push_back({id, v.t_enter, v.t_exit, v.attribute});
    }
    return out;
}

/// A walk's region lists mapped to regions: the same regions in the same order, with matching
/// intervals. Segments shorter than Backend::sliver voxels are dropped on both sides (a walk may
/// cross an exact edge as two faces with a rounding-sized sliver between them), and one shorter
/// than twice that may be missing on one side.
template <class Backend = scalar_backend, attribute A, class Structure>
void check_region_lists(const scene<A>& s, const Structure& structure, std::span<const ray> rays) {
    const auto lists = Backend::region_lists(structure, rays);
    const oracle::raw_grid original = Backend::oracle_grid(s.original);
    std::size_t failures = 0;
    for (std::size_t i = 0; i < rays.size(); ++i) {
        const shell_index_ray ir = to_index_space(s.original.grid, rays[i]);
        const double index_speed =
            std::sqrt(double(ir.dx) * ir.dx + double(ir.dy) * ir.dy + double(ir.dz) * ir.dz);
        const double sliver = Backend::sliver / index_speed;
        std::vector<region_segment> expected;
        for (const oracle::voxel_segment& v :
             oracle::voxel_walk(original, Backend::judged(s.original.grid, rays[i]).ray)) {
            const std::uint32_t id = s.region_of_voxel[s.original.grid.linear_index(
                int(v.voxel[0]), int(v.voxel[1]), int(v.voxel[2]))];
            if (!expected.empty() && expected.back().region == id)
                expected.back().t_exit = v.t_exit;
            else
                expected.push_back({id, v.t_enter, v.t_exit, 0});
        }
        auto significant = [&](std::vector<region_segment> list) {
            std::vector<region_segment> kept;
            for (const region_segment& seg : list) {
                if (seg.t_exit - seg.t_enter < sliver) continue;
                if (!kept.empty() && kept.back().region == seg.region)
                    kept.back().t_exit = seg.t_exit;
                else
                    kept.push_back(seg);
            }
            return kept;
        };
        const std::vector<region_segment> want = significant(expected),
                                          got = significant(
                                              partition_regions(s, structure, lists[i]));
        // Walk both lists together. A segment under twice the sliver length may be missing on
        // either side (rounding puts it just above the cut on one and below on the other); the
        // next segment's entry may then differ by the skipped length.
        std::size_t k = 0, m = 0;
        double slack = 0.0;
        const double short_segment = 2.0 * sliver;
        while (k < want.size() && m < got.size()) {
            const double tol = Backend::t_tolerance * (1.0 + std::fabs(want[k].t_exit));
            const bool match = want[k].region == got[m].region &&
                               std::fabs(want[k].t_enter - got[m].t_enter) <= tol + slack &&
                               std::fabs(want[k].t_exit - got[m].t_exit) <= tol &&
                               got[m].attribute == A::encode(s.parts.values[got[m].region]);
            if (match) {
                ++k, ++m, slack = 0.0;
            } else if (want[k].t_exit - want[k].t_enter < short_segment) {
                slack += want[k].t_exit - want[k].t_enter, ++k;
            } else if (got[m].t_exit - got[m].t_enter < short_segment) {
                slack += got[m].t_exit - got[m].t_enter, ++m;
            } else {
                break;
            }
        }
        auto only_short_left = [&](const std::vector<region_segment>& list, std::size_t from) {
            for (std::size_t j = from; j < list.size(); ++j)
                if (list[j].t_exit - list[j].t_enter >= short_segment) return false;
            return true;
        };
        const bool same = only_short_left(want, k) && only_short_left(got, m);
        if (!same && ++failures <= 5) {
            auto around = [&](const std::vector<region_segment>& list, std::size_t at) {
                std::string text;
                for (std::size_t j = at > 2 ? at - 2 : 0; j < std::min(list.size(), at + 3); ++j)
                    text += " " + std::to_string(list[j].region) + "[" +
                            std::to_string(list[j].t_enter) + "," + std::to_string(list[j].t_exit) +
                            "]";
                return text;
            };
            INFO("ray ", i, ": segment ", k, " of ", want.size(), " (oracle) and ", m, " of ",
                 got.size(), " (walk) differ; oracle", around(want, k), "  vs walk",
                 around(got, m));
            CHECK(same);
        }
    }
    CHECK(failures == 0);
}

/// Records every visit, zero-length ones included.
struct visit_recorder {
    std::vector<region_visit> visits;
    bool visit(const region_visit& v) {
        visits.push_back(v);
        return true;
    }
    std::size_t result(const ray&) const { return visits.size(); }
};

/// The paper's claim for a Shell walk: one unit per region (one more at most, for the scene's
/// edge), beside its point location's reads, plus one per zero-length pass, which only the faces
/// layouts make.
template <class L>
bool one_read_per_region(std::uint32_t regions, std::uint32_t reads, std::uint32_t located,
                         std::uint32_t passes) {
    if (!L::one_face() && passes) return false;
    reads += located ? 1 : 0;
    return regions == 0 || (reads >= regions + passes && reads <= regions + passes + 1);
}

/// No walk loops or revisits a region, every walk stays within the step bound, a Shell walk
/// keeps one_read_per_region, and the baselines read at least once per region.
template <attribute A, class Structure>
void check_walk_counts(const scene<A>& s, const Structure& structure, std::span<const ray> rays) {
    const std::uint32_t bound = step_bound(s.original.grid);
    std::size_t failures = 0;
    for (const ray& r : rays) {
        visit_recorder q;
        walk_stats stats;
        REQUIRE_NOTHROW(stats = walk(structure, r, q));
        std::vector<std::uint32_t> bases;
        for (const region_visit& v : q.visits) bases.push_back(v.base);
        std::sort(bases.begin(), bases.end());
        const bool distinct = std::adjacent_find(bases.begin(), bases.end()) == bases.end();
        bool counted = stats.regions == q.visits.size() && stats.regions <= bound &&
                       (stats.regions == 0) == (stats.reads + stats.locate_reads == 0);
        if constexpr (is_shell_structure<Structure>) {
            counted = counted && one_read_per_region<typename Structure::layout_type>(
                                     stats.regions, stats.reads, stats.locate_reads, stats.passes);
        } else {
            counted = counted && stats.reads >= stats.regions;
        }
        bool monotone = true;
        for (std::size_t k = 0; k < q.visits.size(); ++k) {
            monotone = monotone && q.visits[k].t_exit >= q.visits[k].t_enter;
            if (k) monotone = monotone && q.visits[k].t_enter == q.visits[k - 1].t_exit;
        }
        if (!(distinct && counted && monotone) && ++failures <= 5) {
            INFO("regions ", stats.regions, " reads ", stats.reads, " passes ", stats.passes,
                 " locate ", stats.locate_reads);
            CHECK(distinct);
            CHECK(counted);
            CHECK(monotone);
        }
    }
    CHECK(failures == 0);
}

/// The scalar backend's path integrals of the rays a backend walks (for a device backend, its own
/// image of structure and rays: Backend::as_walked), to compare the backend with.
template <class Backend, class Structure>
std::vector<float> reference_integrals(const Structure& structure, std::span<const ray> rays) {
    if constexpr (requires { Backend::as_walked(structure, rays); }) {
        const auto w = Backend::as_walked(structure, rays);
        std::vector<float> out = scalar::path_integrals(w.structure, w.rays);
        for (std::size_t i = 0; i < out.size(); ++i) out[i] = float(out[i] * w.scale[i]);
        return out;
    } else {
        return scalar::path_integrals(structure, rays);
    }
}

/// A device backend's instrumented walks count what the scalar walks of the same rays count: the
/// same regions per ray (float and double may split an exact edge crossing differently on a few
/// rays), and for Shell one_read_per_region.
template <class Backend, attribute A, class Structure>
void check_device_counts(const scene<A>& s, const Structure& structure, std::span<const ray> rays) {
    const std::vector<shell_walk_counts> counts = Backend::walk_counts(structure, rays);
    const auto walked = Backend::as_walked(structure, rays);
    const std::uint32_t bound = step_bound(s.original.grid);
    std::size_t different = 0, broken = 0;
    for (std::size_t i = 0; i < rays.size(); ++i) {
        path_integral<A> q;
        const walk_stats host = walk(walked.structure, walked.rays[i], q);
        const shell_walk_counts& c = counts[i];
        different += c.regions != host.regions;
        bool ok = c.regions <= bound && (c.regions == 0) == (c.reads + c.extra_reads == 0);
        if constexpr (is_shell_structure<Structure>)
            ok = ok && one_read_per_region<typename Structure::layout_type>(
                           c.regions, c.reads, c.extra_reads, c.passes);
        if (!ok && ++broken <= 5) {
            INFO("ray ", i, ": device regions ", c.regions, " reads ", c.reads, " extra ",
                 c.extra_reads, "; host regions ", host.regions);
            CHECK(ok);
        }
    }
    CHECK(broken == 0);
    CHECK(different <= rays.size() / 100);
}

/// Every check, for Shell, for the Kd-rope over the scene's split tree where it has one, and for
/// the 3D-DDA over the partition's piecewise-constant volume.
template <attribute A>
void check_all_structures(const scene<A>& s, std::span<const ray> rays, double epsilon) {
    auto check = [&](const char* name, const auto& structure) {
        INFO("structure: ", std::string(name));
        check_path_integrals(s, structure, rays, epsilon);
        check_region_lists(s, structure, rays);
        check_walk_counts(s, structure, rays);
    };
    check("shell", s.structure);
    if (s.tree)
        check("kd-rope", build_kdrope(s.parts, *s.tree));
    else
        MESSAGE("no split tree: the Kd-rope cannot serve this partition");
    check("3d-dda", build_dda<A>(s.piecewise));
}

} // namespace shell::testing
