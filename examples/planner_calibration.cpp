// The planner's measurements on this machine: what a DDA voxel step, a Shell crossing, a voxel
// of BSP partition and a shell unit built cost on the scalar backend, and, per tolerance, what
// the calibrated partition gives (regions, voxels per region, regions per ray against the DDA's
// voxel steps, bytes, build and trace time, the error on every body pixel against the exact DDA).
// Its output is docs/results/planner-calibration.md; the constants of
// planner/include/shell/planner/cost_model.hpp come from it.
//
//   planner_calibration CT.mha [--views N] [--size PIXELS] [--tolerance E ...]
#include "timing.hpp"

#include "shell/hounsfield.hpp"
#include "shell/io/metaimage.hpp"
#include "shell/planner/drr_planner.hpp"

#include <CLI/CLI.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

using shell::examples::best_of_three;
using shell::examples::seconds_since;

int main(int argc, char** argv) {
    CLI::App app{"shell planner calibration: per-step costs and the tolerance frontier"};
    std::string path;
    int views = 4, size = 512;
    std::vector<double> tolerances{0.001, 0.005, 0.01, 0.02, 0.05};
    app.add_option("CT", path, "a MetaImage CT in HU")->required();
    app.add_option("--views", views, "views about the volume")->capture_default_str();
    app.add_option("--size", size, "detector pixels per side")->capture_default_str();
    app.add_option("--tolerance", tolerances, "tolerances to calibrate")->capture_default_str();
    CLI11_PARSE(app, argc, argv);
    try {
        using namespace shell;
        volume<float> v = io::read_metaimage(path);
        to_attenuation(v);
        const unsigned threads = shell::hardware_threads();
        std::vector<drr_view> all;
        for (int k = 0; k < views; ++k) {
            drr_geometry g;
            const double a = 2.0 * 3.14159265358979 * k / views;
            g.normal = {std::sin(a), -std::cos(a), 0.0};
            g.resolution = {size, size};
            all.push_back(view_of(g, v.grid));
        }
        std::vector<ray> rays;
        for (const drr_view& view : all) {
            const std::vector<ray> r = drr_rays(view);
            rays.insert(rays.end(), r.begin(), r.end());
        }
        const double n = double(rays.size()), voxels = double(v.grid.voxel_count());
        std::printf("%s: %d x %d x %d voxels, %d views of %d^2 (%zu rays), %u threads\n\n",
                    path.c_str(), v.grid.dims[0], v.grid.dims[1], v.grid.dims[2], views, size,
                    rays.size(), threads);

        dda_structure<density> dda;
        const double dda_build = best_of_three([&] { dda = build_dda(v); });
        std::vector<float> exact;
        const double dda_trace = best_of_three([&] { exact = scalar::path_integrals(dda, rays); });
        const double steps = scalar::count_walks(dda, rays).regions_per_ray();
        const auto samples = planner::sample_views(dda, all, 4096);
        std::vector<std::vector<float>> exact_views;
        for (std::size_t k = 0; k < all.size(); ++k)
            exact_views.emplace_back(exact.begin() + std::ptrdiff_t(k) * size * size,
                                     exact.begin() + std::ptrdiff_t(k + 1) * size * size);

        std::printf("| tolerance | max-deviation | partitions | regions | voxels/region | regions "
                    "per ray (of the DDA's steps) | MB | partition s | build s | trace s | vs DDA "
                    "trace | worst (all body pixels) | mean | x = E / noise floor |\n");
        std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        std::printf(
            "| exact (DDA) | | | %.0f voxels | 1 | %.1f | %.1f | | %.3f | %.3f | 1.00 | 0 | 0 "
            "| |\n",
            voxels, steps, dda.bytes() / 1e6, dda_build, dda_trace);
        double crossing_s = 0.0, partition_s = 0.0, unit_s = 0.0;
        int measured = 0;
        for (const double tolerance : tolerances) {
            planner::request q;
            q.tolerance = tolerance;
            const planner::plan p =
                planner::choose(v, dda, samples, rays.size(), q, planner::scalar_costs());
            auto start = std::chrono::steady_clock::now();
            const planner::calibrated_partition c =
                planner::calibrate(v, samples, q, planner::starting_deviation(v, tolerance));
            const double calibrate_s = seconds_since(start);
            const double one_partition = best_of_three([&] {
                partitioners::bsp(partitioners::max_deviation(c.max_deviation)).partition_tree(v);
            });
            shell_structure<density> s;
            const double build = best_of_three([&] { s = build_shell(c.parts); });
            std::vector<float> traced;
            const double trace = best_of_three([&] { traced = scalar::path_integrals(s, rays); });
            const double per_ray = scalar::count_walks(s, rays).regions_per_ray();
            ray_error e;
            for (std::size_t k = 0; k < all.size(); ++k)
                e.add(relative_error(std::span<const float>(traced).subspan(
                                         k * std::size_t(size) * size, std::size_t(size) * size),
                                     exact_views[k]));
            std::printf(
                "| %g | %.3g | %d (%.2f s) | %zu | %.1f | %.1f (%.2f) | %.1f | %.2f | %.2f | "
                "%.3f | %.2f | %.3g%% | %.3g%% | %.1f |\n",
                tolerance, c.max_deviation, c.partitions, calibrate_s, c.parts.regions(),
                c.parts.mean_voxels_per_region(), per_ray, per_ray / steps, s.bytes() / 1e6,
                one_partition, build, trace, dda_trace / trace, 100.0 * e.worst, 100.0 * e.mean(),
                p.noise_floor > 0 ? tolerance / p.noise_floor : 0.0);
            crossing_s += trace * threads / (n * per_ray);
            partition_s += one_partition / voxels;
            unit_s += build / (s.bytes() / 16.0);
            ++measured;
        }
        // The DDA's encoding runs on one thread; the partition and the build on all, which on
        // two cores gains them 0-30 % (bound by memory, docs/benchmarks.md).
        std::printf("\nper thread: DDA step %.3g s, Shell crossing %.3g s (%.2fx); DDA build "
                    "%.3g s per voxel (one thread); all threads: BSP partition %.3g s per voxel, "
                    "Shell build %.3g s per unit\n",
                    dda_trace * threads / (n * steps), crossing_s / measured,
                    crossing_s / measured / (dda_trace * threads / (n * steps)), dda_build / voxels,
                    partition_s / measured, unit_s / measured);
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "planner_calibration: %s\n", e.what());
        return 1;
    }
}
