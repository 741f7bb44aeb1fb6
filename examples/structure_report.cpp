// Regions and structure bytes of a CT's Shell at several thresholds, for every unit layout, as a
// Markdown table (docs/structure.md).
//
//   structure_report VOLUME.mha [--bsp] [--upsample K] [THRESHOLD ...]   std-devs in HU; octree
//                                                                        unless --bsp
#include "shell/io/metaimage.hpp"
#include "shell/partitioners/bsp.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/shell.hpp"
#include "upsample.hpp"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

namespace {

using clock_type = std::chrono::steady_clock;

double seconds_since(clock_type::time_point start) {
    return std::chrono::duration<double>(clock_type::now() - start).count();
}

/// Bytes of the layout's structure and the seconds its plan and build take.
template <class Layout>
std::pair<double, double> measure(const shell::partition<shell::density>& parts) {
    const auto start = clock_type::now();
    const auto structure = shell::build_shell<shell::density, Layout>(parts);
    return {double(structure.bytes()), seconds_since(start)};
}

} // namespace

int main(int argc, char** argv) try {
    if (argc < 2) {
        std::fputs("usage: structure_report VOLUME.mha [--bsp] [--upsample K] [STD_DEV_THRESHOLD "
                   "...]\n",
                   stderr);
        return 2;
    }
    shell::volume<float> ct = shell::io::read_metaimage(argv[1]);
    std::vector<double> thresholds;
    bool bsp = false;
    for (int i = 2; i < argc; ++i) {
        const std::string arg = argv[i];
        if (arg == "--bsp")
            bsp = true;
        else if (arg == "--upsample" && i + 1 < argc)
            ct = shell::examples::upsampled_xy(ct, std::stoi(argv[++i]));
        else
            thresholds.push_back(std::stod(arg));
    }
    if (thresholds.empty()) thresholds = {0.0, 20.0, 60.0};
    const double raw_bytes = 2.0 * double(ct.grid.voxel_count()); // int16 on disk

    std::printf("%s: %dx%dx%d voxels, raw int16 volume %.1f MB, %s\n\n", argv[1], ct.grid.dims[0],
                ct.grid.dims[1], ct.grid.dims[2], raw_bytes / 1e6, bsp ? "BSP" : "octree");
    std::printf("| std-dev (HU) | regions | voxels / region | paper MB | × raw | faces MB | × raw "
                "| compressed MB | × raw | compressed units / region | narrow MB | × raw | narrow "
                "table MB | partition s | build s (paper / faces / compressed / narrow) |\n");
    std::printf("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for (double t : thresholds) {
        const auto start = clock_type::now();
        const auto criterion = shell::partitioners::std_dev_threshold(t);
        const auto parts =
            bsp ? shell::make_partition<shell::density>(ct, shell::partitioners::bsp(criterion))
                : shell::make_partition<shell::density>(ct, shell::partitioners::octree(criterion));
        const double partition_s = seconds_since(start);
        const auto paper = measure<shell::paper_layout>(parts);
        const auto faces = measure<shell::faces_layout>(parts);
        const auto compressed = measure<shell::compressed_layout>(parts);
        const auto narrow = measure<shell::narrow_layout>(parts);
        // The narrow layout's region table: a 16-byte record per region and the OSU's.
        const double table = 16.0 * double(shell::narrow_layout::records(parts.regions()));
        std::printf("| %g | %zu | %.2f | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f | %.2f | %.1f | "
                    "%.2f | %.1f | %.2f | %.2f / %.2f / %.2f / %.2f |\n",
                    t, parts.regions(), parts.mean_voxels_per_region(), paper.first / 1e6,
                    paper.first / raw_bytes, faces.first / 1e6, faces.first / raw_bytes,
                    compressed.first / 1e6, compressed.first / raw_bytes,
                    compressed.first / 16.0 / double(parts.regions()), narrow.first / 1e6,
                    narrow.first / raw_bytes, table / 1e6, partition_s, paper.second, faces.second,
                    compressed.second, narrow.second);
    }
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "structure_report: %s\n", e.what());
    return 1;
}
