// One batch of rays on several OpenCL devices (multi_device.hpp): the same results as one device,
// every ray traced once, in order, by devices chosen as documented. Run with
// POCL_DEVICES="pthread pthread basic" (ctest opencl.several_pocl_devices) these cases see three
// PoCL devices of unequal speed; alone they see whatever devices the machine has.
#include "shell/backends/multi_device.hpp"
#include "shell/partitioners/mesh_voxels.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/phantom.hpp"
#include "shell/testing/opencl_backend.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

using namespace shell;

namespace {

/// The devices the pool under test opens: $SHELL_OPENCL_DEVICES, else every device.
opencl::device_pool test_pool() {
    const char* env = std::getenv("SHELL_OPENCL_DEVICES");
    opencl::device_pool pool(env && *env ? env : "all");
    if (const char* least = std::getenv("SHELL_TEST_MIN_DEVICES"))
        REQUIRE(pool.size() >= std::size_t(std::atoi(least)));
    pool.min_chunk = 997; // many small grabs, so that every device takes part
    return pool;
}

testing::scene<> phantom_scene() {
    const volume<float> v = thorax_phantom({37, 29, 23});
    return testing::make_tree_scene(
        v, partitioners::octree(partitioners::max_deviation(20.0)).partition_tree(v));
}

} // namespace

TEST_CASE("several OpenCL devices: one batch traced like one device, every ray once, in order") {
    const testing::scene<> s = phantom_scene();
    const std::vector<ray> rays = testing::random_rays(s.original.grid, 200003, 5);
    opencl::context one({}, nullptr);
    const std::vector<float> alone = one.upload(s.structure).path_integrals(rays);

    opencl::device_pool pool = test_pool();
    auto spread = pool.upload(s.structure);
    const std::vector<float> together = spread.path_integrals(rays);
    REQUIRE(together.size() == rays.size());
    bool same_devices = true;
    for (std::size_t d = 0; d < pool.size(); ++d)
        same_devices = same_devices && pool[d].device().name == one.device().name;
    if (same_devices) {
        CHECK(together == alone); // bit for bit
    } else {
        std::size_t off = 0;
        for (std::size_t i = 0; i < rays.size(); ++i)
            off += std::fabs(together[i] - alone[i]) > 1e-5f * (1.0f + std::fabs(alone[i]));
        CHECK(off == 0);
    }
    std::size_t traced = 0;
    for (const opencl::device_share& share : spread.last_shares()) {
        CAPTURE(share.device);
        traced += share.rays;
        CHECK(share.chunks > 0); // with ~200 grabs no device is left idle
        CHECK(share.kernel_s > 0.0);
        CHECK(share.busy_s <= spread.last_wall_seconds());
    }
    CHECK(traced == rays.size());
    testing::check_path_integrals<testing::opencl_backend>(s, s.structure, rays, 20.0);
}

TEST_CASE("several OpenCL devices: first hits on a mesh like one device") {
    triangle_mesh tetra;
    tetra.points = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    tetra.triangles = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
    const partitioners::voxelized_mesh vm = partitioners::voxelize_mesh(tetra, 16);
    const auto structure = build_shell(vm.parts);
    std::vector<ray> rays = testing::random_rays(vm.scene.grid, 50000, 9);
    opencl::context one({}, nullptr);
    const opencl::device_mesh mesh = one.upload_mesh(vm.scene);
    auto alone_resident = one.upload(structure);
    opencl::device_pool pool = test_pool();
    auto spread = pool.upload(structure);
    for (bool any : {false, true}) {
        CAPTURE(any);
        const std::vector<hit> alone = alone_resident.first_hits(rays, mesh, any);
        const std::vector<hit> together = spread.first_hits(rays, vm.scene, any);
        std::size_t found = 0, differ = 0;
        for (std::size_t i = 0; i < rays.size(); ++i) {
            found += alone[i].found();
            differ += together[i].found() != alone[i].found() ||
                      std::fabs(together[i].t - alone[i].t) > 1e-5f * (1.0f + alone[i].t);
        }
        CHECK(found > 1000);
        CHECK(differ == 0);
    }
}

TEST_CASE("several OpenCL devices: chosen by list, by \"all\" and by \"all:TEXT\"") {
    const std::size_t count = opencl::devices().size();
    CHECK(opencl::select_devices("all").size() == count);
    CHECK(opencl::select_devices("0").size() == 1);
    CHECK(opencl::select_devices("all:portable computing").size() >= 1);
    CHECK_THROWS_WITH_AS(opencl::select_devices("0,0"), doctest::Contains("named twice"),
                         opencl::error);
    CHECK_THROWS_WITH_AS(opencl::select_devices("all:quantum"),
                         doctest::Contains("no device matches \"quantum\""), opencl::error);
    CHECK_THROWS_WITH_AS(opencl::select_devices("0,,1"), doctest::Contains("empty device name"),
                         opencl::error);
    CHECK_THROWS_AS(opencl::select_devices(std::to_string(count)), opencl::error);
}

TEST_CASE("several OpenCL devices: an invalid ray is refused by its index, nothing traced") {
    const testing::scene<> s = phantom_scene();
    opencl::device_pool pool = test_pool();
    auto spread = pool.upload(s.structure);
    std::vector<ray> rays = testing::random_rays(s.original.grid, 30000, 2);
    rays[23456].direction = {0.0f, 0.0f, 0.0f};
    CHECK_THROWS_WITH_AS(spread.path_integrals(rays), doctest::Contains("ray 23456 is invalid"),
                         invalid_ray);
    CHECK(spread.path_integrals(std::vector<ray>{}).empty());
}
