// The Shell walk against the exact oracle: every partitioner, random, inside-starting and
// adversarial rays, degenerate grids, and invalid rays.
#include "shell/testing/oracle_checks.hpp"
#include "support/custom_partitions.hpp"

#include "shell/partitioners/custom.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/partitioners/voxels.hpp"
#include "shell/phantom.hpp"

#include <doctest/doctest.h>

#include <atomic>
#include <limits>
#include <stdexcept>

using namespace shell;
using partitioners::max_deviation;
using partitioners::octree;
using partitioners::std_dev_threshold;

namespace {

std::vector<ray> all_rays(const grid& g, std::size_t random, std::uint32_t seed) {
    std::vector<ray> rays = testing::random_rays(g, random, seed);
    for (const ray& r : testing::inside_rays(g, random / 2, seed + 1)) rays.push_back(r);
    for (const ray& r : testing::adversarial_rays(g)) rays.push_back(r);
    return rays;
}

/// Path integrals (lossless or within epsilon), region lists and walk counts, for Shell and the
/// baselines.
void check_scene(const testing::scene<>& s, const std::vector<ray>& rays, double epsilon) {
    testing::check_all_structures(s, rays, epsilon);
}

constexpr double unbounded = std::numeric_limits<double>::infinity();

} // namespace

TEST_CASE("lossless partitions of the phantom trace exactly like the oracle") {
    const volume<float> ct = thorax_phantom({37, 29, 23});
    const std::vector<ray> rays = all_rays(ct.grid, 1500, 11);
    SUBCASE("octree, max deviation 0") {
        check_scene(testing::make_tree_scene(ct, octree(max_deviation(0.0)).partition_tree(ct)),
                    rays, 0.0);
    }
    SUBCASE("octree, std-dev threshold 0") {
        check_scene(testing::make_tree_scene(ct, octree(std_dev_threshold(0.0)).partition_tree(ct)),
                    rays, 0.0);
    }
    SUBCASE("voxels") {
        check_scene(testing::make_tree_scene(ct, partitioners::voxels{}.partition_tree(ct)), rays,
                    0.0);
    }
    SUBCASE("octree on the noise-free phantom (large uniform regions)") {
        const volume<float> clean = thorax_phantom({37, 29, 23}, {1.953, 1.953, 2.5}, 0.0);
        check_scene(
            testing::make_tree_scene(clean, octree(max_deviation(0.0)).partition_tree(clean)), rays,
            0.0);
    }
}

TEST_CASE("custom decompositions trace like the oracle over their piecewise-constant volume") {
    const volume<float> ct = thorax_phantom({37, 29, 23});
    const std::vector<ray> rays = all_rays(ct.grid, 1500, 21);
    SUBCASE("random guillotine cuts") {
        check_scene(
            testing::make_scene(
                ct, partitioners::custom(test::guillotine_boxes(ct.grid, 40, 5)).partition(ct)),
            rays, unbounded);
    }
    SUBCASE("pinwheel slabs, which no tree describes") {
        check_scene(testing::make_scene(ct, test::pinwheel_boxes(ct.grid)), rays, unbounded);
    }
}

TEST_CASE("lossy octrees stay within epsilon x length of the oracle") {
    const volume<float> ct = thorax_phantom({40, 32, 24});
    const std::vector<ray> rays = all_rays(ct.grid, 1500, 31);
    for (double eps : {10.0, 50.0, 300.0}) {
        CAPTURE(eps);
        check_scene(testing::make_tree_scene(ct, octree(max_deviation(eps)).partition_tree(ct)),
                    rays, eps);
    }
    check_scene(testing::make_tree_scene(ct, octree(std_dev_threshold(25.0)).partition_tree(ct)),
                rays, unbounded);
}

TEST_CASE("degenerate and odd grids") {
    for (const index3 dims :
         {index3{1, 1, 1}, index3{1, 9, 1}, index3{7, 1, 1}, index3{1, 1, 5}, index3{2, 2, 2},
          index3{3, 5, 7}, index3{1, 13, 6}, index3{17, 2, 3}}) {
        CAPTURE(dims);
        const volume<float> ct = thorax_phantom(dims, {0.7, 1.3, 2.1});
        const std::vector<ray> rays = all_rays(ct.grid, 300, 41);
        check_scene(testing::make_tree_scene(ct, partitioners::voxels{}.partition_tree(ct)), rays,
                    0.0);
        check_scene(testing::make_tree_scene(ct, octree(max_deviation(0.0)).partition_tree(ct)),
                    rays, 0.0);
        check_scene(testing::make_scene(ct, {{{0, 0, 0}, {dims[0] - 1, dims[1] - 1, dims[2] - 1}}}),
                    rays, unbounded);
    }
}

TEST_CASE("a ray that misses, or ends before the grid, sees nothing") {
    const volume<float> ct = thorax_phantom({8, 8, 8}, {1, 1, 1});
    const auto s = testing::make_scene(ct, partitioners::voxels{}.partition(ct));
    const std::vector<ray> rays{
        testing::index_ray(ct.grid, {-1, -1, -1}, {-1, 0, 0}),
        testing::index_ray(ct.grid, {-1, 4, 4}, {0, 1, 0}),
        testing::index_ray(ct.grid, {4, 8, 4}, {1, 0, 0}),        // on the grid's upper y face
        testing::index_ray(ct.grid, {-3, 4, 4}, {1, 0, 0}, 0, 2), // ends before the grid
        testing::index_ray(ct.grid, {-1, 1, 4}, {1, -1, 0}),      // touches an edge only
    };
    for (const ray& r : rays) {
        path_integral<> q;
        const walk_stats stats = walk(s.structure, r, q);
        CHECK(stats.regions == 0);
        CHECK(stats.reads == 0);
        CHECK(q.result(r) == 0.0f);
    }
}

TEST_CASE("a ray on the grid's lower face belongs to the voxels above it") {
    const volume<float> ct = thorax_phantom({6, 6, 6}, {1, 1, 1});
    const auto s = testing::make_scene(ct, partitioners::voxels{}.partition(ct));
    const ray r = testing::index_ray(ct.grid, {-2, 0, 3}, {1, 0, 0});
    const auto lists = scalar::region_lists(s.structure, std::vector<ray>{r});
    REQUIRE(lists[0].size() == 6);
    for (int x = 0; x < 6; ++x)
        CHECK(s.parts.boxes[lists[0][x].region] == box{{x, 0, 3}, {x, 0, 3}});
}

TEST_CASE("invalid rays are refused with the reason, and batches name the ray") {
    const volume<float> ct = thorax_phantom({8, 8, 8});
    const auto s = testing::make_scene(ct, partitioners::voxels{}.partition(ct));
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const float inf = std::numeric_limits<float>::infinity();
    path_integral<> q;
    CHECK_THROWS_WITH_AS(walk(s.structure, ray{{0, 0, 0}, {0, 0, 0}}, q),
                         "invalid ray: direction is zero", invalid_ray);
    CHECK_THROWS_WITH_AS(walk(s.structure, ray{{0, 0, 0}, {nan, 1, 0}}, q),
                         "invalid ray: direction is not finite", invalid_ray);
    CHECK_THROWS_WITH_AS(walk(s.structure, ray{{nan, 0, 0}, {1, 0, 0}}, q),
                         "invalid ray: origin is not finite", invalid_ray);
    CHECK_THROWS_WITH_AS(walk(s.structure, ray{{inf, 0, 0}, {1, 0, 0}}, q),
                         "invalid ray: origin is not finite", invalid_ray);
    CHECK_THROWS_WITH_AS(walk(s.structure, ray{{0, 0, 0}, {1, 0, 0}, 2.0f, 1.0f}, q),
                         "invalid ray: t_min is greater than t_max", invalid_ray);
    CHECK_THROWS_WITH_AS(walk(s.structure, ray{{0, 0, 0}, {1, 0, 0}, nan, 1.0f}, q),
                         "invalid ray: t_min or t_max is NaN", invalid_ray);
    const std::vector<ray> batch{ray{{0, 0, 0}, {1, 0, 0}}, ray{{0, 0, 0}, {0, 0, 0}}};
    CHECK_THROWS_WITH_AS(scalar::path_integrals(s.structure, batch),
                         "ray 1 is invalid: direction is zero", invalid_ray);
}

TEST_CASE("denormal direction components trace like the oracle") {
    const volume<float> ct = thorax_phantom({9, 9, 9}, {1, 1, 1});
    const auto s = testing::make_scene(ct, partitioners::voxels{}.partition(ct));
    const std::vector<ray> rays{
        testing::index_ray(ct.grid, {-2, 4.5, 3}, {1, 1e-42, 0}),
        testing::index_ray(ct.grid, {-2, 4.0, 3}, {1, -1e-44, 0}),
        ray{{0.5f, 0.5f, 0.5f}, {1e-45f, 0, 0}},
        testing::index_ray(ct.grid, {4.5, 4.5, 4.5}, {1e-40, 1e-41, -1e-39})};
    const auto values = scalar::path_integrals(s.structure, rays);
    testing::check_path_integrals(s, s.structure, rays, 0.0);
    testing::check_region_lists(s, s.structure, rays);
    testing::check_walk_counts(s, s.structure, rays);
}

TEST_CASE("exact edge and corner crossings take one read through the edge or corner unit") {
    // World = index space exactly (spacing 1, voxel centres at integer + 0.5), so diagonal rays
    // through lattice points tie exactly between axes, and rays starting on a plane and moving
    // backwards must start in the voxel below it.
    volume<float> ct(grid{{8, 8, 8}, {1, 1, 1}, {0.5, 0.5, 0.5}});
    for (std::size_t i = 0; i < ct.values.size(); ++i) ct.values[i] = float(i % 17);
    const auto s = testing::make_scene(ct, partitioners::voxels{}.partition(ct));
    const std::vector<ray> rays{
        ray{{-2.0f, -2.0f, 3.5f}, {1, 1, 0}},  ray{{-2.0f, 3.5f, -2.0f}, {1, 0, 1}},
        ray{{3.5f, -2.0f, -2.0f}, {0, 1, 1}},  ray{{-1.0f, -1.0f, -1.0f}, {1, 1, 1}},
        ray{{9.0f, 9.0f, 9.0f}, {-1, -1, -1}}, ray{{-1.0f, 9.0f, -1.0f}, {1, -1, 1}},
        ray{{-2.0f, 0.0f, 4.0f}, {2, 1, 0}},   ray{{4.0f, 4.0f, 4.0f}, {1, 1, 1}},
        ray{{4.0f, 4.0f, 4.0f}, {-1, -1, -1}}, ray{{4.0f, 2.5f, 2.5f}, {-1, 0, 0}},
        ray{{3.0f, 5.0f, 2.5f}, {-1, -2, 0}},  ray{{9.0f, 2.0f, 2.5f}, {-1, 0, 0}}};
    for (const ray& r : rays) {
        testing::visit_recorder q;
        const walk_stats stats = walk(s.structure, r, q);
        CHECK(stats.regions > 0);
        std::size_t empty = 0;
        for (const region_visit& v : q.visits) empty += !(v.t_exit > v.t_enter);
        CHECK(empty == 0);
    }
    testing::check_path_integrals(s, s.structure, rays, 0.0);
    testing::check_region_lists(s, s.structure, rays);
}

TEST_CASE("an exception inside a parallel batch reaches the caller") {
    std::atomic<int> done{0};
    CHECK_THROWS_WITH_AS(parallel_for(100000,
                                      [&](std::size_t i) {
                                          if (i == 77777) throw std::runtime_error("ray 77777");
                                          ++done;
                                      }),
                         "ray 77777", std::runtime_error);
    CHECK(done < 100000);
}

TEST_CASE("the oracle's length is the ray's length inside the grid in world units") {
    const std::vector<float> values{1, 2, 3, 4};
    const oracle::raw_grid g{{4, 1, 1}, {2.0, 1.0, 1.0}, {0.0, 0.0, 0.0}, values};
    const oracle::integral through = oracle::line_integral(g, {{-5.0, 0.0, 0.0}, {0.5, 0.0, 0.0}});
    CHECK(through.length == doctest::Approx(8.0));
    CHECK(through.value == doctest::Approx(20.0));
    const oracle::integral half =
        oracle::line_integral(g, {{-1.0, 0.0, 0.0}, {1.0, 0.0, 0.0}, 0.0, 4.0});
    CHECK(half.length == doctest::Approx(4.0));
    CHECK(half.value == doctest::Approx(2.0 * 1 + 2.0 * 2));
}
