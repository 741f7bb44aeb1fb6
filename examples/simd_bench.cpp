// The SIMD backend against the scalar one on the same DRR rays, per structure, in one run: the
// exact 3D-DDA, Shell in every layout and the Kd-rope over octree std-dev partitions of the CT
// (docs/benchmarks.md). For a structure that walks as packets it also shows why a packet walk is
// as fast as it is: steps per ray, the lanes' use (useful lane-steps over packet steps x lanes:
// a packet steps until its longest ray is done) and the core time per packet step.
// CMake builds it once per instruction set (simd_bench, simd_bench_avx2, simd_bench_avx512);
// scripts/cpu-drr-bench runs the widest the CPU has.
//
//   simd_bench CT.mha [PIXELS] [THRESHOLD...]     a PIXELS^2 view (default 512), std-devs in HU
#include "timing.hpp"

#include "shell/backends/scalar.hpp"
#include "shell/backends/simd.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/drr.hpp"
#include "shell/io/metaimage.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/shell.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

using shell::examples::best_times;
using shell::examples::best_times_of_three;

namespace {

double worst_relative(const std::vector<float>& a, const std::vector<float>& b) {
    float top = 0.0f;
    for (float x : b) top = std::max(top, std::fabs(x));
    double worst = 0.0;
    for (std::size_t i = 0; i < a.size(); ++i)
        worst = std::max(worst, std::fabs(double(a[i]) - b[i]) / (top > 0 ? top : 1.0f));
    return worst;
}

/// Steps of the walk behind each count (a visited region or a zero-length pass).
std::uint64_t steps_of(const shell_walk_counts& c) {
    return std::uint64_t(c.regions) + c.passes;
}

/// One table row: scalar and simd on the same rays, rays/s per core (per CPU second of all the
/// threads: on a shared machine a wait for a core is not counted), the speedup in CPU time and in
/// wall time, the packets' instruction set and use, and the largest difference relative to the
/// view's brightest pixel.
template <class Structure>
void compare(const std::string& name, const Structure& s, const std::vector<shell::ray>& rays) {
    const shell::simd::resident<Structure> packets(s);
    std::vector<float> scalar, simd;
    const best_times t_scalar =
        best_times_of_three([&] { scalar = shell::scalar::path_integrals(s, rays); });
    const best_times t_simd = best_times_of_three([&] { simd = packets.path_integrals(rays); });
    std::string use = "-", step_cost = "-";
    std::uint64_t steps = 0;
    const std::vector<shell_walk_counts> counts = packets.walk_counts(rays);
    for (const shell_walk_counts& c : counts) steps += steps_of(c);
    if (packets.lanes() > 1) {
        // A packet runs as many steps as its longest lane.
        std::uint64_t packet_steps = 0;
        for (std::size_t first = 0; first < counts.size(); first += packets.lanes()) {
            std::uint64_t longest = 0;
            for (std::size_t l = first; l < std::min(counts.size(), first + packets.lanes()); ++l)
                longest = std::max(longest, steps_of(counts[l]));
            packet_steps += longest;
        }
        char text[32];
        std::snprintf(text, sizeof text, "%.2f",
                      double(steps) / double(packet_steps * packets.lanes()));
        use = text;
        std::snprintf(text, sizeof text, "%.0f", t_simd.cpu / double(packet_steps) * 1e9);
        step_cost = text;
    }
    std::printf("| %s | %s | %.3g | %.3g | %.2f | %.2f | %.1f | %s | %s | %.1e |\n", name.c_str(),
                packets.instruction_set(), double(rays.size()) / t_scalar.cpu,
                double(rays.size()) / t_simd.cpu, t_scalar.cpu / t_simd.cpu,
                t_scalar.wall / t_simd.wall, double(steps) / double(rays.size()), use.c_str(),
                step_cost.c_str(), worst_relative(simd, scalar));
}

/// The rows of one partition: Shell in every layout, then the Kd-rope.
template <class Parts, class Tree>
void compare_partition(const std::string& what, const Parts& parts, const Tree& tree,
                       const std::vector<shell::ray>& rays) {
    compare("Shell paper, " + what, shell::build_shell<shell::density, shell::paper_layout>(parts),
            rays);
    compare("Shell faces, " + what, shell::build_shell<shell::density, shell::faces_layout>(parts),
            rays);
    compare("Shell compressed, " + what,
            shell::build_shell<shell::density, shell::compressed_layout>(parts), rays);
    compare("Shell narrow, " + what,
            shell::build_shell<shell::density, shell::narrow_layout>(parts), rays);
    compare("Kd-rope, " + what, shell::build_kdrope(parts, tree), rays);
}

} // namespace

int main(int argc, char** argv) try {
    if (argc < 2) {
        std::fprintf(stderr, "usage: simd_bench CT.mha [PIXELS] [THRESHOLD...]\n");
        return 2;
    }
    const shell::volume<float> ct = shell::io::read_metaimage(argv[1]);
    const int pixels = argc > 2 ? std::atoi(argv[2]) : 512;
    std::vector<double> thresholds;
    for (int i = 3; i < argc; ++i) thresholds.push_back(std::atof(argv[i]));
    if (thresholds.empty()) thresholds = {20.0, 60.0};

    shell::drr_geometry g;
    g.resolution = {pixels, pixels};
    const std::vector<shell::ray> rays = shell::drr_rays(g, ct.grid);
    std::printf("%s: %dx%dx%d voxels, one %dx%d view; simd on %s (%zu lanes), %u threads\n\n",
                argv[1], ct.grid.dims[0], ct.grid.dims[1], ct.grid.dims[2], pixels, pixels,
                xsimd::default_arch::name(), xsimd::batch<float>::size, shell::hardware_threads());
    std::printf("| structure | simd ISA | scalar rays/s per core | simd rays/s per core | "
                "simd/scalar | simd/scalar, wall | steps per ray | lane use | ns per packet step "
                "| largest difference |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    compare("3D-DDA (exact)", shell::build_dda(ct), rays);
    for (double threshold : thresholds) {
        const auto hp =
            shell::partitioners::octree(shell::partitioners::std_dev_threshold(threshold))
                .partition_tree(ct);
        const auto parts = shell::make_partition<shell::density>(ct, hp.boxes);
        compare_partition("std-dev " + std::to_string(int(threshold)) + " HU", parts, hp.tree,
                          rays);
    }
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "simd_bench: %s\n", e.what());
    return 1;
}
