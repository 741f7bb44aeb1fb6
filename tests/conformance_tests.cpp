// The conformance suite (testing/include/shell/testing/conformance.hpp) over the library's own
// partitioners on every backend: scalar, simd, one OpenCL device, a pool of them.
#include "support/custom_partitions.hpp"

#include "shell/partitioners/bsp.hpp"
#include "shell/partitioners/custom.hpp"
#include "shell/partitioners/kdtree.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/partitioners/voxels.hpp"
#include "shell/testing/conformance.hpp"
#include "shell/testing/opencl_backend.hpp"
#include "shell/testing/simd_backend.hpp"

#include "simd_dispatch.hpp"

#include <limits>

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
    static shell::simd::packet_walks walks() { return shellrt::widest_packet_walks(); }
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
