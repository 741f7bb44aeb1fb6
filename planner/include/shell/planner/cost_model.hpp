/// What each structure costs on a backend, and how many regions a tolerance leaves a ray: the
/// planner's model (docs/design.md §10), calibrated by measurements kept in the repository
/// (docs/results/planner-calibration.md, made by examples/planner_calibration.cpp).
#pragma once

#include "shell/parallel.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace shell::planner {

/// Seconds per unit of work on one backend, with all its parallelism.
struct cost_model {
    std::string backend;             ///< what the numbers were measured on, for --explain
    double dda_step_s = 0.0;         ///< one voxel step of the exact 3D-DDA
    double shell_crossing_s = 0.0;   ///< one region crossing of Shell (paper layout)
    double dda_build_voxel_s = 0.0;  ///< encoding one voxel for the DDA (and uploading it)
    double partition_voxel_s = 0.0;  ///< one voxel through the BSP max-deviation partition
    double shell_build_unit_s = 0.0; ///< one shell unit built (and uploaded)
};

/// The scalar backend on `threads` cores. Per-core costs measured on a 2-core Intel Xeon (the CI
/// machine) on the lung and the head CT (docs/results/planner-calibration.md): a Shell crossing
/// 4.3-6.3x a DDA voxel step, here their mean. The partition and build costs were measured when
/// both ran on one core; on both cores of that machine the partition runs 0-30 % faster and the
/// build no faster, bound by memory (docs/benchmarks.md, "Building and loading"), so they are
/// kept whole rather than divided by the cores.
inline cost_model scalar_costs(unsigned threads = hardware_threads()) {
    const double cores = double(threads);
    return {"scalar backend, " + std::to_string(threads) + " threads",
            1.11e-8 / cores,
            5.9e-8 / cores,
            3.7e-9,
            8.0e-8,
            1.15e-8};
}

/// The simd backend (`description` names its instruction set and threads) with packets of
/// `lanes` rays, against the scalar backend in the same runs. 16 lanes (AVX-512), on the CI
/// machine's Xeon (examples/simd_bench.cpp; docs/benchmarks.md): the DDA's packets stepped 7.8x
/// the scalar DDA's voxel steps on the head CT, Shell's packets (paper layout) crossed 3.7-4.1x
/// the scalar Shell's regions on the lung CT. 8 lanes (AVX2) and 4 (SSE2), on a 2-core AMD EPYC
/// (docs/results/planner-calibration.md, 2026-12-24): the DDA 2.16-2.23x and 1.87-1.99x on the
/// lung CT and the liver map, Shell 3.47-4.95x and 1.90-2.52x over their lossless octrees. The
/// partition and the build run at the scalar backend's costs.
inline cost_model simd_costs(const std::string& description, unsigned lanes,
                             unsigned threads = hardware_threads()) {
    cost_model c = scalar_costs(threads);
    c.backend = description;
    c.dda_step_s /= lanes >= 16 ? 7.8 : lanes >= 8 ? 2.2 : 1.9;
    c.shell_crossing_s /= lanes >= 16 ? 3.8 : lanes >= 8 ? 4.2 : 2.2;
    return c;
}

/// The OpenCL backend on an NVIDIA H100-class GPU: kernel rates measured on an H100 (DDA 5e11
/// voxel steps/s, Shell 1.4e11 crossings/s on coherent rays; docs/results/h100-lung-512.md) and
/// uploads at about 20 GB/s; the partition and the build run on the host, at the CI machine's
/// per-core costs.
inline cost_model gpu_costs(const std::string& device) {
    return {"OpenCL on " + device + " (H100-class rates)",
            2.0e-12,
            7.1e-12,
            3.7e-9 + 4 / 20e9,
            8.0e-8,
            1.15e-8 + 16 / 20e9};
}

/// How many regions a tolerance leaves on a ray, as a fraction of its voxel steps, from the
/// ratio x of the tolerance to the CT's noise floor (the relative error that replacing noisy
/// voxels by any region value costs a ray, one standard deviation). Below `min_ratio` no
/// partition coarser than the voxels keeps the tolerance. Fitted to calibrated BSP max-deviation
/// partitions of two real CTs at x = 2-26 (docs/results/planner-calibration.md): the head CT's
/// fit (0.58 of the DDA's steps at x = 2.1, 0.28 at 20.9), the more favourable to Shell, so that
/// the planner builds and measures (planner::recheck) before it gives Shell up; the lung needs
/// 1.3-1.8x these.
struct tolerance_model {
    double min_ratio = 2.0;
    double scale = 0.73;
    double exponent = 0.32;
    double voxels_scale = 2.2;     ///< voxels per region = voxels_scale * x^voxels_exponent
    double voxels_exponent = 0.56; ///< (both at least 1)

    bool feasible(double x) const { return x >= min_ratio; }
    double crossing_fraction(double x) const {
        return std::clamp(scale * std::pow(x, -exponent), 0.0, 1.0);
    }
    double voxels_per_region(double x) const {
        return std::max(1.0, voxels_scale * std::pow(x, voxels_exponent));
    }
};

} // namespace shell::planner
