// The paper's evaluation on the scalar backend: Shell, Kd-rope and 3D-DDA over the same octree
// partition, the same rays, in one run; prints a Markdown table (docs/benchmarks.md).
//
//   shell_bench [--volume CT.mha | --phantom NX NY NZ] [--threshold HU ...] [--rays N ...]
//               [--repeat R]
// Thresholds are the octree's standard-deviation criterion; every ray set is timed best-of-R.
// "Shell narrow" is the same partition in the narrow layout; its "Shell speedup" is the paper
// layout's over it (below 1: the narrow layout is faster).
#include "shell/backends/scalar.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/io/metaimage.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/phantom.hpp"
#include "shell/ray_sets.hpp"
#include "shell/shell.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace {

struct options {
    std::string volume;
    shell::index3 phantom{256, 256, 128};
    std::vector<double> thresholds;
    std::vector<std::size_t> rays;
    int repeat = 3;
};

options parse(int argc, char** argv) {
    options o;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto value = [&]() -> const char* {
            if (i + 1 >= argc) throw std::invalid_argument(a + " needs a value");
            return argv[++i];
        };
        if (a == "--volume")
            o.volume = value();
        else if (a == "--phantom")
            for (int k = 0; k < 3; ++k) o.phantom[k] = std::atoi(value());
        else if (a == "--threshold")
            o.thresholds.push_back(std::strtod(value(), nullptr));
        else if (a == "--rays")
            o.rays.push_back(std::size_t(std::strtoull(value(), nullptr, 10)));
        else if (a == "--repeat")
            o.repeat = std::max(1, std::atoi(value()));
        else
            throw std::invalid_argument("unknown argument " + a);
    }
    if (o.thresholds.empty()) o.thresholds = {60.0};
    if (o.rays.empty()) o.rays = {25600, 1000000};
    return o;
}

std::string cpu_name() {
    std::ifstream in("/proc/cpuinfo");
    for (std::string line; std::getline(in, line);)
        if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
    return "unknown CPU";
}

/// Best wall-clock seconds of `repeat` runs of f.
template <class F>
double best_of(int repeat, F&& f) {
    double best = 1e300;
    for (int r = 0; r < repeat; ++r) {
        const auto start = std::chrono::steady_clock::now();
        f();
        best = std::min(
            best, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    }
    return best;
}

/// "2.31x", or empty for the row that is the reference.
std::string speedup_text(double speedup) {
    if (speedup <= 0.0) return "";
    char text[32];
    std::snprintf(text, sizeof text, "%.2fx", speedup);
    return text;
}

double max_relative_difference(const std::vector<float>& a, const std::vector<float>& b) {
    double worst = 0.0;
    for (std::size_t i = 0; i < a.size(); ++i)
        worst = std::max(worst,
                         std::fabs(double(a[i]) - b[i]) / std::max(1.0, std::fabs(double(b[i]))));
    return worst;
}

} // namespace

int main(int argc, char** argv) try {
    const options opt = parse(argc, argv);
    const shell::volume<float> ct = opt.volume.empty() ? shell::thorax_phantom(opt.phantom)
                                                       : shell::io::read_metaimage(opt.volume);
    const std::string scene = opt.volume.empty() ? "thorax phantom" : opt.volume;
    const unsigned threads = shell::hardware_threads();
    std::printf("device: %s, scalar backend, %u threads\n", cpu_name().c_str(), threads);
    std::printf("scene: %s, %dx%dx%d voxels\n\n", scene.c_str(), ct.grid.dims[0], ct.grid.dims[1],
                ct.grid.dims[2]);
    std::printf(
        "| threshold | voxels/region | set | rays | structure | MB | rays/s | regions/ray | "
        "reads/ray | bytes/ray | Shell speedup |\n");
    std::printf("|---:|---:|---|---:|---|---:|---:|---:|---:|---:|---:|\n");

    const shell::dda_structure<> dda = shell::build_dda(ct);
    for (double threshold : opt.thresholds) {
        const auto hp =
            shell::partitioners::octree(shell::partitioners::std_dev_threshold(threshold))
                .partition_tree(ct);
        const auto parts = shell::make_partition<shell::density>(ct, hp.boxes);
        const auto sh = shell::build_shell(parts);
        const auto narrow = shell::build_shell<shell::density, shell::narrow_layout>(parts);
        const auto kd = shell::build_kdrope(parts, hp.tree);
        for (const shell::ray_set set :
             {shell::ray_set::rc1, shell::ray_set::rc2, shell::ray_set::rc3, shell::ray_set::rc4}) {
            for (const std::size_t count : opt.rays) {
                const std::vector<shell::ray> rays = shell::make_ray_set(set, ct.grid, count);
                std::vector<float> via_shell, via_narrow, via_kd, via_dda;
                const double t_shell = best_of(
                    opt.repeat, [&] { via_shell = shell::scalar::path_integrals(sh, rays); });
                const double t_narrow = best_of(
                    opt.repeat, [&] { via_narrow = shell::scalar::path_integrals(narrow, rays); });
                const double t_kd =
                    best_of(opt.repeat, [&] { via_kd = shell::scalar::path_integrals(kd, rays); });
                const double t_dda = best_of(
                    opt.repeat, [&] { via_dda = shell::scalar::path_integrals(dda, rays); });
                if (max_relative_difference(via_shell, via_kd) > 1e-5 ||
                    max_relative_difference(via_shell, via_narrow) > 1e-5)
                    throw std::runtime_error("Shell, its narrow layout and Kd-rope disagree on "
                                             "the same partition");
                auto row = [&](const char* structure, double mb, double seconds,
                               const shell::walk_totals& w, double speedup) {
                    std::printf(
                        "| %g | %.2f | %s | %zu | %s | %.1f | %.3g | %.1f | %.1f | %.0f | %s |\n",
                        threshold, parts.mean_voxels_per_region(), shell::name(set), count,
                        structure, mb, double(count) / seconds, w.regions_per_ray(),
                        w.reads_per_ray(), w.bytes_per_ray(), speedup_text(speedup).c_str());
                };
                row("Shell", sh.bytes() / 1e6, t_shell, shell::scalar::count_walks(sh, rays), 0.0);
                row("Shell narrow", narrow.bytes() / 1e6, t_narrow,
                    shell::scalar::count_walks(narrow, rays), t_narrow / t_shell);
                row("Kd-rope", kd.bytes() / 1e6, t_kd, shell::scalar::count_walks(kd, rays),
                    t_kd / t_shell);
                row("3D-DDA", dda.bytes() / 1e6, t_dda, shell::scalar::count_walks(dda, rays),
                    t_dda / t_shell);
            }
        }
    }
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "shell_bench: %s\n", e.what());
    return 1;
}
