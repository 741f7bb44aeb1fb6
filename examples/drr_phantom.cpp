// The main job on the embedded default: a cone-beam DRR of the thorax phantom through an octree
// Shell on the scalar backend, checked against the exact oracle on a sample of pixels.
//
//   drr_phantom [-o FILE.png] [--force] [--size NX NY NZ] [--pixels N] [--max-deviation HU]
#include "shell/backends/scalar.hpp"
#include "shell/drr.hpp"
#include "shell/hounsfield.hpp"
#include "shell/io/image_output.hpp"
#include "shell/oracle.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/phantom.hpp"
#include "shell/shell.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <thread>

namespace {

struct options {
    std::string output = "drr-phantom.png";
    bool force = false;
    shell::index3 size{256, 256, 128};
    int pixels = 512;
    double max_deviation_hu = 20.0;
};

const char* usage = "usage: drr_phantom [-o FILE.png] [--force] [--size NX NY NZ] [--pixels N] "
                    "[--max-deviation HU]\n";

int to_int(const char* text, const char* what) {
    char* end = nullptr;
    const long v = std::strtol(text, &end, 10);
    if (*end || v < 1 || v > 4096)
        throw std::invalid_argument(std::string(what) + " must be an integer in [1, 4096]");
    return int(v);
}

options parse(int argc, char** argv) {
    options o;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto need = [&](int n) {
            if (i + n >= argc)
                throw std::invalid_argument(a + " needs " + std::to_string(n) + " value(s)");
        };
        if (a == "-o")
            need(1), o.output = argv[++i];
        else if (a == "--force")
            o.force = true;
        else if (a == "--size") {
            need(3);
            for (int k = 0; k < 3; ++k) o.size[k] = to_int(argv[++i], "--size");
        } else if (a == "--pixels")
            need(1), o.pixels = to_int(argv[++i], "--pixels");
        else if (a == "--max-deviation") {
            need(1);
            char* end = nullptr;
            o.max_deviation_hu = std::strtod(argv[++i], &end);
            if (*end || !(o.max_deviation_hu >= 0.0))
                throw std::invalid_argument("--max-deviation must be a number >= 0");
        } else if (a == "-h" || a == "--help") {
            std::fputs(usage, stdout);
            std::exit(0);
        } else
            throw std::invalid_argument("unknown argument " + a);
    }
    return o;
}

double seconds_since(std::chrono::steady_clock::time_point start) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

} // namespace

int main(int argc, char** argv) try {
    const options opt = parse(argc, argv);
    shell::io::check_writable(opt.output, opt.force);

    // The phantom in HU, converted to linear attenuation (mu >= 0, per mm).
    shell::volume<float> mu = shell::thorax_phantom(opt.size);
    shell::to_attenuation(mu);

    auto start = std::chrono::steady_clock::now();
    const double epsilon = shell::attenuation_difference(opt.max_deviation_hu);
    const auto parts = shell::make_partition<shell::density>(
        mu, shell::partitioners::octree(shell::partitioners::max_deviation(epsilon)));
    const auto structure = shell::build_shell(parts);
    const double build_s = seconds_since(start);

    shell::drr_geometry geometry;
    geometry.resolution = {opt.pixels, opt.pixels};
    geometry.size_mm = {800.0, 800.0}; // the whole 500 mm phantom at magnification 1.5
    const std::vector<shell::ray> rays = shell::drr_rays(geometry, mu.grid); // about its centre
    start = std::chrono::steady_clock::now();
    const std::vector<float> image = shell::scalar::path_integrals(structure, rays);
    const double trace_s = seconds_since(start);

    // The exact oracle over the original volume, on every 97th pixel.
    const shell::oracle::raw_grid raw{{mu.grid.dims[0], mu.grid.dims[1], mu.grid.dims[2]},
                                      mu.grid.spacing,
                                      mu.grid.origin,
                                      mu.values};
    double worst = 0.0;
    std::size_t sampled = 0, outside_bound = 0;
    for (std::size_t i = 0; i < rays.size(); i += 97, ++sampled) {
        const shell::ray& r = rays[i];
        const shell::oracle::ray o{{r.origin[0], r.origin[1], r.origin[2]},
                                   {r.direction[0], r.direction[1], r.direction[2]},
                                   r.t_min,
                                   r.t_max};
        const shell::oracle::integral oracle = shell::oracle::line_integral(raw, o);
        const double exact = oracle.value;
        const double error = std::fabs(image[i] - exact);
        outside_bound += error > epsilon * oracle.length + 1e-5 * exact + 1e-6;
        if (exact > 0.1) worst = std::max(worst, error / exact);
    }
    const float peak = *std::max_element(image.begin(), image.end());
    shell::io::write_png(opt.output, opt.pixels, opt.pixels,
                         shell::io::windowed(image, 0.0f, peak));

    std::printf("phantom %dx%dx%d, octree max deviation %.3g HU: %zu regions, %.2f voxels/region, "
                "structure %.1f MB (volume as int16 %.1f MB), built in %.2f s\n",
                opt.size[0], opt.size[1], opt.size[2], opt.max_deviation_hu, parts.regions(),
                parts.mean_voxels_per_region(), structure.bytes() / 1e6,
                2.0 * mu.grid.voxel_count() / 1e6, build_s);
    std::printf("DRR %dx%d written to %s; peak line integral %.3f (mu x mm)\n", opt.pixels,
                opt.pixels, opt.output.c_str(), double(peak));
    std::printf(
        "against the exact oracle on %zu pixels: max relative error %.2e (pixels through the "
        "body), %zu outside the bound max-deviation x length\n",
        sampled, worst, outside_bound);
    std::printf("scalar backend, %u threads: %.3g rays/s (%.3f s)\n", shell::hardware_threads(),
                double(rays.size()) / trace_s, trace_s);
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "drr_phantom: %s\n", e.what());
    return 1;
}
