// Regions, time and peak memory of one partitioner on a CT, at several thresholds.
//
//   partitioner_report VOLUME.mha PARTITIONER [--upsample K] [THRESHOLD ...]
// PARTITIONER: octree | kdtree-midpoint | kdtree-median | bsp. Thresholds are the paper's
// standard-deviation criterion in the volume's units. --upsample K repeats every voxel K times in
// x and y (512x512x128 from the 256x256x128 lung CT). One partitioner per run; the peak resident
// memory printed (volume included) is the largest so far in the run.
#include "upsample.hpp"

#include "shell/io/metaimage.hpp"
#include "shell/partitioners/bsp.hpp"
#include "shell/partitioners/kdtree.hpp"
#include "shell/partitioners/octree.hpp"

#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

double peak_resident_gb() {
    rusage usage{};
    getrusage(RUSAGE_SELF, &usage);
    return double(usage.ru_maxrss) / (1024.0 * 1024.0); // ru_maxrss is in KiB on Linux
}

std::vector<shell::box> run(const std::string& which, const shell::volume<float>& v, double t) {
    namespace p = shell::partitioners;
    const p::std_dev_threshold criterion(t);
    if (which == "octree") return p::octree(criterion).partition(v);
    if (which == "kdtree-midpoint") return p::kdtree(criterion).partition(v);
    if (which == "kdtree-median")
        return p::kdtree(criterion, p::kd_splitter::median_of_max_spread).partition(v);
    if (which == "bsp") return p::bsp(criterion).partition(v);
    throw std::invalid_argument("unknown partitioner " + which);
}

} // namespace

int main(int argc, char** argv) try {
    if (argc < 3) {
        std::fputs(
            "usage: partitioner_report VOLUME.mha PARTITIONER [--upsample K] [THRESHOLD ...]\n",
            stderr);
        return 2;
    }
    shell::volume<float> ct = shell::io::read_metaimage(argv[1]);
    const std::string which = argv[2];
    std::vector<double> thresholds;
    for (int i = 3; i < argc; ++i) {
        if (std::string(argv[i]) == "--upsample" && i + 1 < argc)
            ct = shell::examples::upsampled_xy(ct, std::atoi(argv[++i]));
        else
            thresholds.push_back(std::strtod(argv[i], nullptr));
    }
    if (thresholds.empty()) thresholds = {0.0, 20.0, 60.0, 130.0};
    for (double t : thresholds) {
        const auto start = std::chrono::steady_clock::now();
        const std::vector<shell::box> boxes = run(which, ct, t);
        const double seconds =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        std::printf("| %dx%dx%d | %s | %g | %zu | %.2f | %.1f | %.2f |\n", ct.grid.dims[0],
                    ct.grid.dims[1], ct.grid.dims[2], which.c_str(), t, boxes.size(),
                    double(ct.grid.voxel_count()) / double(boxes.size()), seconds,
                    peak_resident_gb());
        std::fflush(stdout);
    }
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "partitioner_report: %s\n", e.what());
    return 1;
}
