// Regions, shell units and bytes of a CT's octree Shell at several thresholds, as a Markdown
// table (docs/structure.md).
//
//   structure_report VOLUME.mha [THRESHOLD ...]     thresholds are standard deviations, in HU
#include "shell/io/metaimage.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/shell.hpp"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

int main(int argc, char** argv) try {
    if (argc < 2) {
        std::fputs("usage: structure_report VOLUME.mha [STD_DEV_THRESHOLD ...]\n", stderr);
        return 2;
    }
    const shell::volume<float> ct = shell::io::read_metaimage(argv[1]);
    std::vector<double> thresholds;
    for (int i = 2; i < argc; ++i) thresholds.push_back(std::strtod(argv[i], nullptr));
    if (thresholds.empty()) thresholds = {0.0, 20.0, 60.0};
    const double raw_bytes = 2.0 * double(ct.grid.voxel_count()); // int16 on disk

    std::printf("%s: %dx%dx%d voxels, raw int16 volume %.1f MB\n\n", argv[1], ct.grid.dims[0],
                ct.grid.dims[1], ct.grid.dims[2], raw_bytes / 1e6);
    std::printf("| std-dev threshold (HU) | regions | mean voxels / region | shell units | "
                "structure MB | structure / raw volume | partition s | build s |\n");
    std::printf("|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for (double t : thresholds) {
        const auto t0 = std::chrono::steady_clock::now();
        const auto parts = shell::make_partition<shell::density>(
            ct, shell::partitioners::octree(shell::partitioners::std_dev_threshold(t)));
        const auto t1 = std::chrono::steady_clock::now();
        const auto structure = shell::build_shell(parts);
        const auto t2 = std::chrono::steady_clock::now();
        std::printf("| %g | %zu | %.2f | %zu | %.1f | %.1f | %.2f | %.2f |\n", t, parts.regions(),
                    parts.mean_voxels_per_region(), structure.units.size(), structure.bytes() / 1e6,
                    double(structure.bytes()) / raw_bytes,
                    std::chrono::duration<double>(t1 - t0).count(),
                    std::chrono::duration<double>(t2 - t1).count());
    }
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "structure_report: %s\n", e.what());
    return 1;
}
