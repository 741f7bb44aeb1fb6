// tests/consumer/readme_drr.cpp: a DRR of a CT in HU, e.g. data/head-ct.mha (scripts/fetch-data)
#include <shell/drr.hpp>             // DRR geometry with plastimatch's names
#include <shell/hounsfield.hpp>      // HU to attenuation
#include <shell/io/image_output.hpp> // shell::images: PNG output (libpng)
#include <shell/io/metaimage.hpp>    // a plain MetaImage reader
#include <shell/pipeline/job.hpp>    // shell::pipeline: plan, build and trace, as shellrt drr does

#include <algorithm>
#include <cstdio>
#include <exception>
#include <vector>

int main(int argc, char** argv) try {
    if (argc != 3) {
        std::fprintf(stderr, "usage: %s CT.mha OUT.png\n", argv[0]);
        return 1;
    }
    // The core reads plain MetaImage; shell::io::read_volume (shell::io) reads what ITK reads.
    shell::volume<float> ct = shell::io::read_metaimage(argv[1]); // HU
    shell::to_attenuation(ct);                                    // mu per mm, >= 0

    shell::drr_geometry geometry; // by default sad 1000 mm, sid 1500 mm, a 400 mm detector
    geometry.resolution = {256, 256};
    const std::vector<shell::drr_view> views = {shell::view_of(geometry, ct.grid)};
    // Exact by default (q.tolerance = 0.01 would allow 1 % on every body pixel, certified): the
    // planner weighs the exact 3D-DDA against a lossless Shell for these rays and builds the
    // faster, on the simd backend (float packets as wide as this file's -m flags allow).
    const shell::pipeline::request q;
    const shell::pipeline::drr_result r =
        shell::pipeline::drrs(ct, views, q, shell::backend_choice(shell::backend_kind::simd));

    const std::vector<float>& drr = r.images[0]; // mu x mm per pixel, row 0 first
    const float brightest = *std::max_element(drr.begin(), drr.end());
    shell::io::write_png(argv[2], 256, 256, shell::io::windowed(drr, 0.0f, brightest));
    std::printf("%s (%s): %zu %s; wrote %s (0 to %g)\n", shell::name(r.chosen.structure),
                r.chosen.plan.c_str(), r.chosen.regions,
                r.chosen.structure == shell::pipeline::structure_kind::dda ? "voxels" : "regions",
                argv[2], double(brightest));
} catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
}
