// The OpenCL backend's own contract: record layouts agree between host and device, devices are
// chosen as documented, and every failure is a clear error. Its walks are judged by the
// conformance suite (conformance_tests.cpp) and the lung tests.
#include "shell/testing/opencl_backend.hpp"

#include "shell/backends/scalar.hpp"
#include "shell/gradients.hpp"
#include "shell/hounsfield.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/phantom.hpp"

#include "support/scratch.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iterator>
#include <limits>
#include <random>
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

namespace {

double gradient_component(const ray_gradient& g, int k) {
    if (k < 3) return g.d_origin[std::size_t(k)];
    if (k < 6) return g.d_direction[std::size_t(k - 3)];
    return k == 6 ? g.d_t_min : g.d_t_max;
}

} // namespace

TEST_CASE("OpenCL: ray gradients and the back projection equal the scalar backend's in float") {
    // Attenuation (no cancelling signs), on a grid whose index space is the world scaled by
    // powers of two: host and device walk the same rays, so a ray on a lattice plane (the
    // adversarial ones) lies on it for both, and what differs is float arithmetic alone.
    volume<float> mu = thorax_phantom({21, 17, 11}, {0.5, 1.0, 2.0});
    mu.grid.origin = {0.25, 0.5, 1.0};
    to_attenuation(mu);
    const dda_structure<> dda = build_dda(mu);
    std::vector<ray> rays = testing::random_rays(mu.grid, 1500, 31);
    for (const ray& r : testing::inside_rays(mu.grid, 500, 32)) rays.push_back(r);
    for (const ray& r : testing::adversarial_rays(mu.grid)) rays.push_back(r);
    const std::span<const ray> span(rays);
    auto resident = opencl_backend::device().upload(dda);

    SUBCASE("gradients: the same plane crossings, summed in float") {
        const std::vector<ray_gradient> host = scalar::path_gradients(dda, span);
        const std::vector<ray_gradient> device = resident.path_gradients(span);
        REQUIRE(device.size() == rays.size());
        // A ray within float rounding of a voxel edge may cross its two planes in the other
        // order on the device (a kink of the integral): its derivatives may differ there.
        std::size_t differing = 0, moving = 0;
        for (std::size_t i = 0; i < rays.size(); ++i) {
            CHECK(device[i].value == doctest::Approx(host[i].value).epsilon(1e-5).scale(1e-2));
            double scale = 0.0;
            for (int k = 0; k < 8; ++k)
                scale = std::max(scale, std::fabs(gradient_component(host[i], k)));
            moving += scale > 1e-3 ? 1 : 0;
            bool same = true;
            for (int k = 0; k < 8; ++k) {
                const double a = gradient_component(host[i], k);
                const double b = gradient_component(device[i], k);
                REQUIRE(std::isfinite(b));
                if (std::fabs(a - b) > 1e-4 * scale + 1e-7) same = false;
            }
            differing += same ? 0 : 1;
        }
        MESSAGE(differing, " of ", rays.size(), " rays' derivatives differ beyond float rounding");
        CHECK(moving * 2 > rays.size());
        CHECK(differing * 100 <= rays.size());
    }

    SUBCASE("the back projection, and <A x, y> = <x, A^T y> in float") {
        std::mt19937 rng(7);
        std::normal_distribution<float> normal;
        std::vector<float> y(rays.size());
        for (float& w : y) w = normal(rng);
        std::vector<double> wide(y.begin(), y.end()), magnitude(y.size());
        for (std::size_t i = 0; i < y.size(); ++i) magnitude[i] = std::fabs(wide[i]);
        const std::vector<double> host =
            scalar::back_project(dda, span, std::span<const double>(wide));
        const std::vector<double> scale =
            scalar::back_project(dda, span, std::span<const double>(magnitude));
        const std::vector<float> device = resident.back_project(span, std::span<const float>(y));
        REQUIRE(device.size() == host.size());
        const double largest = *std::max_element(scale.begin(), scale.end());
        // A float sum of n terms is within n x 2^-24 of their magnitudes: a voxel's hundreds of
        // rays, added in whatever order the device's atomics take them.
        std::size_t wrong = 0;
        for (std::size_t v = 0; v < host.size(); ++v)
            wrong += std::fabs(host[v] - double(device[v])) > 1e-4 * scale[v] + 1e-7 * largest;
        CHECK(largest > 1.0);
        CHECK(wrong == 0);
        const std::vector<float> ax = resident.path_integrals(rays);
        double left = 0.0, right = 0.0, terms = 0.0;
        for (std::size_t i = 0; i < rays.size(); ++i) {
            left += double(ax[i]) * y[i];
            terms += std::fabs(double(ax[i]) * y[i]);
        }
        for (std::size_t v = 0; v < device.size(); ++v) right += double(mu.values[v]) * device[v];
        CHECK(std::fabs(left - right) <= 1e-5 * terms);
        CHECK_THROWS_AS(resident.back_project(span, std::span<const float>(y).first(3)),
                        std::invalid_argument);
    }
}

namespace {

/// A program of `source` built with argument information, as the walks' programs are.
cl::Program program_of(const std::string& source) {
    const cl::Device device = opencl_backend::device().device().handle;
    cl::Program program(cl::Context(device), source);
    program.build(std::vector<cl::Device>{device}, "-cl-std=CL1.2 -cl-kernel-arg-info");
    return program;
}

/// A walk kernel's first eight parameters as kernel_arg names them, then `rest`.
std::string walk_kernel(const std::string& name, const std::string& output,
                        const std::string& rest) {
    return "__kernel void " + name +
           "(__global const uint* units, __global const uint* unused, __global const float* rays, "
           "uint n, int4 dims, float4 spacing, __global uint* flags, __global float* " +
           output + rest + ") { flags[0] = n; }\n";
}

} // namespace

TEST_CASE("OpenCL: every walk kernel's parameters stand where kernel_arg places them, by name") {
    // The walks' own programs pass (program() checks each one it builds).
    opencl::context& c = opencl_backend::device();
    for (const char* layout : {"paper", "narrow"})
        CHECK_NOTHROW(opencl::check_kernel_args(c.program("as_float(bits)", layout)));
    // A kernel laid out as kernel_arg says passes; one whose mode input is misnamed, or whose
    // output and mode input are swapped, does not.
    CHECK_NOTHROW(opencl::check_kernel_args(
        program_of(walk_kernel("good_channels", "output", ", uint channels"))));
    CHECK_THROWS_WITH_AS(opencl::check_kernel_args(program_of(
                             walk_kernel("bad_channels", "output", ", uint channel_count"))),
                         "OpenCL: argument 8 of kernel bad_channels is named channel_count, which "
                         "opencl::kernel_arg does not place there",
                         std::logic_error);
    CHECK_THROWS_WITH_AS(opencl::check_kernel_args(program_of(walk_kernel(
                             "swapped_visits", "offsets", ", __global const uint* output"))),
                         doctest::Contains("argument 7 of kernel swapped_visits is named offsets"),
                         std::logic_error);
    // bind() refuses an argument where the kernel's parameter at its position has another name:
    // slot 8 of a channels kernel is not a back projection's weights.
    cl::Kernel channels(program_of(walk_kernel("good_channels", "output", ", uint channels")),
                        "good_channels");
    CHECK_NOTHROW(opencl::bind(channels, opencl::kernel_arg::channel_count, cl_uint(3)));
    CHECK_THROWS_WITH_AS(opencl::bind(channels, opencl::kernel_arg::weights, cl_uint(3)),
                         "OpenCL: argument 8 of kernel good_channels is not weights",
                         std::logic_error);
}
