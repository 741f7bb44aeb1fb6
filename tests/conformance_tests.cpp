// The conformance suite (testing/include/shell/testing/conformance.hpp) over the library's own
// partitioners on every backend: scalar, simd, one OpenCL device, a pool of them.
#include "support/custom_partitions.hpp"

#include "shell/baselines/dda.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/labels.hpp"
#include "shell/partitioners/bsp.hpp"
#include "shell/partitioners/custom.hpp"
#include "shell/partitioners/kdtree.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/partitioners/voxels.hpp"
#include "shell/testing/conformance.hpp"
#include "shell/testing/opencl_backend.hpp"
#include "shell/testing/simd_backend.hpp"

#include "shell/pipeline/simd_dispatch.hpp"

#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

namespace {

using namespace shell;

struct octree_lossless {
    static constexpr const char* name = "octree, max deviation 0";
    static constexpr double epsilon = 0.0;
    static auto make() { return partitioners::octree(partitioners::max_deviation(0.0)); }
};
struct octree_bounded {
    static constexpr const char* name = "octree, max deviation 40";
    static constexpr double epsilon = 40.0;
    static auto make() { return partitioners::octree(partitioners::max_deviation(40.0)); }
};
struct octree_paper {
    static constexpr const char* name = "octree, std-dev threshold 30";
    static constexpr double epsilon = std::numeric_limits<double>::infinity();
    static auto make() { return partitioners::octree(partitioners::std_dev_threshold(30.0)); }
};
struct kdtree_midpoint_lossless {
    static constexpr const char* name = "kd-tree sliding midpoint, max deviation 0";
    static constexpr double epsilon = 0.0;
    static auto make() { return partitioners::kdtree(partitioners::max_deviation(0.0)); }
};
struct kdtree_median_bounded {
    static constexpr const char* name = "kd-tree median of max spread, max deviation 40";
    static constexpr double epsilon = 40.0;
    static auto make() {
        return partitioners::kdtree(partitioners::max_deviation(40.0),
                                    partitioners::kd_splitter::median_of_max_spread);
    }
};
struct bsp_lossless {
    static constexpr const char* name = "bsp, max deviation 0";
    static constexpr double epsilon = 0.0;
    static auto make() { return partitioners::bsp(partitioners::max_deviation(0.0)); }
};
struct bsp_paper {
    static constexpr const char* name = "bsp, std-dev threshold 30";
    static constexpr double epsilon = std::numeric_limits<double>::infinity();
    static auto make() { return partitioners::bsp(partitioners::std_dev_threshold(30.0)); }
};
struct voxel_regions {
    static constexpr const char* name = "voxels";
    static constexpr double epsilon = 0.0;
    static auto make() { return partitioners::voxels{}; }
};
struct guillotine_boxes {
    static constexpr const char* name = "custom guillotine boxes";
    static constexpr double epsilon = std::numeric_limits<double>::infinity();
    static auto make() {
        return partitioners::custom(
            test::guillotine_boxes(testing::suite_volume<density>().grid, 25, 9));
    }
};

} // namespace

/// The simd backend as shellrt runs it: on the widest instruction set this CPU has.
struct widest_walks {
    static shell::simd::packet_walks walks() { return shell::pipeline::widest_packet_walks(); }
};

namespace hana = boost::hana;
using partitioner_policies =
    hana::tuple<hana::type<octree_lossless>, hana::type<octree_bounded>, hana::type<octree_paper>,
                hana::type<kdtree_midpoint_lossless>, hana::type<kdtree_median_bounded>,
                hana::type<bsp_lossless>, hana::type<bsp_paper>, hana::type<voxel_regions>,
                hana::type<guillotine_boxes>>;
using backends = hana::tuple<hana::type<shell::testing::scalar_backend>,
                             hana::type<shell::testing::simd_backend_on<widest_walks>>,
                             hana::type<shell::testing::opencl_backend>,
                             hana::type<shell::testing::pooled_backend>>;

TEST_CASE_TEMPLATE_APPLY(
    shell::testing::shell_conformance,
    shell::testing::combinations_of<partitioner_policies, shell::testing::all_attributes,
                                    shell::testing::all_structures, backends>);

namespace {

/// Shell in layout L on the simd backend as shellrt places it walks as packets, not silently ray by
/// ray, and a batch ending in a partial packet, with lanes that start inside, miss or run along
/// edges and corners, agrees with the same rays walked one by one (in double, from the same float
/// records).
template <class L, attribute A>
void check_shell_packets(const testing::scene<A>& s) {
    using structure = shell_structure<A, L>;
    const simd::packet_walks walks = shell::pipeline::widest_packet_walks();
    const auto shell = std::make_shared<const structure>(build_shell<A, L>(s.parts));
    const simd::resident<structure> packets(shell, walks.template of<structure>());
    const simd::resident<structure> one_by_one(shell, simd::packet_walk<structure>{});
    INFO("layout ", std::string(L::name));
    CHECK(std::string(packets.instruction_set()) == walks.instruction_set);
    CHECK(std::string(packets.instruction_set()) != "none");
    CHECK(packets.lanes() == walks.lanes);
    CHECK(std::string(one_by_one.instruction_set()) == "none");

    const grid& g = s.original.grid;
    std::vector<ray> rays = testing::adversarial_rays(g);
    for (const ray& r : testing::inside_rays(g, 40, 3)) rays.push_back(r);
    for (const ray& r : testing::random_rays(g, 40, 4)) rays.push_back(r);
    rays.resize((rays.size() / packets.lanes()) * packets.lanes() + packets.lanes() / 2 + 1,
                rays.front());
    const std::vector<float> mine = packets.path_integrals(rays);
    const std::vector<float> theirs = one_by_one.path_integrals(rays);
    const std::vector<shell_walk_counts> counts = packets.walk_counts(rays);
    const std::vector<shell_walk_counts> their_counts = one_by_one.walk_counts(rays);
    std::size_t different = 0, regions_differ = 0;
    for (std::size_t i = 0; i < rays.size(); ++i) {
        different += std::fabs(double(mine[i]) - theirs[i]) >
                     testing::float_walks::tolerance * (1.0 + std::fabs(double(theirs[i])));
        regions_differ += counts[i].regions != their_counts[i].regions;
    }
    CHECK(different == 0);
    // float and double may split an exact edge crossing differently on a few rays
    CHECK(regions_differ <= rays.size() / 20);
}

} // namespace

/// A scene of the suite's volume for attribute A, partitioned by a lossless octree (a label region
/// holds one label).
template <attribute A>
testing::scene<A> octree_scene() {
    const volume<float> v = testing::suite_volume<A>();
    return testing::make_tree_scene<A>(
        v, partitioners::octree(partitioners::max_deviation(0.0)).partition_tree(v));
}

TEST_CASE("simd: Shell walks as packets in every layout, a partial last packet included") {
    const auto densities = octree_scene<density>();
    check_shell_packets<paper_layout>(densities);
    check_shell_packets<faces_layout>(densities);
    check_shell_packets<compressed_layout>(densities);
    check_shell_packets<narrow_layout>(densities);
    const auto labels = octree_scene<label>();
    check_shell_packets<paper_layout>(labels);
    check_shell_packets<faces_layout>(labels);
    check_shell_packets<compressed_layout>(labels);
    check_shell_packets<narrow_layout>(labels);
}

namespace {

/// Label lengths of layout L's Shell over the BSP of `channels`, against the 3D-DDA's over the
/// voxels, on one backend: equal bit for bit (both add, per run of one channel, the same
/// difference of the same plane crossings; on the CPU the sums are double, so only the device's
/// float sums would show a per-region sum).
template <class L, class Place>
void check_channels_bit_exact(const volume<float>& channels, std::uint32_t count,
                              std::span<const ray> rays, Place place) {
    const hierarchical_partition hp =
        partitioners::bsp(partitioners::max_deviation(0.0)).partition_tree(channels);
    const partition<label> parts = make_partition<label>(channels, hp.boxes);
    const std::vector<float> shell = place(build_shell<label, L>(parts)).label_lengths(rays, count);
    const std::vector<float> kdrope =
        place(build_kdrope(parts, hp.tree)).label_lengths(rays, count);
    const std::vector<float> dda = place(build_dda<label>(channels)).label_lengths(rays, count);
    INFO("layout ", std::string(L::name));
    REQUIRE(shell.size() == dda.size());
    std::size_t differ = 0, kdrope_off = 0;
    double largest = 0.0;
    for (std::size_t i = 0; i < dda.size(); ++i) {
        differ += shell[i] != dda[i];
        kdrope_off += std::fabs(kdrope[i] - dda[i]) > 1e-4 * (1.0 + dda[i]);
        largest = std::max(largest, double(dda[i]));
    }
    CHECK(differ == 0);
    CHECK(kdrope_off == 0);
    CHECK(largest > 0.0);
}

} // namespace

TEST_CASE("labels: Shell's per-label lengths equal the 3D-DDA's bit for bit, a label left out") {
    const volume<float> labels = testing::suite_volume<label>();
    CHECK(label_values(labels) == std::vector<std::uint32_t>{0, 1, 2});
    // Channels 0 and 1 are labels 2 and 0; label 1 is left out and counts nowhere.
    const std::vector<std::uint32_t> chosen{2, 0};
    const volume<float> channels = label_channels(labels, chosen);
    std::vector<ray> rays = testing::adversarial_rays(labels.grid);
    for (const ray& r : testing::inside_rays(labels.grid, 200, 5)) rays.push_back(r);
    for (const ray& r : testing::random_rays(labels.grid, 400, 6)) rays.push_back(r);
    auto scalar = [](auto s) { return scalar::resident(std::move(s)); };
    auto simd = [](auto s) {
        using S = decltype(s);
        return simd::resident<S>(std::move(s), pipeline::widest_packet_walks().of<S>());
    };
    check_channels_bit_exact<paper_layout>(channels, 2, rays, scalar);
    check_channels_bit_exact<narrow_layout>(channels, 2, rays, scalar);
    check_channels_bit_exact<paper_layout>(channels, 2, rays, simd);
    check_channels_bit_exact<compressed_layout>(channels, 2, rays, simd);
    // In float (a device), where adding per region rather than per run would round differently.
    auto device = [](auto s) { return testing::opencl_backend::device().upload(std::move(s)); };
    check_channels_bit_exact<paper_layout>(channels, 2, rays, device);
    check_channels_bit_exact<narrow_layout>(channels, 2, rays, device);

    // The channels hold the chosen labels' lengths: label 1's voxels are channel 2 (none).
    const std::vector<float> lengths =
        scalar::resident(build_dda<label>(channels)).label_lengths(rays, 2);
    const std::vector<float> all =
        scalar::resident(
            build_dda<label>(label_channels(labels, std::vector<std::uint32_t>{0, 1, 2})))
            .label_lengths(rays, 3);
    std::size_t wrong = 0;
    for (std::size_t i = 0; i < rays.size(); ++i)
        wrong += lengths[2 * i] != all[3 * i + 2] || lengths[2 * i + 1] != all[3 * i];
    CHECK(wrong == 0);
}

TEST_CASE("labels: a label map refuses values that are not labels, and a label chosen twice") {
    volume<float> labels(grid{{2, 2, 1}, {1, 1, 1}, {0, 0, 0}});
    labels.values = {0, 1, 1, 3};
    CHECK(label_channels(labels, std::vector<std::uint32_t>{3}).values ==
          std::vector<float>{1, 1, 1, 0});
    CHECK_THROWS_WITH_AS(label_channels(labels, std::vector<std::uint32_t>{1, 1}),
                         "label 1 is chosen twice", std::invalid_argument);
    CHECK_THROWS_AS(label_channels(labels, std::vector<std::uint32_t>{}), std::invalid_argument);
    labels.values[2] = 1.5f;
    CHECK_THROWS_WITH_AS(label_values(labels),
                         "label map voxel 2 holds 1.500000, not a label (an integer from 0 to "
                         "16777215)",
                         std::invalid_argument);
    labels.values[2] = -1.0f;
    CHECK_THROWS_AS(label_values(labels), std::invalid_argument);
}
