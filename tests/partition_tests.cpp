// Partitions: the validator's messages, and the properties each partitioner promises.
#include "support/custom_partitions.hpp"

#include "shell/partition.hpp"
#include "shell/partitioners/bsp.hpp"
#include "shell/partitioners/criteria.hpp"
#include "shell/partitioners/custom.hpp"
#include "shell/partitioners/kdtree.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/partitioners/voxels.hpp"
#include "shell/phantom.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <limits>

using namespace shell;
using partitioners::max_deviation;
using partitioners::octree;
using partitioners::std_dev_threshold;

static_assert(partitioner<octree<max_deviation>>);
static_assert(partitioner<octree<std_dev_threshold>>);
static_assert(partitioner<partitioners::voxels>);
static_assert(partitioner<partitioners::custom>);
static_assert(hierarchical_partitioner<partitioners::kdtree<max_deviation>>);
static_assert(hierarchical_partitioner<partitioners::bsp<std_dev_threshold>>);
static_assert(hierarchical_partitioner<octree<max_deviation>>);
static_assert(!partitioner<int>);
static_assert(attribute<density> && attribute<label> && !attribute<float>);

TEST_CASE("the validator names the boxes of an overlap, a gap, or a box outside the grid") {
    const grid g{{4, 3, 2}, {1, 1, 1}, {0, 0, 0}};
    const box all{{0, 0, 0}, {3, 2, 1}};
    CHECK(validate_partition(g, std::vector<box>{all}).size() == 24);
    CHECK_THROWS_WITH_AS(validate_partition(g, std::vector<box>{all, {{1, 1, 1}, {1, 1, 1}}}),
                         "boxes 0 [0,0,0]..[3,2,1] and 1 [1,1,1]..[1,1,1] overlap at voxel (1,1,1)",
                         partition_error);
    CHECK_THROWS_WITH_AS(validate_partition(g, std::vector<box>{{{0, 0, 0}, {3, 2, 0}}}),
                         "partition leaves a gap: voxel (0,0,1) is in no box (12 voxels uncovered)",
                         partition_error);
    CHECK_THROWS_WITH_AS(validate_partition(g, std::vector<box>{{{0, 0, 0}, {4, 2, 1}}}),
                         "box 0 [0,0,0]..[4,2,1] lies outside the grid 4x3x2", partition_error);
    CHECK_THROWS_WITH_AS(validate_partition(g, std::vector<box>{{{2, 0, 0}, {1, 2, 1}}}),
                         "box 0 [2,0,0]..[1,2,1] is empty", partition_error);
    // Sizes that add up to the grid's, one layer twice and the other not at all: the parallel
    // scan finds the voxels no box painted, and the message is the box-by-box pass's.
    const box layer{{0, 0, 0}, {3, 2, 0}};
    CHECK_THROWS_WITH_AS(validate_partition(g, std::vector<box>{layer, layer}),
                         "boxes 0 [0,0,0]..[3,2,0] and 1 [0,0,0]..[3,2,0] overlap at voxel (0,0,0)",
                         partition_error);
    const volume<float> v(g, 1.0f);
    CHECK_THROWS_AS(make_partition<density>(
                        v, partitioners::custom({{{0, 0, 0}, {3, 2, 0}}, {{0, 0, 0}, {0, 0, 1}}})),
                    partition_error);
}

TEST_CASE("NaN or infinite densities are refused, naming the voxel") {
    volume<float> v = thorax_phantom({8, 8, 8});
    v.at(3, 4, 5) = std::numeric_limits<float>::quiet_NaN();
    CHECK_THROWS_WITH_AS(make_partition<density>(v, partitioners::voxels{}),
                         "volume value at voxel (3,4,5) is not finite", std::invalid_argument);
    v.at(3, 4, 5) = std::numeric_limits<float>::infinity();
    CHECK_THROWS_AS(make_partition<density>(v, octree(max_deviation(0.0))), std::invalid_argument);
}

TEST_CASE("criteria refuse negative or non-finite thresholds") {
    CHECK_THROWS_AS(max_deviation(-1.0), std::invalid_argument);
    CHECK_THROWS_AS(std_dev_threshold(std::numeric_limits<double>::quiet_NaN()),
                    std::invalid_argument);
}

namespace {

/// Every octree region is a cell of the cube 2^k covering the grid, clipped to the grid: some
/// power of two s divides lo on every axis, and the box spans s voxels on every axis but where it
/// is cut short by the grid's far face.
void check_octree_cells(const grid& g, const std::vector<box>& boxes) {
    int side = 1;
    while (side < std::max({g.dims[0], g.dims[1], g.dims[2]})) side *= 2;
    std::size_t not_cells = 0;
    for (const box& b : boxes) {
        const index3 d = b.extent();
        bool cell = false;
        for (int s = 1; s <= side && !cell; s *= 2) {
            cell = true;
            for (int a = 0; a < 3; ++a)
                cell = cell && b.lo[a] % s == 0 &&
                       (d[a] == s || (d[a] < s && b.hi[a] == g.dims[a] - 1));
        }
        not_cells += !cell;
    }
    CHECK(not_cells == 0);
}

} // namespace

TEST_CASE("the octree covers the grid with cells that meet the criterion") {
    const volume<float> ct = thorax_phantom({37, 29, 23});
    for (double eps : {0.0, 15.0, 60.0, 400.0}) {
        CAPTURE(eps);
        const auto boxes = octree(max_deviation(eps)).partition(ct);
        const auto p = make_partition<density>(ct, boxes);
        check_octree_cells(ct.grid, boxes);
        std::size_t violations = 0;
        for (std::size_t id = 0; id < p.boxes.size(); ++id)
            for_each_voxel(p.boxes[id], [&](const index3& v) {
                violations += std::fabs(double(ct.at(v)) - double(p.values[id])) > eps;
            });
        CHECK(violations == 0);
        CHECK(p.mean_voxels_per_region() >= 1.0);
    }
    for (double t : {0.0, 5.0, 50.0}) {
        CAPTURE(t);
        const auto boxes = octree(std_dev_threshold(t)).partition(ct);
        validate_partition(ct.grid, boxes);
        for (const box& b : boxes) {
            const auto s = partitioners::statistics(ct, b);
            CHECK((b.voxel_count() == 1 || s.std_dev() <= t));
            if (t == 0.0) CHECK(s.min == s.max);
        }
    }
}

TEST_CASE("looser criteria give fewer, larger regions, and noise-free scenes compress losslessly") {
    const volume<float> ct = thorax_phantom({64, 64, 32});
    std::size_t previous = ct.grid.voxel_count() + 1;
    for (double eps : {0.0, 20.0, 100.0, 1000.0}) {
        const std::size_t regions = octree(max_deviation(eps)).partition(ct).size();
        CHECK(regions < previous);
        previous = regions;
    }
    const volume<float> clean = thorax_phantom({64, 64, 32}, {1.953, 1.953, 2.5}, 0.0);
    const auto p = make_partition<density>(clean, octree(max_deviation(0.0)));
    CHECK(p.mean_voxels_per_region() > 4.0);
}

TEST_CASE("the voxels partitioner gives every voxel its own region") {
    const volume<float> ct = thorax_phantom({5, 3, 2});
    const auto p = make_partition<density>(ct, partitioners::voxels{});
    CHECK(p.regions() == 30);
    for (std::size_t id = 0; id < p.regions(); ++id) {
        CHECK(p.boxes[id].voxel_count() == 1);
        CHECK(p.values[id] == ct.at(p.boxes[id].lo));
    }
}

TEST_CASE("custom partitions keep the user's boxes and form region means") {
    const volume<float> ct = thorax_phantom({12, 9, 7});
    const auto boxes = test::guillotine_boxes(ct.grid, 10, 3);
    const auto p = make_partition<density>(ct, partitioners::custom(boxes));
    CHECK(p.boxes == boxes);
    for (std::size_t id = 0; id < boxes.size(); ++id) {
        double sum = 0.0;
        for_each_voxel(boxes[id], [&](const index3& v) { sum += ct.at(v); });
        CHECK(p.values[id] == doctest::Approx(sum / double(boxes[id].voxel_count())));
    }
}

TEST_CASE("a label region must be uniform and hold an integer label") {
    volume<float> labels(grid{{4, 1, 1}, {1, 1, 1}, {0, 0, 0}}, 2.0f);
    CHECK(make_partition<label>(labels, std::vector<box>{{{0, 0, 0}, {3, 0, 0}}}).values[0] == 2u);
    labels.at(3, 0, 0) = 5.0f;
    CHECK_THROWS_WITH_AS(make_partition<label>(labels, std::vector<box>{{{0, 0, 0}, {3, 0, 0}}}),
                         doctest::Contains("more than one label"), std::invalid_argument);
    labels.values.assign(4, 2.5f);
    CHECK_THROWS_WITH_AS(make_partition<label>(labels, std::vector<box>{{{0, 0, 0}, {3, 0, 0}}}),
                         doctest::Contains("not an integer"), std::invalid_argument);
}

TEST_CASE("kd-tree and BSP partitions cover the grid with regions that meet the criterion") {
    const volume<float> ct = thorax_phantom({37, 29, 23});
    for (double eps : {0.0, 15.0, 120.0}) {
        CAPTURE(eps);
        const max_deviation criterion(eps);
        const std::vector<hierarchical_partition> partitions{
            partitioners::kdtree(criterion).partition_tree(ct),
            partitioners::kdtree(criterion, partitioners::kd_splitter::median_of_max_spread)
                .partition_tree(ct),
            partitioners::bsp(criterion).partition_tree(ct)};
        for (const hierarchical_partition& hp : partitions) {
            validate_split_tree(ct.grid, hp.tree, hp.boxes);
            const auto p = make_partition<density>(ct, hp.boxes);
            std::size_t violations = 0;
            for (std::size_t id = 0; id < p.boxes.size(); ++id)
                for_each_voxel(p.boxes[id], [&](const index3& v) {
                    violations += std::fabs(double(ct.at(v)) - double(p.values[id])) > eps;
                });
            CHECK(violations == 0);
        }
    }
}

TEST_CASE("the BSP needs markedly fewer regions than the stock splitters for the same criterion") {
    const volume<float> ct = thorax_phantom({64, 64, 32});
    for (double t : {10.0, 40.0}) {
        CAPTURE(t);
        const std_dev_threshold criterion(t);
        const std::size_t bsp_regions = partitioners::bsp(criterion).partition(ct).size();
        const std::size_t midpoint = partitioners::kdtree(criterion).partition(ct).size();
        const std::size_t median =
            partitioners::kdtree(criterion, partitioners::kd_splitter::median_of_max_spread)
                .partition(ct)
                .size();
        const std::size_t cells = octree(criterion).partition(ct).size();
        MESSAGE("std-dev ", t, ": bsp ", bsp_regions, ", kd midpoint ", midpoint, ", kd median ",
                median, ", octree ", cells);
        CHECK(double(bsp_regions) < 0.75 * double(std::min(midpoint, median)));
        CHECK(midpoint < cells);
    }
}

TEST_CASE("a partition formed through its split tree is the one formed from its boxes") {
    const volume<float> ct = thorax_phantom({37, 29, 23});
    const hierarchical_partition hp = partitioners::bsp(max_deviation(15.0)).partition_tree(ct);
    const partition<density> by_tree = make_partition<density>(ct, hp);
    const partition<density> by_boxes = make_partition<density>(ct, hp.boxes);
    CHECK(by_tree.boxes == by_boxes.boxes);
    CHECK(by_tree.values == by_boxes.values);
    // A tree whose leaf is not its region's box, and boxes that are not the tree's leaves.
    hierarchical_partition wrong_leaf = hp;
    wrong_leaf.boxes[0].hi[0] += 1;
    CHECK_THROWS_AS(make_partition<density>(ct, wrong_leaf), std::invalid_argument);
    hierarchical_partition missing = hp;
    missing.boxes.pop_back();
    CHECK_THROWS_AS(make_partition<density>(ct, missing), std::invalid_argument);
}

TEST_CASE("kd-tree and BSP refuse NaN values") {
    volume<float> v = thorax_phantom({8, 8, 8});
    v.at(1, 2, 3) = std::numeric_limits<float>::quiet_NaN();
    CHECK_THROWS_WITH_AS(partitioners::bsp(max_deviation(0.0)).partition(v),
                         "volume value at voxel (1,2,3) is not finite", std::invalid_argument);
    CHECK_THROWS_AS(partitioners::kdtree(max_deviation(0.0)).partition(v), std::invalid_argument);
}

TEST_CASE("the top-down refinement on every core numbers nodes and regions as the serial one") {
    // Large enough that the top cuts are refined on threads (cells of 2^16 voxels and more).
    const volume<float> v = thorax_phantom({96, 80, 64});
    const partitioners::summed_volume sums(v);
    const auto is_region = [&](const box& cell) {
        return cell.voxel_count() == 1 || sums.squared_deviation(cell) <= 1e-9 * cell.voxel_count();
    };
    const auto choose = [](const box& cell, int depth) {
        const int axis = (longest_axis(cell) + depth) % 3; // uneven halves too
        const int cut = cell.extent()[axis] > 1 ? axis : longest_axis(cell);
        return cell_cut<int>{cut, cell.lo[cut] + std::max(1, cell.extent()[cut] / 3), depth + 1,
                             depth + 1};
    };
    const hierarchical_partition parallel = refine_top_down(v.grid, 0, is_region, choose);
    const hierarchical_partition serial =
        shell::detail::refine_serially(grid_box(v.grid), 0, is_region, choose);
    REQUIRE(parallel.boxes.size() > 1000);
    CHECK(parallel.boxes == serial.boxes);
    REQUIRE(parallel.tree.nodes.size() == serial.tree.nodes.size());
    bool same = true;
    for (std::size_t i = 0; i < serial.tree.nodes.size(); ++i) {
        const split_node &a = parallel.tree.nodes[i], &b = serial.tree.nodes[i];
        same = same && a.axis == b.axis && a.position == b.position && a.left == b.left &&
               a.right == b.right && a.region == b.region;
    }
    CHECK(same);
    validate_split_tree(v.grid, parallel.tree, parallel.boxes);
}
