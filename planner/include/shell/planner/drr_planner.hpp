/// The planner: from a tolerance, the views, a memory limit and a backend's costs, the fastest
/// structure that keeps the tolerance, and the partition that keeps it (docs/design.md §10).
///
/// A tolerance E means: every body ray (exact integral >= body_fraction of its view's largest)
/// within E x I_exact. Kept by construction by default (tolerance_check::certified, certify.hpp):
/// each pixel's certified bound is traced beside it and every body pixel it does not prove is
/// retraced exactly; the partition is calibrated on a lattice of each view's pixels traced exactly
/// so that few need to be. tolerance_check::sampled instead checks the images on random body rays
/// drawn apart from the calibration's, and states the statistical claim that check supports. The
/// structure is chosen by estimated time, from the cost model and the CT's own noise floor: where
/// the noise alone forces regions of about a voxel, the exact DDA is both exact and the fastest,
/// and no partition is built.
#pragma once

#include "shell/accuracy.hpp"
#include "shell/backends/scalar.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/drr.hpp"
#include "shell/named.hpp"
#include "shell/partitioners/bsp.hpp"
#include "shell/planner/certify.hpp"
#include "shell/planner/cost_model.hpp"
#include "shell/planner/samples.hpp"
#include "shell/shell.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <optional>
#include <random>
#include <span>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace shell::planner {

/// How a tolerance is kept.
enum class tolerance_check {
    /// On every body pixel, by construction: a certified bound per pixel, and an exact retrace
    /// of each pixel it does not prove (certify.hpp).
    certified,
    /// On random body rays drawn apart from the calibration's: a statistical claim, stated as
    /// such (sampled_claim), and a refusal when one of them is beyond the tolerance.
    sampled,
};

} // namespace shell::planner

template <>
struct shell::names_of<shell::planner::tolerance_check> {
    static constexpr const char* what = "tolerance check";
    static constexpr std::array<std::pair<planner::tolerance_check, const char*>, 2> table{
        {{planner::tolerance_check::certified, "certified"},
         {planner::tolerance_check::sampled, "sampled"}}};
};

namespace shell::planner {

/// The structures a run may trace through; the planner chooses between the exact DDA and Shell.
enum class structure_kind {
    automatic, ///< the planner's choice
    shell,
    kdrope,
    dda, ///< the exact 3D-DDA over the voxels
};

} // namespace shell::planner

template <>
struct shell::names_of<shell::planner::structure_kind> {
    static constexpr const char* what = "structure";
    static constexpr std::array<std::pair<planner::structure_kind, const char*>, 4> table{
        {{planner::structure_kind::automatic, "auto"},
         {planner::structure_kind::shell, "shell"},
         {planner::structure_kind::kdrope, "kdrope"},
         {planner::structure_kind::dda, "dda"}}};
};

namespace shell::planner {

/// What a run asks of the planner.
struct request {
    double tolerance = 0.0; ///< relative, on body rays; 0: exact
    tolerance_check check = tolerance_check::certified;
    std::uint64_t max_memory = 0;         ///< bytes a structure may take; 0: no limit
    std::size_t samples_per_view = 16384; ///< rays of each view traced exactly to calibrate
    /// Sampled check: random rays of each view traced exactly to verify, drawn from `seed`.
    std::size_t verify_per_view = 4096;
    std::uint64_t seed = 1;
    /// Sampled check: the share of the tolerance the calibration's rays may use, since the rays
    /// between them may be worse. On the head CT at 0.5 % the worst of every body pixel was 1.4x
    /// the sampled rays' worst (docs/results/planner-calibration.md), which 0.8 did not cover.
    double margin = 0.6;
    /// Certified check: the share of the calibration's body rays whose bound may fail to prove
    /// the tolerance (each such pixel of the images is retraced exactly).
    double retrace_share = 0.02;
};

/// The smallest value of a body voxel: body_fraction of the volume's largest.
inline float body_value(const volume<float>& v) {
    return float(body_fraction) * *std::max_element(v.values.begin(), v.values.end());
}

/// One structure's estimated cost for the whole run.
struct estimate {
    std::string structure; ///< dda | shell
    std::string criterion; ///< what it is built with
    std::string layout;    ///< Shell's unit layout (shell/shell_layout.hpp); empty for the DDA
    double build_s = 0.0;
    double trace_s = 0.0;
    double bytes = 0.0;
    bool feasible = true;
    std::string note; ///< why not, or what the estimate rests on

    double total_s() const { return build_s + trace_s; }
};

/// The planner's choice and what it compared.
struct plan {
    structure_kind structure = structure_kind::dda; ///< dda | shell
    std::string layout = "paper"; ///< Shell's: the fastest whose estimate fits --max-memory
    double tolerance = 0.0;
    double dda_steps_per_ray = 0.0;
    double noise_sigma = 0.0; ///< per voxel, in the volume's units
    double noise_floor = 0.0; ///< relative error the noise alone costs a ray (1 sd, p99)
    std::vector<estimate> compared;
    std::string why;
    /// Where the volume is piecewise constant: the lossless BSP the estimate counted, which a
    /// Shell of this plan is built on (lossless: it keeps any tolerance).
    std::shared_ptr<const hierarchical_partition> lossless;
};

namespace detail {

/// A region's largest deviation from its value, in noise standard deviations, where the noise
/// alone sets it (the largest of a few dozen normal voxels).
inline constexpr double noise_deviations = 3.0;

/// For each body ray of the samples: the relative error that replacing its noisy voxels by
/// their regions' values costs it, one standard deviation: sigma sqrt(sum of squared chord
/// lengths through voxels of the body) / I; or, `certified`, the certified bound that costs it:
/// noise_deviations sigma (sum of those chord lengths) / I. Returns the 99th percentile.
inline double noise_floor(const dda_structure<density>& dda, const std::vector<ray_sample>& samples,
                          double sigma, float body_value, bool certified) {
    std::vector<ray> rays;
    std::vector<float> exact;
    for (const ray_sample& s : samples) {
        const float largest = *std::max_element(s.exact.begin(), s.exact.end());
        // At most 512 body rays of each sample: the percentile needs no more.
        std::size_t stride = std::max<std::size_t>(1, s.rays.size() / 512);
        for (std::size_t i = 0; i < s.rays.size(); i += stride)
            if (s.exact[i] >= body_fraction * largest && s.exact[i] > 0.0f) {
                rays.push_back(s.rays[i]);
                exact.push_back(s.exact[i]);
            }
    }
    if (rays.empty() || sigma == 0.0) return 0.0;
    const auto lists = scalar::region_lists(dda, rays);
    std::vector<double> floors;
    for (std::size_t i = 0; i < rays.size(); ++i) {
        const double length = world_length(rays[i]);
        double squares = 0.0, sum = 0.0;
        for (const region_segment& s : lists[i])
            if (density::decode(s.attribute) >= body_value) {
                const double l = (s.t_exit - s.t_enter) * length;
                squares += l * l;
                sum += l;
            }
        floors.push_back((certified ? noise_deviations * sum : std::sqrt(squares)) * sigma /
                         double(exact[i]));
    }
    std::sort(floors.begin(), floors.end());
    return floors[std::min(floors.size() - 1, floors.size() * 99 / 100)];
}

/// At most `each` rays of each sample, for statistics that need no more.
inline std::vector<ray> some_rays(const std::vector<ray_sample>& samples, std::size_t each = 512) {
    std::vector<ray> rays;
    for (const ray_sample& s : samples) {
        const std::size_t stride = std::max<std::size_t>(1, s.rays.size() / each);
        for (std::size_t i = 0; i < s.rays.size(); i += stride) rays.push_back(s.rays[i]);
    }
    return rays;
}

/// The mean number of runs of one value along the sampled rays' voxels (a ray that misses the
/// volume has none), on 128 rays of each sample: a mean, where the region lists of all of them
/// would take a planned DDA run a tenth of its time.
template <attribute A>
double runs_per_ray(const dda_structure<A>& dda, const std::vector<ray_sample>& samples) {
    const std::vector<ray> rays = some_rays(samples, 128);
    if (rays.empty()) return 0.0;
    std::size_t runs = 0;
    for (const auto& list : scalar::region_lists(dda, rays))
        for (std::size_t i = 0; i < list.size(); ++i)
            runs += i == 0 || list[i].attribute != list[i - 1].attribute;
    return double(runs) / double(rays.size());
}

/// The regions the sampled rays cross in a partition, counted: each ray's runs of one region id
/// along its voxels (a box is convex, so a ray crosses it once, in one run).
inline double regions_per_ray(const grid& g, const std::vector<box>& boxes,
                              const std::vector<ray_sample>& samples) {
    dda_structure<label> ids{g, std::vector<std::uint32_t>(g.voxel_count())};
    parallel_for(boxes.size(), [&](std::size_t id) {
        for_each_voxel(boxes[id], [&](const index3& p) {
            ids.values[g.linear_index(p[0], p[1], p[2])] = std::uint32_t(id);
        });
    });
    return runs_per_ray(ids, samples);
}

/// A volume is piecewise constant, and its lossless partition worth counting rather than
/// estimating, where at most this share of its body's x-neighbours differ (a CT's noise: about
/// all of them).
inline constexpr double piecewise_constant = 0.5;

/// Units of a paper-layout shell region of a cube holding `voxels`.
inline double units_per_region(double voxels) {
    const double d = std::cbrt(voxels);
    return std::pow(d + 2.0, 3.0) - voxels;
}

/// Bytes per region of a narrow-layout Shell whose regions hold `voxels`: its compressed cells
/// at 4 bytes and a 16-byte record. The cells, one per face and more where a face has several
/// regions beyond it, were measured at 6.1 per region (1.3 voxels a region), 7.9 (8.8), 9.9 (26)
/// and 15.6 (88) on the lung CT (docs/structure.md): about 6 + 0.9 (sqrt(voxels) - 1).
inline double narrow_bytes_per_region(double voxels) {
    return 4.0 * (6.0 + 0.9 * (std::sqrt(std::max(1.0, voxels)) - 1.0)) + 16.0;
}

inline std::string format(const char* f, double a, double b = 0.0, double c = 0.0) {
    char text[160];
    std::snprintf(text, sizeof text, f, a, b, c);
    return text;
}

/// Sizes a Shell of `regions` regions of `voxels` voxels each in the fastest layout that fits
/// --max-memory: the paper layout, else the narrow one (the smallest), saying so in the note.
inline void size_shell(estimate& shell, double regions, double voxels, std::uint64_t max_memory,
                       const cost_model& costs) {
    shell.layout = "paper";
    shell.bytes = regions * units_per_region(voxels) * 16.0;
    if (max_memory && shell.bytes > double(max_memory)) {
        const double paper = shell.bytes;
        shell.layout = "narrow";
        shell.bytes = regions * narrow_bytes_per_region(voxels);
        shell.note += format("; the paper layout's %.0f MB beyond --max-memory: the narrow "
                             "layout's %.0f MB",
                             paper / 1e6, shell.bytes / 1e6);
    }
    shell.build_s += shell.bytes / 16.0 * costs.shell_build_unit_s;
}

} // namespace detail

/// Chooses between the exact 3D-DDA and a Shell over a BSP partition kept within the tolerance,
/// by the cost model's estimate for `rays` rays in all. Traces nothing but `samples`' rays'
/// region lists.
inline plan choose(const volume<float>& v, const dda_structure<density>& dda,
                   const std::vector<ray_sample>& samples, std::size_t rays, const request& q,
                   const cost_model& costs, const tolerance_model& model = {}) {
    if (!(q.tolerance >= 0.0 && q.tolerance < 1.0))
        throw std::invalid_argument("the tolerance must be at least 0 and below 1");
    plan p;
    p.tolerance = q.tolerance;
    std::vector<ray> all;
    for (const ray_sample& s : samples) all.insert(all.end(), s.rays.begin(), s.rays.end());
    p.dda_steps_per_ray = all.empty() ? 0.0 : scalar::count_walks(dda, all).regions_per_ray();
    const double voxels = double(v.grid.voxel_count());

    estimate exact{"dda",
                   "exact",
                   "",
                   voxels * costs.dda_build_voxel_s,
                   double(rays) * p.dda_steps_per_ray * costs.dda_step_s,
                   voxels * 4.0,
                   true,
                   ""};
    exact.note = detail::format("%.0f voxel steps per ray", p.dda_steps_per_ray);
    if (q.max_memory && exact.bytes > double(q.max_memory)) {
        exact.feasible = false;
        exact.note = "beyond --max-memory";
    }
    p.compared.push_back(exact);

    estimate shell{"shell", "", "", 0.0, 0.0, 0.0, true, ""};
    // The share of x-neighbours that differ, over the volume and over the body (pairs one of
    // which holds at least body_value): a CT's air is uniform once converted to attenuation, its
    // tissue is not.
    std::size_t equal = 0, pairs = 0, body_equal = 0, body_pairs = 0;
    const float body = body_value(v);
    const index3 n = v.grid.dims;
    for (int z = 0; z < n[2]; ++z)
        for (int y = 0; y < n[1]; ++y)
            for (int x = 0; x + 1 < n[0]; ++x, ++pairs) {
                const float a = v.at(x, y, z), b = v.at(x + 1, y, z);
                equal += a == b;
                if (std::max(a, b) >= body) {
                    ++body_pairs;
                    body_equal += a == b;
                }
            }
    const double differ = pairs ? 1.0 - double(equal) / double(pairs) : 1.0;
    const double body_differ = body_pairs ? 1.0 - double(body_equal) / double(body_pairs) : differ;
    const double runs = body_differ <= detail::piecewise_constant || q.tolerance == 0.0
                            ? detail::runs_per_ray(dda, samples)
                            : 0.0;
    shell.criterion = "lossless";
    // What finding out costs at least: the partition, and a crossing per run of one value along
    // each ray (a region holds one value). Where that alone passes the DDA's whole run (a
    // checkerboard of small cells, or few rays), no partition is made.
    const double partition_s = voxels * costs.partition_voxel_s;
    if (body_differ <= detail::piecewise_constant &&
        partition_s + double(rays) * runs * costs.shell_crossing_s >= exact.total_s()) {
        shell.build_s = partition_s;
        shell.trace_s = double(rays) * runs * costs.shell_crossing_s;
        shell.note = detail::format("piecewise constant, but its partition and %.1f runs of one "
                                    "value per ray (at least that many crossings) cost more than "
                                    "the DDA: not partitioned",
                                    runs);
    } else if (body_differ <= detail::piecewise_constant) {
        // A label map, a phantom, a voxelised mesh: its lossless BSP is cheap to make and keeps
        // any tolerance, so it is made and its regions counted, along the sampled rays too,
        // instead of extrapolated from a CT's noise; the job builds on this very partition, so
        // what is left to estimate is the Shell's build and the trace.
        p.lossless = std::make_shared<const hierarchical_partition>(
            partitioners::bsp(partitioners::max_deviation(0.0)).partition_tree(v));
        const double regions = double(p.lossless->boxes.size());
        const double per_ray = detail::regions_per_ray(v.grid, p.lossless->boxes, samples);
        shell.note = detail::format("piecewise constant (%.0f%% of the body's x-neighbours "
                                    "differ): the lossless BSP's %.0f regions, %.1f crossed per "
                                    "ray",
                                    100.0 * body_differ, regions, per_ray);
        detail::size_shell(shell, regions, voxels / regions, q.max_memory, costs);
        shell.trace_s = double(rays) * per_ray * costs.shell_crossing_s;
    } else if (q.tolerance == 0.0) {
        // Lossless: a ray crosses at least one region per run of one value along it, and the
        // BSP's cuts about double that; regions number about the voxels that differ from their
        // x-neighbour. A CT's noise makes both nearly every voxel.
        const double per_ray = std::min(p.dda_steps_per_ray, 2.0 * runs);
        const double regions = std::max(1.0, voxels * differ);
        shell.criterion = "lossless";
        shell.note = detail::format("%.0f runs of one value per ray, %.0f%% of x-neighbours "
                                    "differ: about %.0f regions per ray",
                                    runs, 100.0 * differ, per_ray);
        shell.build_s = voxels * costs.partition_voxel_s;
        detail::size_shell(shell, regions, voxels / regions, q.max_memory, costs);
        shell.trace_s = double(rays) * per_ray * costs.shell_crossing_s;
    } else {
        const float body = body_value(v);
        p.noise_sigma = noise_sigma(v, body);
        const bool certified = q.check == tolerance_check::certified;
        p.noise_floor = detail::noise_floor(dda, samples, p.noise_sigma, body, certified);
        const double x = p.noise_floor > 0.0 ? q.tolerance / p.noise_floor : 1e9;
        shell.criterion = std::string("max-deviation, calibrated, ") + shell::name(q.check);
        if (!model.feasible(x)) {
            shell.feasible = false;
            shell.note = detail::format("the CT's noise alone costs a ray %.2f%% (1 sd, p99): a "
                                        "tolerance of %.2f%% leaves regions of about a voxel",
                                        100.0 * p.noise_floor, 100.0 * q.tolerance);
        } else {
            const double per_ray = model.crossing_fraction(x) * p.dda_steps_per_ray;
            const double per_region = model.voxels_per_region(x);
            shell.note = detail::format("tolerance %.1fx the noise floor: about %.0f regions per "
                                        "ray, %.1f voxels per region",
                                        x, per_ray, per_region);
            // A calibration partitions about twice; the Shell is built once, and a certified
            // check builds and walks its bound's Shell beside it.
            shell.build_s = 2.0 * voxels * costs.partition_voxel_s;
            detail::size_shell(shell, voxels / per_region, per_region, q.max_memory, costs);
            const double walks = certified ? 2.0 : 1.0;
            shell.trace_s = walks * double(rays) * per_ray * costs.shell_crossing_s;
            if (certified) {
                shell.build_s += shell.bytes / 16.0 * costs.shell_build_unit_s;
                shell.bytes *= 2.0;
                shell.note += "; the certified bound walks the regions twice";
            }
        }
    }
    if (shell.feasible && q.max_memory && shell.bytes > double(q.max_memory)) {
        shell.feasible = false;
        shell.note += "; beyond --max-memory";
    }
    p.compared.push_back(shell);
    if (!shell.layout.empty()) p.layout = shell.layout;

    const bool use_shell = shell.feasible && (!exact.feasible || shell.total_s() < exact.total_s());
    p.structure = use_shell ? structure_kind::shell : structure_kind::dda;
    if (!use_shell && !exact.feasible)
        throw std::invalid_argument("no structure fits --max-memory: the exact DDA needs " +
                                    detail::format("%.0f bytes", exact.bytes));
    if (use_shell) {
        p.why = "shell (" + shell.criterion + ", " + shell.layout + " layout)" +
                detail::format(": estimated %.2f s against the exact DDA's %.2f s", shell.total_s(),
                               exact.total_s());
    } else if (!shell.feasible) {
        p.why = "the exact 3D-DDA: " + shell.note;
    } else {
        p.why = detail::format("the exact 3D-DDA: estimated %.2f s against Shell's %.2f s",
                               exact.total_s(), shell.total_s());
    }
    return p;
}

/// A partition found to keep a tolerance on the samples, and the error it left there.
struct calibrated_partition {
    hierarchical_partition regions;
    shell::partition<density> parts;
    std::vector<float> deviations; ///< each region's largest |voxel - value| (certify.hpp)
    double max_deviation = 0.0;
    ray_error error; ///< on the samples
    /// The share of the samples' body rays whose certified bound does not prove the tolerance.
    double unproved = 0.0;
    /// The certified bound over the tolerance allowed, at the retrace_share-th quantile from the
    /// top of the samples' body rays: at most 1 where no more than that share is retraced.
    double bound_score = 0.0;
    bool held = false;  ///< whether it keeps the tolerance as the request checks it
    int partitions = 0; ///< partitions tried
};

/// Where the calibration starts: a max-deviation of 2 E times the body's mean value (sampled),
/// or of E / 4 times it (certified: a bound sums deviations that a sampled error lets cancel).
inline double starting_deviation(const volume<float>& v, double tolerance,
                                 tolerance_check check = tolerance_check::sampled) {
    const float lowest = body_value(v);
    double sum = 0.0;
    std::size_t body = 0;
    for (const float x : v.values)
        if (x >= lowest) sum += x, ++body;
    const double share = check == tolerance_check::certified ? 0.25 : 2.0;
    return body ? share * tolerance * sum / double(body) : 0.0;
}

/// The BSP max-deviation partition at `epsilon`, its samples' error and their certified bounds.
/// The samples are traced through the volume with every voxel set to its region's value (and to
/// its region's deviation, for the bounds), by the DDA: what any structure over the partition
/// returns, up to rounding.
inline calibrated_partition partition_at(const volume<float>& v,
                                         const std::vector<ray_sample>& samples, double epsilon,
                                         const request& q) {
    calibrated_partition c;
    c.max_deviation = epsilon;
    c.regions = partitioners::bsp(partitioners::max_deviation(epsilon)).partition_tree(v);
    c.parts = make_partition<density>(v, c.regions.boxes);
    c.deviations = region_deviations(v, c.parts);
    const dda_structure<density> through = build_dda(painted(c.parts, c.parts.values));
    const dda_structure<density> bounds = build_dda(painted(c.parts, c.deviations));
    std::vector<std::vector<float>> traced;
    std::vector<double> scores; // bound_ratio per body ray: above 1 is unproved
    for (const ray_sample& s : samples) {
        traced.push_back(scalar::path_integrals(through, s.rays));
        const std::vector<float> bound = scalar::path_integrals(bounds, s.rays);
        const float largest = *std::max_element(s.exact.begin(), s.exact.end());
        for (std::size_t i = 0; i < s.rays.size(); ++i)
            if (s.exact[i] >= body_fraction * largest)
                scores.push_back(bound_ratio(traced.back()[i], bound[i], q.tolerance));
    }
    c.error = sample_error(samples, traced);
    if (!scores.empty()) {
        c.unproved =
            double(std::count_if(scores.begin(), scores.end(), [](double r) { return r > 1.0; })) /
            double(scores.size());
        const auto at =
            scores.begin() + std::ptrdiff_t((1.0 - q.retrace_share) * double(scores.size() - 1));
        std::nth_element(scores.begin(), at, scores.end());
        c.bound_score = *at;
    }
    c.held = q.check == tolerance_check::certified ? c.bound_score <= 1.0
                                                   : c.error.worst <= q.margin * q.tolerance;
    return c;
}

/// The coarsest BSP max-deviation partition found in a few tries that keeps the tolerance as the
/// request checks it, starting from `start`. Sampled: its calibration rays keep margin x
/// tolerance (their error grows about as epsilon^0.7). Certified: the bounds of all but
/// retrace_share of its calibration's body rays prove the tolerance (they grow about as
/// epsilon). Steps by that score until one partition holds and one breaks, then bisects between
/// them; stops once a partition that holds uses 60 % of what is allowed, the two bounds are
/// within 30 %, or after six partitions. If none holds: certified, the finest tried (the images
/// stay within the tolerance, by more retracing); sampled, throws with the numbers.
inline calibrated_partition calibrate(const volume<float>& v,
                                      const std::vector<ray_sample>& samples, const request& q,
                                      double start) {
    const bool certified = q.check == tolerance_check::certified;
    std::optional<calibrated_partition> held, broke;
    double epsilon = start;
    int tries = 0;
    while (tries < 6) {
        calibrated_partition c = partition_at(v, samples, epsilon, q);
        ++tries;
        // What is used of what is allowed: held at most 1.
        const double score = certified ? c.bound_score : c.error.worst / (q.margin * q.tolerance);
        const double step = std::pow(0.85 / std::max(score, 1e-12), certified ? 1.0 : 1.0 / 0.7);
        if (c.held) {
            const bool close = score >= 0.6 || score == 0.0;
            held = std::move(c);
            if (close) break;
        } else {
            broke = std::move(c);
        }
        if (held && broke) {
            if (broke->max_deviation < 1.3 * held->max_deviation) break;
            epsilon = std::sqrt(held->max_deviation * broke->max_deviation);
        } else {
            epsilon *= std::clamp(step, 0.1, 4.0);
        }
    }
    if (!held && certified) {
        broke->partitions = tries;
        return std::move(*broke);
    }
    if (!held)
        throw std::runtime_error(detail::format("no partition kept the tolerance %.3g on the "
                                                "sampled rays: the finest tried (max deviation "
                                                "%.3g) left them %.3g off",
                                                q.tolerance, broke->max_deviation,
                                                broke->error.worst));
    held->partitions = tries;
    return std::move(*held);
}

/// After the build: whether the exact DDA traces a ray faster than a Shell whose measured
/// regions per ray are `shell_regions_per_ray` (the estimate that chose Shell may have hoped for
/// fewer), walked `walks` times a ray (twice under a certified check: the bound's walk) with a
/// share `retraced` of the rays traced again through the DDA.
inline bool dda_faster(const plan& p, double shell_regions_per_ray, const cost_model& costs,
                       double walks = 1.0, double retraced = 0.0) {
    const double dda = p.dda_steps_per_ray * costs.dda_step_s;
    return dda < walks * shell_regions_per_ray * costs.shell_crossing_s + retraced * dda;
}

/// Measures the built Shell's regions per ray on the samples and turns the plan to the exact DDA
/// where that traces the run faster after all, saying so (`walks` and `retraced` as dda_faster).
template <class Structure>
void recheck(plan& p, const Structure& built, const std::vector<ray_sample>& samples,
             const cost_model& costs, double walks = 1.0, double retraced = 0.0) {
    const double per_ray = scalar::count_walks(built, detail::some_rays(samples)).regions_per_ray();
    if (!dda_faster(p, per_ray, costs, walks, retraced)) return;
    p.structure = structure_kind::dda;
    p.why = detail::format("the exact 3D-DDA: the Shell built crosses %.0f regions per ray against "
                           "the DDA's %.0f voxel steps, slower to trace",
                           per_ray, p.dda_steps_per_ray);
    if (walks > 1.0)
        p.why += detail::format(" with its certified bound (%.0f walks a ray, %.1f%% of the rays "
                                "retraced exactly)",
                                walks, 100.0 * retraced);
}

} // namespace shell::planner
