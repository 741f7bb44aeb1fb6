// Scaling over several OpenCL devices (multi_device.hpp, docs/benchmarks.md): one batch of rays
// through one structure on the first 1, 2, ..., D devices of a request, wall-clock rays/s with
// every transfer included, speed-up and parallel efficiency against one device, and each
// device's share. Two batches: the paper's RC-1 set and many cone-beam DRR views at once. The
// results of k devices are compared with one device's (bit for bit where the devices are alike).
//
//   shell_scaling_bench [--volume CT.mha] [--devices REQUEST] [--rays N] [--views V]
//                       [--drr-size S] [--threshold HU] [--repeat R]
// Without --volume the embedded thorax phantom (256x256x128) is traced.
#include "shell/backends/multi_device.hpp"
#include "shell/bench/evaluation.hpp"
#include "shell/drr.hpp"
#include "shell/io/metaimage.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/phantom.hpp"
#include "shell/ray_sets.hpp"
#include "shell/shell.hpp"

#include <CLI/CLI.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

using namespace shell;

struct options {
    std::string volume;
    std::string devices = "all";
    std::size_t rays = 16000000;
    int views = 64;
    int drr_size = 512;
    double threshold = 60.0;
    int repeat = 3;
};

options parse(int argc, char** argv) {
    options o;
    CLI::App app{"One batch of rays over 1..D OpenCL devices"};
    app.add_option("--volume", o.volume, "a MetaImage CT (default: the thorax phantom)");
    app.add_option("--devices", o.devices, "devices: all, all:TEXT or a list")
        ->capture_default_str();
    app.add_option("--rays", o.rays, "RC-1 rays")->check(CLI::Range(1, 1 << 28));
    app.add_option("--views", o.views, "cone-beam views")->check(CLI::Range(1, 4096));
    app.add_option("--drr-size", o.drr_size, "DRR pixels a side")->check(CLI::Range(1, 4096));
    app.add_option("--threshold", o.threshold, "octree std-dev criterion, HU")
        ->check(CLI::Range(0.0, 1e4));
    app.add_option("--repeat", o.repeat, "timed runs (best of)")->check(CLI::Range(1, 100));
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        std::exit(app.exit(e) == 0 ? 0 : 2); // --help is not an error
    }
    return o;
}

/// The first k devices of the request as a pool request ("i0,i1,...").
std::string first_devices(const std::vector<opencl::device_info>& all, std::size_t k) {
    std::string request;
    for (std::size_t d = 0; d < k; ++d) request += (d ? "," : "") + std::to_string(all[d].index);
    return request;
}

template <class Structure>
void scale(const options& o, const std::shared_ptr<const Structure>& s,
           const std::vector<opencl::device_info>& all, const char* batch,
           const std::vector<ray>& rays) {
    std::printf("\n### %s: %zu rays\n\n| devices | wall s | rays/s | speed-up | efficiency | "
                "largest difference from 1 device | rays per device |\n"
                "|---:|---:|---:|---:|---:|---:|---|\n",
                batch, rays.size());
    std::vector<float> reference;
    double one = 0.0;
    for (std::size_t k = 1; k <= all.size(); ++k) {
        opencl::device_pool pool(first_devices(all, k));
        auto spread = pool.upload(s);
        std::vector<float> out = spread.path_integrals(rays); // warm-up: compiles, allocates
        double best = INFINITY;
        std::vector<opencl::device_share> shares;
        for (int r = 0; r < o.repeat; ++r) {
            out = spread.path_integrals(rays);
            if (spread.last_wall_seconds() < best) {
                best = spread.last_wall_seconds();
                shares = spread.last_shares();
            }
        }
        double worst = 0.0;
        if (k == 1) {
            reference = out;
            one = best;
        }
        for (std::size_t i = 0; i < rays.size(); ++i)
            worst = std::max(worst, double(std::fabs(out[i] - reference[i])));
        std::string split;
        for (const opencl::device_share& share : shares)
            split += (split.empty() ? "" : ", ") + std::to_string(share.rays);
        const double speedup = one / best;
        std::printf("| %zu | %.4f | %.3g | %.2fx | %.0f %% | %.2g | %s |\n", k, best,
                    double(rays.size()) / best, speedup, 100.0 * speedup / double(k), worst,
                    split.c_str());
    }
}

} // namespace

int main(int argc, char** argv) {
    try {
        const options o = parse(argc, argv);
        const std::vector<opencl::device_info> all = opencl::select_devices(o.devices);
        std::printf("devices (%s):\n", o.devices.c_str());
        for (const opencl::device_info& d : all)
            std::printf("  [%zu] %s\n", d.index, d.description().c_str());
        const volume<float> v =
            o.volume.empty() ? thorax_phantom({256, 256, 128}) : io::read_metaimage(o.volume);
        const auto parts = make_partition<density>(
            v, partitioners::octree(partitioners::std_dev_threshold(o.threshold)));
        const auto structure = std::make_shared<const shell_structure<density>>(build_shell(parts));
        std::printf("%s: %dx%dx%d, octree std-dev %g: %zu regions, Shell %.1f MB\n",
                    o.volume.empty() ? "thorax phantom" : o.volume.c_str(), v.grid.dims[0],
                    v.grid.dims[1], v.grid.dims[2], o.threshold, parts.regions(),
                    structure->bytes() / 1e6);
        scale(o, structure, all, "RC-1", make_ray_set(ray_set::rc1, v.grid, o.rays));
        std::vector<ray> drr;
        for (int k = 0; k < o.views; ++k) {
            const std::vector<ray> view =
                drr_rays(bench::view(v.grid, o.drr_size, 360.0 * k / o.views), v.grid);
            drr.insert(drr.end(), view.begin(), view.end());
        }
        scale(o, structure, all,
              (std::to_string(o.views) + " cone-beam views of " + std::to_string(o.drr_size) + "^2")
                  .c_str(),
              drr);
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "shell_scaling_bench: %s\n", e.what());
        return 1;
    }
}
