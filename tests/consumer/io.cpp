// Reads one MetaImage through shell::io (ITK, as the installed package found it) and through the
// core's own reader: both must give the same grid and voxels.
#include <shell/io/metaimage.hpp>
#include <shell/io/volume.hpp>

#include <cstdio>
#include <exception>

int main(int argc, char** argv) try {
    if (argc != 2) {
        std::fprintf(stderr, "usage: %s VOLUME.mha\n", argv[0]);
        return 1;
    }
    const shell::io::loaded_volume itk = shell::io::read_volume(argv[1]);
    const shell::volume<float> plain = shell::io::read_metaimage(argv[1]);
    const shell::grid& g = itk.voxels.grid;
    const bool ok = g.dims == plain.grid.dims && g.spacing == plain.grid.spacing &&
                    g.origin == plain.grid.origin && itk.voxels.values == plain.values;
    std::printf("consumer io: %s (%s, %d x %d x %d)\n", ok ? "ok" : "MISMATCH",
                itk.info.format.c_str(), g.dims[0], g.dims[1], g.dims[2]);
    return ok ? 0 : 1;
} catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
}
