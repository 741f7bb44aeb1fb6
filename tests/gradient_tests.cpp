// The path integral's derivatives against the exact oracle: a ray's gradient against central
// differences of the oracle's integral (which shares no code with the walks), Shell's and the
// Kd-rope's equal to the 3D-DDA's, the back projection as the matched adjoint, and per-label
// chord lengths' gradients equal to each label mask's.
#include "shell/backends/scalar.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/gradients.hpp"
#include "shell/labels.hpp"
#include "shell/oracle.hpp"
#include "shell/partitioners/bsp.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/phantom.hpp"
#include "shell/shell_builder.hpp"
#include "shell/testing/scenes.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <vector>

using namespace shell;

namespace {

exact_ray exact(const ray& r) {
    exact_ray e;
    for (int a = 0; a < 3; ++a) {
        e.origin[a] = r.origin[a];
        e.direction[a] = r.direction[a];
    }
    e.t_min = r.t_min;
    e.t_max = r.t_max;
    return e;
}

oracle::raw_grid raw(const volume<float>& v) {
    const grid& g = v.grid;
    return {{g.dims[0], g.dims[1], g.dims[2]},
            {g.spacing[0], g.spacing[1], g.spacing[2]},
            {g.origin[0], g.origin[1], g.origin[2]},
            v.values};
}

/// The oracle's integral of r with parameter k (origin 0-2, direction 3-5, t_min, t_max) moved by
/// h.
double oracle_moved(const oracle::raw_grid& g, const exact_ray& r, int k, double h) {
    oracle::ray o{r.origin, r.direction, r.t_min, r.t_max};
    if (k < 3)
        o.origin[std::size_t(k)] += h;
    else if (k < 6)
        o.direction[std::size_t(k - 3)] += h;
    else if (k == 6)
        o.t_min += h;
    else
        o.t_max += h;
    return oracle::line_integral(g, o).value;
}

double component(const ray_gradient& g, int k) {
    if (k < 3) return g.d_origin[std::size_t(k)];
    if (k < 6) return g.d_direction[std::size_t(k - 3)];
    return k == 6 ? g.d_t_min : g.d_t_max;
}

struct difference_check {
    std::size_t compared = 0;
    std::size_t kinks = 0; ///< a kink of the integral within h: the two one-sided slopes differ
    std::size_t wrong = 0;
};

/// Each ray's 8 derivatives against central differences of the oracle, where the integral is
/// smooth within h (its one-sided slopes agree).
difference_check check_against_oracle(const volume<float>& v, const std::vector<exact_ray>& rays,
                                      const std::vector<ray_gradient>& gradients) {
    const oracle::raw_grid g = raw(v);
    difference_check out;
    for (std::size_t i = 0; i < rays.size(); ++i) {
        const double at = oracle::line_integral(
                              g, {rays[i].origin, rays[i].direction, rays[i].t_min, rays[i].t_max})
                              .value;
        CHECK(gradients[i].value == doctest::Approx(at).epsilon(1e-12).scale(1e3));
        for (int k = 0; k < 8; ++k) {
            if (k == 7 && !std::isfinite(rays[i].t_max)) continue;
            const double h = 1e-6;
            const double forward = (oracle_moved(g, rays[i], k, h) - at) / h;
            const double backward = (at - oracle_moved(g, rays[i], k, -h)) / h;
            const double tolerance = 1e-3 * (1.0 + std::fabs(forward));
            if (std::fabs(forward - backward) > tolerance) {
                ++out.kinks;
                continue;
            }
            ++out.compared;
            const double expected = 0.5 * (forward + backward);
            if (std::fabs(component(gradients[i], k) - expected) > tolerance) {
                ++out.wrong;
                if (out.wrong <= 5)
                    MESSAGE("ray ", i, " parameter ", k, ": walk ", component(gradients[i], k),
                            ", oracle's differences ", expected);
            }
        }
    }
    return out;
}

std::vector<exact_ray> test_rays(const grid& g) {
    std::vector<exact_ray> rays;
    for (const ray& r : testing::random_rays(g, 400, 21)) rays.push_back(exact(r));
    for (const ray& r : testing::inside_rays(g, 300, 22)) rays.push_back(exact(r));
    return rays;
}

} // namespace

TEST_CASE("a ray's gradient equals the exact oracle's central differences") {
    // Noise makes every voxel differ: every plane crossing is a step of value.
    const volume<float> ct = thorax_phantom({23, 19, 13}, {1.5, 1.2, 2.5});
    const std::vector<exact_ray> rays = test_rays(ct.grid);
    const dda_structure<> dda = build_dda(ct);
    const std::vector<ray_gradient> gradients =
        scalar::path_gradients(dda, std::span<const exact_ray>(rays));
    const difference_check c = check_against_oracle(ct, rays, gradients);
    MESSAGE(c.compared, " derivatives compared, ", c.kinks, " left out at a kink");
    CHECK(c.wrong == 0);
    CHECK(c.compared >= 4900);
    CHECK(c.kinks * 100 < c.compared);
}

TEST_CASE("Shell's and the Kd-rope's ray gradients equal the 3D-DDA's") {
    // Large uniform regions: Shell adds one term per region, the DDA one per voxel plane (most of
    // them zero steps).
    const volume<float> clean = thorax_phantom({37, 29, 23}, {1.953, 1.953, 2.5}, 0.0);
    const testing::scene<> s = testing::make_tree_scene(
        clean, partitioners::octree(partitioners::max_deviation(0.0)).partition_tree(clean));
    std::vector<exact_ray> rays = test_rays(clean.grid);
    for (const ray& r : testing::adversarial_rays(clean.grid)) rays.push_back(exact(r));
    const std::span<const exact_ray> span(rays);
    const std::vector<ray_gradient> dda = scalar::path_gradients(build_dda(clean), span);
    const std::vector<ray_gradient> shell = scalar::path_gradients(s.structure, span);
    const std::vector<ray_gradient> kd =
        scalar::path_gradients(build_kdrope(s.parts, *s.tree), span);
    CHECK(s.parts.boxes.size() * 3 < clean.grid.voxel_count());
    std::size_t wrong = 0;
    for (std::size_t i = 0; i < rays.size(); ++i)
        for (const std::vector<ray_gradient>* other : {&shell, &kd})
            for (int k = 0; k < 8; ++k) {
                const double a = component(dda[i], k), b = component((*other)[i], k);
                if (!std::isfinite(b) || std::fabs(a - b) > 1e-9 * (1.0 + std::fabs(a))) ++wrong;
            }
    CHECK(wrong == 0);
    // And the oracle agrees on this volume too (its steps are few and large).
    const difference_check c =
        check_against_oracle(clean, std::vector<exact_ray>(rays.begin(), rays.begin() + 700),
                             std::vector<ray_gradient>(shell.begin(), shell.begin() + 700));
    CHECK(c.wrong == 0);
    CHECK(c.compared > 4000);
}

TEST_CASE("rays that miss, start inside or run along planes have finite gradients") {
    const volume<float> ct = thorax_phantom({16, 12, 9});
    const dda_structure<> dda = build_dda(ct);
    std::vector<exact_ray> rays;
    for (const ray& r : testing::adversarial_rays(ct.grid)) rays.push_back(exact(r));
    exact_ray miss;
    miss.origin = {-1000.0, -1000.0, -1000.0};
    miss.direction = {0.0, 0.0, 1.0};
    rays.push_back(miss);
    const std::vector<ray_gradient> g =
        scalar::path_gradients(dda, std::span<const exact_ray>(rays));
    const oracle::raw_grid o = raw(ct);
    for (std::size_t i = 0; i < rays.size(); ++i) {
        const double at = oracle::line_integral(
                              o, {rays[i].origin, rays[i].direction, rays[i].t_min, rays[i].t_max})
                              .value;
        CHECK(g[i].value == doctest::Approx(at).epsilon(1e-12).scale(1e3));
        for (int k = 0; k < 8; ++k) CHECK(std::isfinite(component(g[i], k)));
    }
    const ray_gradient& m = g.back();
    CHECK(m.value == 0.0);
    for (int k = 0; k < 8; ++k) CHECK(component(m, k) == 0.0);
}

TEST_CASE("the back projection is the path integrals' adjoint") {
    const volume<float> ct = thorax_phantom({21, 17, 11}, {1.3, 1.1, 2.0});
    const dda_structure<> dda = build_dda(ct);
    std::vector<exact_ray> rays = test_rays(ct.grid);
    for (const ray& r : testing::adversarial_rays(ct.grid)) rays.push_back(exact(r));
    const std::span<const exact_ray> span(rays);
    std::mt19937 rng(5);
    std::normal_distribution<double> normal;
    std::vector<double> y(rays.size());
    for (double& w : y) w = normal(rng);

    SUBCASE("<A x, y> = <x, A^T y> to double rounding") {
        const std::vector<ray_gradient> ax = scalar::path_gradients(dda, span);
        const std::vector<double> aty = scalar::back_project(dda, span, std::span<const double>(y));
        double left = 0.0, left_scale = 0.0, right = 0.0, right_scale = 0.0;
        for (std::size_t i = 0; i < rays.size(); ++i) {
            left += ax[i].value * y[i];
            left_scale += std::fabs(ax[i].value * y[i]);
        }
        for (std::size_t v = 0; v < aty.size(); ++v) {
            right += double(ct.values[v]) * aty[v];
            right_scale += std::fabs(double(ct.values[v]) * aty[v]);
        }
        MESSAGE("<Ax,y> = ", left, ", <x,A^T y> = ", right);
        CHECK(std::fabs(left - right) <= 1e-12 * std::max(left_scale, right_scale));
    }
    SUBCASE("one ray's back projection is the oracle's length in each voxel") {
        const oracle::raw_grid o = raw(ct);
        for (std::size_t i = 0; i < rays.size(); i += 37) {
            const double w = y[i];
            const std::vector<double> one =
                scalar::back_project(dda, span.subspan(i, 1), std::span<const double>(&w, 1));
            std::vector<double> expected(one.size(), 0.0);
            const exact_ray& r = rays[i];
            const double scale =
                std::sqrt(r.direction[0] * r.direction[0] + r.direction[1] * r.direction[1] +
                          r.direction[2] * r.direction[2]);
            for (const oracle::voxel_segment& s :
                 oracle::voxel_walk(o, {r.origin, r.direction, r.t_min, r.t_max}))
                expected[ct.grid.linear_index(int(s.voxel[0]), int(s.voxel[1]), int(s.voxel[2]))] +=
                    w * (s.t_exit - s.t_enter) * scale;
            for (std::size_t v = 0; v < one.size(); ++v)
                CHECK(one[v] == doctest::Approx(expected[v]).epsilon(1e-12).scale(1.0));
        }
    }
    SUBCASE("a weight per ray is required") {
        const std::vector<double> short_weights(rays.size() - 1, 1.0);
        CHECK_THROWS_AS(scalar::back_project(dda, span, std::span<const double>(short_weights)),
                        std::invalid_argument);
    }
}

TEST_CASE("label lengths' ray gradients equal each label mask's path gradients") {
    // Tissue classes of the thorax; label 1 is left out (channel 2: none), so a ray crosses
    // regions that count nowhere between the chosen ones.
    volume<float> labels = thorax_phantom({37, 29, 23}, {1.953, 1.953, 2.5}, 0.0);
    for (float& v : labels.values) v = v < -500.0f ? 0.0f : (v < 100.0f ? 1.0f : 2.0f);
    const std::vector<std::uint32_t> chosen{2, 0};
    const volume<float> channels = label_channels(labels, chosen);
    std::vector<exact_ray> rays = test_rays(labels.grid);
    for (const ray& r : testing::adversarial_rays(labels.grid)) rays.push_back(exact(r));
    const std::span<const exact_ray> span(rays);
    const hierarchical_partition hp =
        partitioners::bsp(partitioners::max_deviation(0.0)).partition_tree(channels);
    const partition<label> parts = make_partition<label>(channels, hp.boxes);
    CHECK(parts.boxes.size() * 4 < labels.grid.voxel_count());
    const std::vector<ray_gradient> shell =
        scalar::label_gradients(build_shell<label>(parts), span, 2);
    const std::vector<ray_gradient> dda =
        scalar::label_gradients(build_dda<label>(channels), span, 2);
    REQUIRE(shell.size() == 2 * rays.size());
    for (std::uint32_t c = 0; c < 2; ++c) {
        // The mask of channel c as a density: its path gradients are the reference.
        volume<float> mask = channels;
        for (float& v : mask.values) v = v == float(c) ? 1.0f : 0.0f;
        const std::vector<ray_gradient> reference = scalar::path_gradients(build_dda(mask), span);
        std::size_t wrong = 0;
        double largest = 0.0;
        for (std::size_t i = 0; i < rays.size(); ++i)
            for (const std::vector<ray_gradient>* walked : {&shell, &dda})
                for (int k = -1; k < 8; ++k) {
                    const ray_gradient& g = (*walked)[i * 2 + c];
                    const double a = k < 0 ? reference[i].value : component(reference[i], k);
                    const double b = k < 0 ? g.value : component(g, k);
                    largest = std::max(largest, std::fabs(a));
                    if (!std::isfinite(b) || std::fabs(a - b) > 1e-9 * (1.0 + std::fabs(a))) {
                        if (++wrong <= 5)
                            MESSAGE("channel ", c, " ray ", i, " parameter ", k, ": ", b,
                                    ", the mask's ", a);
                    }
                }
        CHECK(wrong == 0);
        CHECK(largest > 1.0);
        // And the mask's integral against the oracle's central differences (independent of the
        // walks): the label Shell's derivatives are those of the chord length.
        std::vector<ray_gradient> of_channel;
        for (std::size_t i = 0; i < 700; ++i) of_channel.push_back(shell[i * 2 + c]);
        const difference_check d = check_against_oracle(
            mask, std::vector<exact_ray>(rays.begin(), rays.begin() + 700), of_channel);
        MESSAGE("channel ", c, ": ", d.compared, " derivatives against the oracle, ", d.kinks,
                " at a kink");
        CHECK(d.wrong == 0);
        CHECK(d.compared > 3000);
    }
}
