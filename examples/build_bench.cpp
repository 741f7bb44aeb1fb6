// Partition, build, save and load of a CT's Shell, phase by phase, for every unit layout, as a
// Markdown table (docs/benchmarks.md, "Building and loading"). Each time is the fastest of
// --repeat runs, so that a shared machine's noise inflates it less.
//
//   build_bench VOLUME.mha [--upsample K] [--repeat N] [--scratch DIR] [MAX_DEVIATION_HU ...]
//
// The CT is converted from HU to attenuation and cut by the BSP at each maximum deviation (HU);
// scenes are written to DIR (default: the working folder) and removed after they are loaded back.
#include "shell/hounsfield.hpp"
#include "shell/io/metaimage.hpp"
#include "shell/io/scene_file.hpp"
#include "shell/partitioners/bsp.hpp"
#include "shell/shell.hpp"
#include "upsample.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>
#include <string>
#include <thread>
#include <vector>

namespace {

using clock_type = std::chrono::steady_clock;

/// The fastest of `repeat` runs of f, in seconds.
double fastest(int repeat, const std::function<void()>& f) {
    double best = std::numeric_limits<double>::infinity();
    for (int r = 0; r < repeat; ++r) {
        const auto start = clock_type::now();
        f();
        best = std::min(best, std::chrono::duration<double>(clock_type::now() - start).count());
    }
    return best;
}

template <class Layout>
void report_layout(const shell::partition<shell::density>& parts, const shell::split_tree& tree,
                   const std::string& scene, int repeat, const std::string& prefix) {
    shell::shell_structure<shell::density, Layout> built;
    const double build_s =
        fastest(repeat, [&] { built = shell::build_shell<shell::density, Layout>(parts); });
    const double save_s =
        fastest(repeat, [&] { shell::io::save_scene(scene, parts, tree, built, true); });
    shell::io::saved_scene<shell::density, Layout> loaded;
    const double load_s =
        fastest(repeat, [&] { loaded = shell::io::load_scene<shell::density, Layout>(scene); });
    const double file_bytes = double(std::filesystem::file_size(scene));
    std::filesystem::remove(scene);
    if (loaded.shell.units.size() != built.units.size() ||
        std::memcmp(loaded.shell.units.data(), built.units.data(), built.bytes()) != 0)
        throw std::runtime_error("the loaded scene's Shell differs from the built one");
    std::printf("%s | %s | %.2f | %.1f | %.2f | %.2f | %.2f |\n", prefix.c_str(), Layout::name,
                build_s, double(built.bytes()) / 1e6, save_s, load_s, file_bytes / 1e9 / load_s);
}

} // namespace

int main(int argc, char** argv) try {
    if (argc < 2) {
        std::fputs("usage: build_bench VOLUME.mha [--upsample K] [--repeat N] [--scratch DIR] "
                   "[MAX_DEVIATION_HU ...]\n",
                   stderr);
        return 2;
    }
    shell::volume<float> ct = shell::io::read_metaimage(argv[1]);
    std::vector<double> deviations;
    int repeat = 3;
    std::filesystem::path scratch = ".";
    for (int i = 2; i < argc; ++i) {
        const std::string arg = argv[i];
        if (arg == "--upsample" && i + 1 < argc)
            ct = shell::examples::upsampled_xy(ct, std::stoi(argv[++i]));
        else if (arg == "--repeat" && i + 1 < argc)
            repeat = std::max(1, std::stoi(argv[++i]));
        else if (arg == "--scratch" && i + 1 < argc)
            scratch = argv[++i];
        else
            deviations.push_back(std::stod(arg));
    }
    if (deviations.empty()) deviations = {15.0, 40.0};
    shell::to_attenuation(ct);
    const std::string scene = (scratch / "build_bench.shell").string();

    std::printf("%s: %dx%dx%d voxels, %u hardware threads, fastest of %d runs\n\n", argv[1],
                ct.grid.dims[0], ct.grid.dims[1], ct.grid.dims[2], shell::hardware_threads(),
                repeat);
    std::printf("| max dev (HU) | regions | voxels / region | partition s | values s | layout | "
                "plan + build s | MB | save s | load s | load GB/s |\n");
    std::printf("|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|\n");
    for (const double hu : deviations) {
        const shell::partitioners::bsp cut(
            shell::partitioners::max_deviation(shell::attenuation_difference(hu)));
        shell::hierarchical_partition hp;
        const double partition_s = fastest(repeat, [&] { hp = cut.partition_tree(ct); });
        shell::partition<shell::density> parts;
        // Through the split tree: the BSP's regions are checked node by node, not voxel by voxel.
        const double values_s =
            fastest(repeat, [&] { parts = shell::make_partition<shell::density>(ct, hp); });
        char prefix[160];
        std::snprintf(prefix, sizeof prefix, "| %.0f | %zu | %.1f | %.2f | %.2f", hu,
                      parts.regions(), parts.mean_voxels_per_region(), partition_s, values_s);
        report_layout<shell::paper_layout>(parts, hp.tree, scene, repeat, prefix);
        report_layout<shell::faces_layout>(parts, hp.tree, scene, repeat, prefix);
        report_layout<shell::compressed_layout>(parts, hp.tree, scene, repeat, prefix);
        report_layout<shell::narrow_layout>(parts, hp.tree, scene, repeat, prefix);
    }
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "build_bench: %s\n", e.what());
    return 1;
}
