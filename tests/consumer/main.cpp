// Builds an octree Shell over a small phantom and traces one ray through its centre, checking the
// result against the oracle.
#include <shell/backends/scalar.hpp>
#include <shell/oracle.hpp>
#include <shell/partitioners/octree.hpp>
#include <shell/phantom.hpp>
#include <shell/shell.hpp>

#include <cmath>
#include <cstdio>

int main() {
    const shell::volume<float> ct = shell::thorax_phantom({24, 20, 16});
    const auto parts = shell::make_partition<shell::density>(
        ct, shell::partitioners::octree(shell::partitioners::max_deviation(0.0)));
    const auto structure = shell::build_shell(parts);
    const shell::ray r{{-100.0f, 1.0f, 2.0f}, {1.0f, 0.05f, 0.02f}};
    const std::vector<shell::ray> rays{r};
    const float value = shell::scalar::path_integrals(structure, rays)[0];
    const shell::oracle::raw_grid g{{24, 20, 16}, ct.grid.spacing, ct.grid.origin, ct.values};
    const auto exact = shell::oracle::line_integral(g, {{-100.0, 1.0, 2.0}, {1.0, 0.05, 0.02}});
    const bool ok = std::fabs(value - exact.value) <= 1e-5 * exact.magnitude && exact.magnitude > 0;
    std::printf("consumer: %s (%zu regions, shell %.6g, oracle %.6g)\n", ok ? "ok" : "MISMATCH",
                parts.regions(), double(value), exact.value);
    return ok ? 0 : 1;
}
