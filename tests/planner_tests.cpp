// The tolerance and the planner (shell/planner): the error measure's body rule, the sampling
// lattice, a calibrated partition that keeps its tolerance on every body pixel against the
// independent oracle on adversarial volumes (thin plates and lines of bone along an axis, noise,
// steps), and the planner's choices where the answer is known.
#include "shell/backends/simd.hpp"
#include "shell/hounsfield.hpp"
#include "shell/oracle.hpp"
#include "shell/partitioners/voxels.hpp"
#include "shell/phantom.hpp"
#include "shell/pipeline/job.hpp"
#include "shell/planner/drr_planner.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <numbers>
#include <set>
#include <vector>

using namespace shell;

namespace {

/// A soft-tissue box (attenuation of water) in air, 64 x 48 x 40 voxels of 1.5 x 1.5 x 2 mm.
volume<float> body() {
    grid g;
    g.dims = {64, 48, 40};
    g.spacing = {1.5, 1.5, 2.0};
    g.origin = {-47.25, -35.25, -39.0};
    volume<float> v(g);
    for (int z = 4; z < 36; ++z)
        for (int y = 6; y < 42; ++y)
            for (int x = 5; x < 59; ++x) v.at(x, y, z) = float(mu_water);
    return v;
}

/// Bone (1000 HU above water) where `inside` holds, within the body.
template <class F>
volume<float> with_bone(F inside) {
    volume<float> v = body();
    for (int z = 4; z < 36; ++z)
        for (int y = 6; y < 42; ++y)
            for (int x = 5; x < 59; ++x)
                if (inside(x, y, z)) v.at(x, y, z) = float(2.0 * mu_water);
    return v;
}

/// Views from the four sides about z and one from above, whose central rays graze axis-aligned
/// features: 64 x 64 pixels over 160 mm.
/// `v` with uniform noise of standard deviation `sd` added inside the body.
volume<float> noise(volume<float> v, double sd) {
    for (int z = 4; z < 36; ++z)
        for (int y = 6; y < 42; ++y)
            for (int x = 5; x < 59; ++x)
                v.at(x, y, z) += float(sd * (detail::voxel_hash(x, y, z, 7) - 0.5) * 3.46);
    return v;
}

std::vector<drr_view> views_of(const volume<float>& v) {
    std::vector<drr_view> out;
    for (const vec3& n : {vec3{0, -1, 0}, vec3{1, 0, 0}, vec3{0, 1, 0}, vec3{-1, 0, 0}}) {
        drr_geometry g;
        g.normal = n;
        g.resolution = {64, 64};
        g.size_mm = {160.0, 160.0};
        out.push_back(view_of(g, v.grid));
    }
    drr_geometry top;
    top.normal = {0.0, 0.0, 1.0};
    top.vup = {0.0, 1.0, 0.0};
    top.resolution = {64, 64};
    top.size_mm = {160.0, 160.0};
    out.push_back(view_of(top, v.grid));
    return out;
}

/// The worst relative error of every body pixel of every view against the oracle.
double worst_against_oracle(const volume<float>& v, const std::vector<drr_view>& views,
                            const std::vector<std::vector<float>>& images) {
    const oracle::raw_grid raw{
        {v.grid.dims[0], v.grid.dims[1], v.grid.dims[2]}, v.grid.spacing, v.grid.origin, v.values};
    double worst = 0.0;
    for (std::size_t k = 0; k < views.size(); ++k) {
        const std::vector<ray> rays = drr_rays(views[k]);
        std::vector<float> exact;
        for (const ray& r : rays)
            exact.push_back(
                float(oracle::line_integral(raw, {{r.origin[0], r.origin[1], r.origin[2]},
                                                  {r.direction[0], r.direction[1], r.direction[2]},
                                                  r.t_min,
                                                  r.t_max})
                          .value));
        worst = std::max(worst, relative_error(images[k], exact).worst);
    }
    return worst;
}

} // namespace

TEST_CASE("accuracy: the relative error counts body rays only, and a tolerance needs a body") {
    const std::vector<float> exact{10.0f, 5.0f, 1.0f, 0.5f, 0.0f};
    const std::vector<float> traced{10.5f, 5.0f, 1.2f, 0.9f, 3.0f};
    const ray_error e = relative_error(traced, exact);
    CHECK(e.body_rays == 3); // 10, 5 and 1 reach a tenth of 10; 0.5 and 0 do not
    CHECK(e.rays == 5);
    CHECK(e.worst == doctest::Approx(0.2));
    CHECK(e.mean() == doctest::Approx((0.05 + 0.0 + 0.2) / 3));
    CHECK_THROWS_WITH_AS(relative_error(std::vector<float>{1.0f}, std::vector<float>{-2.0f}),
                         doctest::Contains("positive line integrals"), std::invalid_argument);
    CHECK_THROWS_AS(relative_error(traced, std::vector<float>{1.0f}), std::invalid_argument);
}

TEST_CASE("accuracy: the sampling lattice covers a view evenly, inside it, once per pixel") {
    for (const auto [w, h, n] : {std::array<int, 3>{512, 512, 4096},
                                 {64, 64, 4096},
                                 {1, 1, 10},
                                 {300, 7, 100},
                                 {7, 300, 100}}) {
        const std::vector<std::uint32_t> s = sample_pixels(w, h, std::size_t(n));
        const std::set<std::uint32_t> unique(s.begin(), s.end());
        CHECK(unique.size() == s.size());
        CHECK(!s.empty());
        CHECK(s.size() <= std::max<std::size_t>(std::size_t(n), 1) + std::size_t(w + h));
        for (const std::uint32_t i : s) CHECK(i < std::uint32_t(w * h));
    }
    // A 512^2 view sampled at 4096: every 8th row and column, centred in its cells.
    const std::vector<std::uint32_t> s = sample_pixels(512, 512, 4096);
    CHECK(s.size() == 4096);
    CHECK(s.front() == 4u * 512u + 4u);
    CHECK_THROWS_AS(sample_pixels(0, 4, 10), std::invalid_argument);
}

TEST_CASE("tolerance: a calibrated partition keeps every body pixel within it, by the oracle") {
    struct scene {
        const char* name;
        volume<float> v;
    };
    const std::vector<scene> scenes{
        // A plate one voxel thick in the plane x = 30: the side views' central rays run along it.
        {"thin plate along x", with_bone([](int x, int, int) { return x == 30; })},
        // A plate one voxel thick in z = 20, seen edge-on by the four side views.
        {"thin plate along z", with_bone([](int, int, int z) { return z == 20; })},
        // Lines of bone along each axis.
        {"lines along the axes", with_bone([](int x, int y, int z) {
             return (y == 24 && z == 20) || (x == 32 && z == 12) || (x == 16 && y == 30);
         })},
        // Steps: slabs of three attenuations.
        {"steps", with_bone([](int x, int, int z) { return x > 20 && (x < 40 || z > 25); })},
        // Noise of 2 % of water over a plate.
        {"noise over a plate",
         noise(with_bone([](int, int y, int) { return y == 20; }), 0.02 * mu_water)},
    };
    for (const scene& s : scenes)
        for (const double tolerance : {0.01, 0.002}) {
            CAPTURE(s.name);
            CAPTURE(tolerance);
            const std::vector<drr_view> views = views_of(s.v);
            pipeline::request q;
            q.structure = pipeline::structure_kind::shell;
            q.tolerance = tolerance;
            q.samples_per_view = 512; // every third row and column: most pixels are not sampled
            const pipeline::drr_result r = pipeline::drrs(s.v, views, q);
            CHECK(r.chosen.regions < s.v.grid.voxel_count()); // a partition, not the voxels
            CHECK(r.chosen.error.worst <= tolerance);
            CHECK(r.chosen.error.body_rays > 0);
            CHECK(worst_against_oracle(s.v, views, r.images) <= tolerance);
        }
}

TEST_CASE("tolerance: certified, a plate between the calibration's rows stays within it") {
    // A plate one slice thick, E to 2E above water, seen edge-on by the side views: a ray inside
    // it is 1.5 E off if the plate is merged into the water. The calibration's lattice (every
    // 8th row) misses most heights, so a partition that holds there merges the plate; the old
    // check, on the same lattice, then passed images 1.4 E off (issue 28). The certified bound
    // catches every such pixel, on every view, and retraces it.
    bool sampled_broke = false;
    for (const double tolerance : {0.01, 0.005})
        for (const int height : {13, 17, 22, 26}) {
            CAPTURE(tolerance);
            CAPTURE(height);
            volume<float> v = body();
            for (int y = 6; y < 42; ++y)
                for (int x = 5; x < 59; ++x) v.at(x, y, height) *= float(1.0 + 1.5 * tolerance);
            const std::vector<drr_view> views = views_of(v);
            pipeline::request q;
            q.structure = pipeline::structure_kind::shell;
            q.tolerance = tolerance;
            q.samples_per_view = 64;
            const pipeline::drr_result r = pipeline::drrs(v, views, q);
            const planner::certification& c = r.chosen.certificate;
            CHECK(r.chosen.bounded);
            CHECK(r.chosen.regions < v.grid.voxel_count());
            CHECK(c.pixels == views.size() * 64 * 64);
            CHECK(c.candidates > 0);
            CHECK(c.worst_bound <= tolerance);
            CHECK(worst_against_oracle(v, views, r.images) <= tolerance);
            // The same partition checked by sampling only: its random rays may find the plate
            // (and the run is refused), or not (and pixels beyond the tolerance are written).
            q.check = planner::tolerance_check::sampled;
            try {
                const pipeline::drr_result sampled = pipeline::drrs(v, views, q);
                CHECK(!sampled.chosen.bounded);
                sampled_broke |= worst_against_oracle(v, views, sampled.images) > tolerance;
            } catch (const std::runtime_error& e) {
                CHECK(std::string(e.what()).find("beyond the tolerance") != std::string::npos);
                sampled_broke = true;
            }
        }
    // The input is hostile enough: a partition calibrated on the lattice merged the plate.
    CHECK(sampled_broke);
}

TEST_CASE("tolerance: certified, the pixels a coarse partition gets wrong are retraced") {
    // Slabs of +1.5 E in water, and a calibration that lets the bounds of most
    // of its rays fail to prove E (retrace_share 0.9): the partition merges plates, so the
    // pixels through them are up to 1.5 E off and only the retrace keeps the images within E.
    // With certify's retrace (or the bound's proof) broken, the oracle check below fails.
    const double tolerance = 0.01;
    volume<float> plates = body();
    // Slabs three slices thick, so that rows of every side view run inside them, edge-on.
    for (const int base : {9, 19, 29})
        for (int z = base; z < base + 3; ++z)
            for (int y = 6; y < 42; ++y)
                for (int x = 5; x < 59; ++x) plates.at(x, y, z) *= float(1.0 + 1.5 * tolerance);
    // A little noise, so that every partition has deviations to bound and the calibration
    // coarsens it until most of its rays' bounds are spent.
    const volume<float> v = noise(plates, 0.002 * mu_water);
    const std::vector<drr_view> views = views_of(v);
    pipeline::request q;
    q.structure = pipeline::structure_kind::shell;
    q.tolerance = tolerance;
    q.samples_per_view = 256;
    q.retrace_share = 0.9;
    const pipeline::drr_result r = pipeline::drrs(v, views, q);
    REQUIRE(r.chosen.bounded);
    CHECK(r.chosen.regions < v.grid.voxel_count());
    CHECK(r.chosen.certificate.retraced > 0);
    CHECK(worst_against_oracle(v, views, r.images) <= tolerance);
}

TEST_CASE("tolerance: certify retraces exactly the pixels whose bound does not prove it") {
    // Four pixels of one view: far from the tolerance, just within it, just beyond it, and one
    // too faint to be a body pixel whatever its bound.
    std::vector<float> image{10.0f, 10.0f, 10.0f, 0.5f};
    const std::vector<float> bound{0.01f, 0.095f, 0.11f, 0.2f};
    std::vector<ray> rays(4);
    for (std::size_t i = 0; i < rays.size(); ++i) rays[i].origin = {float(i), 0.0f, 0.0f};
    std::vector<std::size_t> asked;
    const planner::tracer exact = [&](std::span<const ray> r) {
        std::vector<float> out;
        for (const ray& x : r) {
            asked.push_back(std::size_t(x.origin[0]));
            out.push_back(-1.0f);
        }
        return out;
    };
    const planner::certification c = planner::certify(image, bound, rays, 0.01, exact);
    CHECK(asked == std::vector<std::size_t>{2});
    CHECK(image == std::vector<float>{10.0f, 10.0f, -1.0f, 0.5f});
    CHECK(c.pixels == 4);
    CHECK(c.candidates == 3);
    CHECK(c.retraced == 1);
    CHECK(c.worst_bound == doctest::Approx(0.095 / 9.905).epsilon(1e-4));
    CHECK(planner::proves(10.0, 0.095, 0.01));
    CHECK(!planner::proves(10.0, 0.11, 0.01));
    // The float rounding allowance: a bound at the tolerance itself proves nothing.
    CHECK(!planner::proves(10.0, 0.099, 0.01));
    CHECK(planner::proves(0.0, 0.0, 0.01)); // exact: no region merged along the ray
    CHECK(!planner::proves(1.0, 1.0, 0.01));
}

TEST_CASE("planner: exact means the DDA on a noisy CT, and its images equal the oracle") {
    const volume<float> ct = [] {
        volume<float> v = thorax_phantom({48, 40, 32});
        to_attenuation(v);
        return v;
    }();
    const std::vector<drr_view> views = views_of(ct);
    const pipeline::drr_result r = pipeline::drrs(ct, views, {});
    CHECK(r.chosen.structure == pipeline::structure_kind::dda);
    CHECK(!r.chosen.measured);
    CHECK(worst_against_oracle(ct, views, r.images) < 1e-5);

    // A tolerance far below the phantom's noise floor leaves no partition worth building.
    pipeline::request tight;
    tight.tolerance = 0.1 * [&] {
        const dda_structure<density> dda = build_dda(ct);
        const auto samples = planner::sample_views(dda, views, 1024);
        planner::request probe;
        probe.tolerance = 0.5;
        return planner::choose(ct, dda, samples, 64 * 64 * 5, probe, planner::scalar_costs())
            .noise_floor;
    }();
    const pipeline::drr_result t = pipeline::drrs(ct, views, tight);
    CHECK(t.chosen.structure == pipeline::structure_kind::dda);
    CHECK(t.chosen.plan.find("noise") != std::string::npos);
}

TEST_CASE("planner: piecewise-constant volumes and many rays make Shell the choice") {
    // Steps without noise: a lossless partition has few regions, so Shell wins on many views.
    const volume<float> steps =
        with_bone([](int x, int, int z) { return x > 20 && (x < 40 || z > 25); });
    const dda_structure<density> dda = build_dda(steps);
    const std::vector<drr_view> views = views_of(steps);
    const auto samples = planner::sample_views(dda, views, 1024);
    const planner::plan p =
        planner::choose(steps, dda, samples, std::size_t(1e9), {}, planner::scalar_costs());
    CHECK(p.structure == planner::structure_kind::shell);
    REQUIRE(p.compared.size() == 2);
    CHECK(p.compared[1].total_s() < p.compared[0].total_s());
    CHECK(p.layout == "paper");
    // A memory limit below the paper layout's estimate: the narrow layout's, explained.
    planner::request limited;
    limited.max_memory = std::uint64_t(p.compared[1].bytes * 0.99);
    const planner::plan narrow =
        planner::choose(steps, dda, samples, std::size_t(1e9), limited, planner::scalar_costs());
    CHECK(narrow.layout == "narrow");
    CHECK(narrow.compared[1].layout == "narrow");
    CHECK(narrow.compared[1].bytes < double(limited.max_memory));
    CHECK(narrow.compared[1].note.find("beyond --max-memory: the narrow layout's") !=
          std::string::npos);
    // Below that too but above the DDA's: the DDA.
    limited.max_memory = std::uint64_t(p.compared[0].bytes * 1.01);
    if (narrow.compared[1].bytes > double(limited.max_memory)) {
        const planner::plan m = planner::choose(steps, dda, samples, std::size_t(1e9), limited,
                                                planner::scalar_costs());
        CHECK(m.structure == planner::structure_kind::dda);
    }
    // Exact through Shell: the lossless BSP's images equal the oracle, in the paper layout and
    // in a smaller one a memory limit below the paper layout's bytes asks for.
    pipeline::request exact;
    exact.structure = pipeline::structure_kind::shell;
    exact.partitioner = pipeline::partitioner_kind::bsp;
    const pipeline::drr_result r = pipeline::drrs(steps, views, exact);
    CHECK(r.chosen.layout == "paper");
    CHECK(r.chosen.regions < steps.grid.voxel_count() / 100);
    CHECK(worst_against_oracle(steps, views, r.images) < 1e-5);
    exact.max_memory = r.chosen.structure_bytes - 1;
    const pipeline::drr_result smaller = pipeline::drrs(steps, views, exact);
    CHECK(smaller.chosen.layout != "paper");
    CHECK(smaller.chosen.structure_bytes <= exact.max_memory);
    CHECK(worst_against_oracle(steps, views, smaller.images) < 1e-5);
    // Out-of-range tolerances are refused.
    pipeline::request bad;
    bad.tolerance = 1.5;
    CHECK_THROWS_AS(pipeline::drrs(steps, views, bad), std::invalid_argument);
    bad.tolerance = -0.1;
    CHECK_THROWS_AS(pipeline::drrs(steps, views, bad), std::invalid_argument);
}

TEST_CASE("planner: a piecewise-constant volume is counted, not extrapolated, at any tolerance") {
    // Checkerboards in the body, no noise: at a tolerance the old estimate, extrapolated from a
    // CT's noise floor (0 here), expected almost no regions, and at 0 it guessed from the runs.
    const auto board = [](int cell) {
        return with_bone(
            [cell](int x, int y, int z) { return (x / cell + y / cell + z / cell) % 2 == 0; });
    };
    const volume<float> fine = board(3), coarse = board(12);
    const std::vector<drr_view> views = views_of(fine);
    for (double tolerance : {0.0, 0.05}) {
        CAPTURE(tolerance);
        planner::request q;
        q.tolerance = tolerance;
        // Cells of 3: a run of one value per 3 voxel steps, each crossing dearer than 3 steps on
        // the scalar backend: the DDA, with no partition made.
        const dda_structure<density> fine_dda = build_dda(fine);
        const auto fine_samples = planner::sample_views(fine_dda, views, 1024);
        const planner::plan f = planner::choose(fine, fine_dda, fine_samples, std::size_t(1e9), q,
                                                planner::scalar_costs());
        CHECK(f.structure == planner::structure_kind::dda);
        CHECK_FALSE(f.lossless);
        CHECK(f.compared[1].note.find("not partitioned") != std::string::npos);
        // Cells of 12: the lossless BSP made and counted. Its regions are the BSP's; its
        // crossings per ray those a Shell over them walks on the same rays.
        const dda_structure<density> dda = build_dda(coarse);
        const auto samples = planner::sample_views(dda, views, 1024);
        const planner::plan p =
            planner::choose(coarse, dda, samples, std::size_t(1e9), q, planner::scalar_costs());
        REQUIRE(p.lossless);
        CHECK(p.structure == planner::structure_kind::shell);
        const hierarchical_partition bsp =
            partitioners::bsp(partitioners::max_deviation(0.0)).partition_tree(coarse);
        CHECK(p.lossless->boxes.size() == bsp.boxes.size());
        const auto shell = build_shell(make_partition<density>(coarse, bsp.boxes));
        const double walked =
            scalar::count_walks(shell, planner::detail::some_rays(samples, 128)).regions_per_ray();
        const double counted = planner::detail::regions_per_ray(coarse.grid, bsp.boxes, samples);
        CHECK(counted == doctest::Approx(walked).epsilon(0.02));
        const double estimated =
            p.compared[1].trace_s / (1e9 * planner::scalar_costs().shell_crossing_s);
        CHECK(estimated == doctest::Approx(counted).epsilon(1e-9));
    }
    // Through the pipeline at a tolerance, planned for many rays: the fine board on the DDA, the
    // coarse one on Shell over the lossless partition, exact, so no calibration and no bound to
    // trace. Every body pixel of both equals the oracle.
    pipeline::request q;
    q.tolerance = 0.05;
    const backend_choice scalar(backend_kind::scalar);
    const pipeline::job on_fine(fine, pipeline::view_sets(views), std::size_t(1e9), q, scalar);
    const pipeline::drr_result f = pipeline::trace_views(on_fine, views);
    CHECK(f.chosen.structure == pipeline::structure_kind::dda);
    CHECK(worst_against_oracle(fine, views, f.images) < 1e-5);
    const pipeline::job j(coarse, pipeline::view_sets(views), std::size_t(1e9), q, scalar);
    const pipeline::drr_result r = pipeline::trace_views(j, views);
    CHECK(r.chosen.structure == pipeline::structure_kind::shell);
    CHECK(r.chosen.partition.find("piecewise constant") != std::string::npos);
    CHECK_FALSE(r.chosen.bounded);
    CHECK(r.chosen.bound_bytes == 0);
    CHECK(worst_against_oracle(coarse, views, r.images) < 1e-5);
}

TEST_CASE("pipeline: a job planned once traces other poses, each measured on its own") {
    // Noise over a thin plate: a lossy Shell; the poses traced are not those it was planned on.
    const volume<float> v =
        noise(with_bone([](int x, int, int) { return x == 30; }), 0.02 * mu_water);
    const std::vector<drr_view> planned = views_of(v);
    std::vector<drr_view> poses;
    for (const double degrees : {17.0, 100.0, 222.0}) {
        drr_geometry g;
        const double a = degrees * std::numbers::pi / 180.0;
        g.normal = {std::sin(a), -std::cos(a), 0.1};
        g.resolution = {48, 40};
        g.size_mm = {160.0, 140.0};
        poses.push_back(view_of(g, v.grid));
    }
    pipeline::request q;
    q.structure = pipeline::structure_kind::shell;
    q.tolerance = 0.005;
    q.samples_per_view = 640; // every third row and column
    const backend_choice scalar(backend_kind::scalar);
    const pipeline::job p(v, pipeline::view_sets(planned), 64 * 64 * 100, q, scalar);
    CHECK(p.chosen().structure == pipeline::structure_kind::shell);
    CHECK(p.chosen().regions < v.grid.voxel_count());
    CHECK(p.bytes() > build_dda(v).bytes());
    const pipeline::drr_result r = pipeline::trace_views(p, poses);
    REQUIRE(r.images.size() == poses.size());
    CHECK(r.chosen.error.body_rays > 0);
    CHECK(r.chosen.error.worst <= q.tolerance);
    CHECK(worst_against_oracle(v, poses, r.images) <= q.tolerance);
    // Its planning views come out as the one call's, bit for bit.
    const pipeline::drr_result once = pipeline::drrs(v, planned, q);
    CHECK(pipeline::trace_views(p, planned).images == once.images);

    // Exact: the DDA, the same images as the one call's, nothing to measure.
    const pipeline::job exact(v, pipeline::view_sets(planned), 64 * 64 * 5, {}, scalar);
    CHECK(exact.chosen().structure == pipeline::structure_kind::dda);
    const pipeline::drr_result e = pipeline::trace_views(exact, poses);
    CHECK(e.chosen.error.body_rays == 0);
    CHECK(e.images == pipeline::drrs(v, poses, {}).images);
    CHECK(worst_against_oracle(v, poses, e.images) < 1e-5);
    // Names are parsed once, at the edge: an unknown one is refused there, naming the choices.
    CHECK_THROWS_WITH_AS(parse<pipeline::structure_kind>("octree"),
                         "unknown structure octree (auto, shell, kdrope or dda)",
                         std::invalid_argument);
}

TEST_CASE("pipeline: a job traces its images on the backend it places them on") {
    const volume<float> v =
        noise(with_bone([](int x, int, int) { return x == 30; }), 0.02 * mu_water);
    const std::vector<drr_view> views = views_of(v);
    const backend_choice on_simd(backend_kind::simd);
    // Exact: the DDA's packets, within float rounding of the scalar walk in double.
    const pipeline::drr_result scalar_exact = pipeline::drrs(v, views, {});
    const pipeline::drr_result simd_exact = pipeline::drrs(v, views, {}, on_simd);
    CHECK(simd_exact.chosen.structure == pipeline::structure_kind::dda);
    REQUIRE(simd_exact.images.size() == views.size());
    CHECK(simd_exact.images != scalar_exact.images); // float lanes, not the double walk
    CHECK(worst_against_oracle(v, views, simd_exact.images) < 1e-5);
    // Lossy: the Shell the plan built, measured on its lattices and held to the tolerance.
    pipeline::request q;
    q.structure = pipeline::structure_kind::shell;
    q.tolerance = 0.005;
    q.samples_per_view = 640;
    const pipeline::drr_result r = pipeline::drrs(v, views, q, on_simd);
    CHECK(r.chosen.structure == pipeline::structure_kind::shell);
    CHECK(r.chosen.error.body_rays > 0);
    CHECK(r.chosen.error.worst <= q.tolerance);
    CHECK(worst_against_oracle(v, views, r.images) <= q.tolerance);
}

TEST_CASE("planner: the built Shell's measured crossings can turn a plan back to the DDA") {
    const volume<float> steps =
        with_bone([](int x, int, int z) { return x > 20 && (x < 40 || z > 25); });
    const dda_structure<density> dda = build_dda(steps);
    const auto samples = planner::sample_views(dda, views_of(steps), 1024);
    const planner::plan chosen =
        planner::choose(steps, dda, samples, std::size_t(1e9), {}, planner::scalar_costs());
    REQUIRE(chosen.structure == planner::structure_kind::shell);
    // The lossless partition: few regions per ray, so the plan stands.
    const auto lossless = build_shell(make_partition<density>(
        steps, partitioners::bsp(partitioners::max_deviation(0.0)).partition(steps)));
    planner::plan kept = chosen;
    planner::recheck(kept, lossless, samples, planner::scalar_costs());
    CHECK(kept.structure == planner::structure_kind::shell);
    CHECK(kept.why == chosen.why);
    // A Shell of single voxels crosses as many regions as the DDA steps voxels, each dearer.
    const auto voxels = build_shell(make_partition<density>(steps, partitioners::voxels{}));
    planner::plan turned = chosen;
    planner::recheck(turned, voxels, samples, planner::scalar_costs());
    CHECK(turned.structure == planner::structure_kind::dda);
    CHECK(turned.why.find("regions per ray") != std::string::npos);
}
