// tests/consumer/readme_drr.cpp: a DRR of a CT in HU, e.g. data/head-ct.mha (scripts/fetch-data)
#include <shell/drr.hpp>          // shell::shell, the core (no CGAL): DRR geometry,
#include <shell/hounsfield.hpp>   // HU to attenuation,
#include <shell/io/metaimage.hpp> // a plain MetaImage reader,
#include <shell/shell.hpp>        // partitions and the Shell

#include <shell/backends/scalar.hpp>     // shell::scalar: all CPU cores
#include <shell/io/image_output.hpp>     // shell::images: PNG output (libpng)
#include <shell/partitioners/octree.hpp> // shell::cgal_partitioners: CGAL's Orthtree

#include <algorithm>
#include <cstdio>
#include <exception>
#include <span>
#include <vector>

int main(int argc, char** argv) try {
    if (argc != 3) {
        std::fprintf(stderr, "usage: %s CT.mha OUT.png\n", argv[0]);
        return 1;
    }
    // The core reads plain MetaImage; shell::io::read_volume (shell::io) reads what ITK reads.
    shell::volume<float> ct = shell::io::read_metaimage(argv[1]); // HU
    shell::to_attenuation(ct);                                    // mu per mm, >= 0
    auto parts = shell::make_partition<shell::density>(
        ct, shell::partitioners::octree(shell::partitioners::max_deviation(0.0))); // lossless
    auto structure = shell::build_shell(parts);

    shell::drr_geometry geometry; // by default sad 1000 mm, sid 1500 mm, a 400 mm detector
    geometry.resolution = {256, 256};
    std::vector<shell::ray> rays = shell::drr_rays(geometry, ct.grid); // about the CT's centre
    std::vector<float> drr = shell::scalar::path_integrals(structure, rays); // mu x mm per pixel
    const float brightest = *std::max_element(drr.begin(), drr.end());
    shell::io::write_png(argv[2], 256, 256, shell::io::windowed(drr, 0.0f, brightest));

    // The regions the centre pixel's ray crosses: region, t_enter, t_exit, attribute each.
    auto crossed = shell::scalar::region_lists(structure, std::span(&rays[128 * 256 + 128], 1));
    std::printf("%zu regions; the centre ray crosses %zu; wrote %s (0 to %g)\n", parts.regions(),
                crossed[0].size(), argv[2], double(brightest));
} catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
}
