// The real lung CT (../shared/data/lung-t0.mha, 256x256x128 int16 HU): every partitioner against
// the oracle. Skipped, with a message, where the file is absent.
#include "shell/testing/opencl_backend.hpp"
#include "shell/testing/oracle_checks.hpp"
#include "support/lung.hpp"

#include "shell/partitioners/bsp.hpp"
#include "shell/partitioners/kdtree.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/partitioners/voxels.hpp"

#include <doctest/doctest.h>

#include <limits>

using namespace shell;
using partitioners::max_deviation;
using partitioners::octree;
using partitioners::std_dev_threshold;

namespace {

const std::optional<volume<float>>& lung() {
    static const std::optional<volume<float>> ct = test::lung_ct();
    return ct;
}

std::vector<ray> lung_rays(const grid& g) {
    std::vector<ray> rays = testing::random_rays(g, 1500, 101);
    for (const ray& r : testing::inside_rays(g, 500, 102)) rays.push_back(r);
    for (const ray& r : testing::adversarial_rays(g)) rays.push_back(r);
    return rays;
}

} // namespace

TEST_CASE("lung CT: the grid is read as documented") {
    if (!lung()) {
        MESSAGE(test::lung_ct_absent);
        return;
    }
    const grid& g = lung()->grid;
    CHECK(g.dims == index3{256, 256, 128});
    CHECK(g.spacing[2] == doctest::Approx(2.5));
    CHECK(g.origin[0] == doctest::Approx(-249.512));
}

TEST_CASE("lung CT: every partitioner traces like the oracle") {
    if (!lung()) {
        MESSAGE(test::lung_ct_absent);
        return;
    }
    const volume<float>& ct = *lung();
    const std::vector<ray> rays = lung_rays(ct.grid);
    auto check = [&](hierarchical_partition hp, double epsilon) {
        const testing::scene s = testing::make_tree_scene(ct, std::move(hp));
        MESSAGE(s.parts.regions(), " regions, ", s.parts.mean_voxels_per_region(),
                " voxels per region, ", s.structure.bytes() / 1e6, " MB");
        testing::check_all_structures(s, rays, epsilon);
    };
    SUBCASE("octree, lossless") {
        check(octree(max_deviation(0.0)).partition_tree(ct), 0.0);
    }
    SUBCASE("octree, max deviation 20 HU") {
        check(octree(max_deviation(20.0)).partition_tree(ct), 20.0);
    }
    SUBCASE("octree, std-dev threshold 10 HU") {
        check(octree(std_dev_threshold(10.0)).partition_tree(ct),
              std::numeric_limits<double>::infinity());
    }
    SUBCASE("voxels") {
        check(partitioners::voxels{}.partition_tree(ct), 0.0);
    }
    SUBCASE("kd-tree, sliding midpoint, lossless") {
        check(partitioners::kdtree(max_deviation(0.0)).partition_tree(ct), 0.0);
    }
    SUBCASE("kd-tree, median of max spread, max deviation 20 HU") {
        check(partitioners::kdtree(max_deviation(20.0),
                                   partitioners::kd_splitter::median_of_max_spread)
                  .partition_tree(ct),
              20.0);
    }
    SUBCASE("bsp, max deviation 20 HU") {
        check(partitioners::bsp(max_deviation(20.0)).partition_tree(ct), 20.0);
    }
}

TEST_CASE("lung CT: the OpenCL backend traces like the oracle") {
    if (!lung()) {
        MESSAGE(test::lung_ct_absent);
        return;
    }
    const volume<float>& ct = *lung();
    const std::vector<ray> rays = lung_rays(ct.grid);
    const testing::scene s =
        testing::make_tree_scene(ct, octree(max_deviation(20.0)).partition_tree(ct));
    using device = testing::opencl_backend;
    testing::check_path_integrals<device>(s, s.structure, rays, 20.0);
    testing::check_region_lists<device>(s, s.structure, rays);
    testing::check_device_counts<device>(s, s.structure, rays);
    testing::check_path_integrals<device>(s, build_kdrope(s.parts, *s.tree), rays, 20.0);
    testing::check_path_integrals<device>(s, build_dda<density>(s.piecewise), rays, 20.0);
}
