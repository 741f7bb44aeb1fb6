// Real CTs in HU: every partitioner and the OpenCL backend against the oracle on the lung CT
// (lung-t0.mha, 256x256x128 int16) where it is found, else on the head CT of scripts/fetch-data
// (data/head-ct.mha, 256x256x108 int16); and each one's grid as documented. Skipped, with a
// message, where the file is absent.
#include "shell/testing/opencl_backend.hpp"
#include "shell/testing/oracle_checks.hpp"
#include "support/lung.hpp"

#include "shell/partitioners/bsp.hpp"
#include "shell/partitioners/kdtree.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/partitioners/voxels.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>

using namespace shell;
using partitioners::max_deviation;
using partitioners::octree;
using partitioners::std_dev_threshold;

namespace {

const std::optional<test::real_ct>& real_ct() {
    static const std::optional<test::real_ct> ct = test::any_real_ct();
    return ct;
}

std::vector<ray> ct_rays(const grid& g) {
    std::vector<ray> rays = testing::random_rays(g, 1500, 101);
    for (const ray& r : testing::inside_rays(g, 500, 102)) rays.push_back(r);
    for (const ray& r : testing::adversarial_rays(g)) rays.push_back(r);
    return rays;
}

} // namespace

TEST_CASE("lung CT: the grid is read as documented") {
    const std::optional<volume<float>> lung = test::lung_ct();
    if (!lung) {
        MESSAGE(test::lung_ct_absent);
        return;
    }
    const grid& g = lung->grid;
    CHECK(g.dims == index3{256, 256, 128});
    CHECK(g.spacing[2] == doctest::Approx(2.5));
    CHECK(g.origin[0] == doctest::Approx(-249.512));
}

TEST_CASE("head CT: the grid and the patient's axes are as scripts/inv3-to-mha writes them") {
    const std::optional<volume<float>> head = test::head_ct();
    if (!head) {
        MESSAGE(test::real_ct_absent);
        return;
    }
    const grid& g = head->grid;
    CHECK(g.dims == index3{256, 256, 108});
    CHECK(g.spacing[0] == doctest::Approx(0.9570312));
    CHECK(g.spacing[2] == doctest::Approx(1.5));
    CHECK(g.origin[0] == doctest::Approx(-0.5 * 255 * 0.9570312)); // centred on the origin
    CHECK(g.origin[2] == doctest::Approx(-0.5 * 107 * 1.5));
    // Hounsfield units as they are: air -1000, the padding outside the scan -1024, bone > 1000.
    const auto [low, high] = std::minmax_element(head->values.begin(), head->values.end());
    CHECK(*low == -1024.0f);
    CHECK(*high == 2986.0f);
    CHECK(head->at(128, 10, 100) == doctest::Approx(-1000.0).epsilon(0.02)); // air, above the brow
    // DICOM's patient axes (x left, y posterior, z superior): the tip of the nose is the most
    // anterior tissue (lowest y), on the midline and below the middle; the top slice is air.
    index3 nose{0, g.dims[1], 0};
    bool top_is_air = true;
    for (int z = 0; z < g.dims[2]; ++z)
        for (int y = 0; y < g.dims[1]; ++y)
            for (int x = 0; x < g.dims[0]; ++x)
                if (head->at(x, y, z) > -300.0f) {
                    if (y < nose[1]) nose = {x, y, z};
                    if (z == g.dims[2] - 1) top_is_air = false;
                }
    CHECK(nose[1] < 20);
    CHECK(std::abs(nose[0] - 128) < 8);
    CHECK(nose[2] < g.dims[2] / 2);
    CHECK(top_is_air);
}

TEST_CASE("real CT: every partitioner traces like the oracle") {
    if (!real_ct()) {
        MESSAGE(test::real_ct_absent);
        return;
    }
    MESSAGE("on the ", real_ct()->name, " CT, ", real_ct()->path);
    const volume<float>& ct = real_ct()->ct;
    const std::vector<ray> rays = ct_rays(ct.grid);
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

TEST_CASE("real CT: the OpenCL backend traces like the oracle") {
    if (!real_ct()) {
        MESSAGE(test::real_ct_absent);
        return;
    }
    MESSAGE("on the ", real_ct()->name, " CT, ", real_ct()->path);
    const volume<float>& ct = real_ct()->ct;
    const std::vector<ray> rays = ct_rays(ct.grid);
    const testing::scene s =
        testing::make_tree_scene(ct, octree(max_deviation(20.0)).partition_tree(ct));
    using device = testing::opencl_backend;
    testing::check_path_integrals<device>(s, s.structure, rays, 20.0);
    testing::check_region_lists<device>(s, s.structure, rays);
    testing::check_device_counts<device>(s, s.structure, rays);
    testing::check_path_integrals<device>(s, build_kdrope(s.parts, *s.tree), rays, 20.0);
    testing::check_path_integrals<device>(s, build_dda<density>(s.piecewise), rays, 20.0);
}
