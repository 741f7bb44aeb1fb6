// The OpenCL backend's own contract: record layouts agree between host and device, devices are
// chosen as documented, and every failure is a clear error. Its walks are judged by the
// conformance suite (conformance_tests.cpp) and the lung tests.
#include "shell/testing/opencl_backend.hpp"

#include "shell/partitioners/octree.hpp"
#include "shell/phantom.hpp"

#include "support/scratch.hpp"

#include <doctest/doctest.h>

#include <cstdlib>
#include <filesystem>
#include <iterator>
#include <limits>
#include <string>

using namespace shell;
using testing::opencl_backend;

namespace {

testing::scene<> small_scene() {
    const volume<float> v = thorax_phantom({19, 13, 11});
    return testing::make_tree_scene(
        v, partitioners::octree(partitioners::max_deviation(30.0)).partition_tree(v));
}

/// Sets an environment variable for one scope.
struct scoped_env {
    std::string name;
    explicit scoped_env(std::string n, const std::string& value) : name(std::move(n)) {
        setenv(name.c_str(), value.c_str(), 1);
    }
    ~scoped_env() { unsetenv(name.c_str()); }
};

} // namespace

TEST_CASE("OpenCL: host and device lay out every shared record alike") {
    // The host's layout is the documented one...
    CHECK(sizeof(shell_unit) == 16);
    CHECK(alignof(shell_unit) == 16);
    CHECK(offsetof(shell_unit, base) == 8);
    CHECK(offsetof(shell_unit, attribute) == 12);
    CHECK(sizeof(kdrope_node) == 8);
    CHECK(sizeof(kdrope_leaf) == 48);
    CHECK(offsetof(kdrope_leaf, rope) == 16);
    CHECK(sizeof(shell_ray_record) == 32);
    CHECK(offsetof(shell_ray_record, t_min) == 24);
    CHECK(sizeof(shell_visit_record) == 16);
    // ...and the device's, read back from a probe kernel, equals it entry by entry.
    opencl::context& c = opencl_backend::device();
    const std::vector<cl_uint> host = opencl::host_layout();
    const std::vector<cl_uint> device = c.device_layout(c.program("as_float(bits)"));
    REQUIRE(device.size() == host.size());
    for (std::size_t i = 0; i < host.size(); ++i) {
        INFO("SHELL_DEVICE_LAYOUT entry ", i);
        CHECK(device[i] == host[i]);
    }
}

TEST_CASE("OpenCL: devices are chosen by index, by name and by SHELL_OPENCL_DEVICE") {
    const std::vector<opencl::device_info> all = opencl::devices();
    REQUIRE(!all.empty());
    MESSAGE("OpenCL devices: ", all.size(), "; first: ", all.front().description());
    CHECK(opencl::select_device("0").name == all.front().name);
    CHECK(opencl::select_device(all.back().name).index == all.back().index);
    {
        const scoped_env env("SHELL_OPENCL_DEVICE", std::to_string(all.back().index));
        CHECK(opencl::select_device().index == all.back().index);
    }
    CHECK_THROWS_WITH_AS(opencl::select_device("no such device anywhere"),
                         doctest::Contains("no device matches"), opencl::error);
    const std::string past_the_end = std::to_string(all.size());
    CHECK_THROWS_WITH_AS(opencl::select_device(past_the_end),
                         doctest::Contains(("no device " + past_the_end).c_str()), opencl::error);
    const scoped_env env("SHELL_OPENCL_DEVICE", "no such device anywhere");
    CHECK_THROWS_AS(opencl::context{}, opencl::error);
}

TEST_CASE("OpenCL: a kernel build failure reports the build log") {
    opencl::context& c = opencl_backend::device();
    try {
        c.program("undeclared_decoder(bits)");
        FAIL("the build should fail");
    } catch (const opencl::error& e) {
        const std::string what = e.what();
        CHECK(what.find("kernel build failed") != std::string::npos);
        CHECK(what.find("undeclared_decoder") != std::string::npos);
    }
}

TEST_CASE("OpenCL: build options from $SHELL_OPENCL_OPTIONS reach the compiler, bad ones fail") {
    opencl::context c;
    {
        const scoped_env env("SHELL_OPENCL_OPTIONS", "-DSHELL_TEST_OPTION=1");
        CHECK(c.build_options() == "-cl-std=CL1.2 -DSHELL_TEST_OPTION=1");
        c.extra_build_options = "-cl-mad-enable";
        CHECK(c.build_options() == "-cl-std=CL1.2 -DSHELL_TEST_OPTION=1 -cl-mad-enable");
        // Compiled under these options, and the program still walks: the options are in its key.
        const auto s = testing::make_scene(thorax_phantom({9, 8, 7}), {{{0, 0, 0}, {8, 7, 6}}});
        const std::vector<ray> rays = testing::random_rays(s.parts.grid, 50, 2);
        const std::vector<float> on_device = c.upload(s.structure).path_integrals(rays);
        const std::vector<float> on_host = scalar::path_integrals(s.structure, rays);
        for (std::size_t i = 0; i < rays.size(); ++i)
            CHECK(on_device[i] == doctest::Approx(on_host[i]).epsilon(1e-4));
    }
    c.extra_build_options = "-no-such-compiler-option";
    CHECK_THROWS_WITH_AS(c.program("as_float(bits)"), doctest::Contains("kernel build failed"),
                         opencl::error);
}

TEST_CASE("OpenCL: $SHELL_OPENCL_DUMP receives each program built, named by its layout") {
    const std::filesystem::path folder = test::scratch_file("shell-opencl-tests", "dump");
    std::filesystem::remove_all(folder);
    std::filesystem::create_directories(folder);
    opencl::context c;
    {
        const scoped_env env("SHELL_OPENCL_DUMP", folder.string());
        c.program("as_float(bits)", compressed_layout::name);
    }
    std::vector<std::filesystem::path> files;
    for (const auto& entry : std::filesystem::directory_iterator(folder))
        files.push_back(entry.path());
    REQUIRE(files.size() == 1);
    CHECK(files[0].filename().string().starts_with(std::string(compressed_layout::name) + "-"));
    CHECK(std::filesystem::file_size(files[0]) > 0);
    c.program("as_float(bits)"); // built without the variable: nothing more is written
    CHECK(std::distance(std::filesystem::directory_iterator(folder),
                        std::filesystem::directory_iterator()) == 1);
}

TEST_CASE("OpenCL: more memory than the device allocates is refused before allocating") {
    opencl::context& c = opencl_backend::device();
    const std::uint64_t too_much = c.device().max_allocation + 1;
    CHECK_THROWS_WITH_AS(c.allocate(std::size_t(too_much), "a test buffer"),
                         doctest::Contains("allocates at most"), opencl::error);
}

TEST_CASE("OpenCL: invalid rays are refused, naming the ray") {
    const testing::scene<> s = small_scene();
    auto resident = opencl_backend::device().upload(s.structure);
    std::vector<ray> rays = testing::random_rays(s.original.grid, 8, 3);
    rays[5].origin[1] = std::numeric_limits<float>::quiet_NaN();
    CHECK_THROWS_WITH_AS(resident.path_integrals(rays), doctest::Contains("ray 5 is invalid"),
                         invalid_ray);
    // Valid on the host, but the direction underflows the device's float index space.
    std::vector<ray> tiny(1);
    tiny[0].direction = {1e-39f, 0.0f, 0.0f};
    CHECK_THROWS_WITH_AS(resident.path_integrals(tiny), doctest::Contains("float precision"),
                         invalid_ray);
    CHECK(resident.path_integrals(std::vector<ray>{}).empty());
}

TEST_CASE("OpenCL: results do not depend on the work-group size or on batching") {
    const testing::scene<> s = small_scene();
    opencl::context c({}, nullptr);
    auto resident = c.upload(s.structure);
    const std::vector<ray> rays = testing::random_rays(s.original.grid, 5003, 11);
    const std::vector<float> chosen = resident.path_integrals(rays);
    c.set_work_group_size(64);
    const std::vector<float> grouped = resident.path_integrals(rays);
    CHECK(chosen == grouped);
    CHECK(resident.last_timing().kernel_s > 0.0);
    testing::check_path_integrals<opencl_backend>(s, s.structure, rays, 30.0);
}
