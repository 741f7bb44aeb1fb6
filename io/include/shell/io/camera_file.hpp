/// A view's camera (shell::camera_of) as the text file plastimatch writes beside each DRR, so
/// that tools reading plastimatch's geometry read ours: the image centre in pixels, the 3 x 4
/// projection matrix, the SAD, the SID, the normal, then the extrinsic (4 x 4) and intrinsic
/// (3 x 4) matrices under those headings, every number as %18.8e. Written atomically.
#pragma once

#include "shell/drr.hpp"
#include "shell/io/atomic_file.hpp"

#include <cstdio>
#include <string>

namespace shell::io {

inline void write_camera(const std::string& path, const camera_matrices& m) {
    write_atomically(path, [&](std::FILE* f) {
        auto rows = [&](const double* values, int count) {
            for (int r = 0; r < count; ++r)
                std::fprintf(f, "%18.8e %18.8e %18.8e %18.8e\n", values[4 * r], values[4 * r + 1],
                             values[4 * r + 2], values[4 * r + 3]);
        };
        std::fprintf(f, "%18.8e %18.8e\n", m.image_center[0], m.image_center[1]);
        rows(m.projection.data(), 3);
        std::fprintf(f, "%18.8e\n%18.8e\n", m.sad, m.sid);
        std::fprintf(f, "%18.8e %18.8e %18.8e\n", m.normal[0], m.normal[1], m.normal[2]);
        std::fputs("Extrinsic\n", f);
        rows(m.extrinsic.data(), 4);
        std::fputs("Intrinsic\n", f);
        rows(m.intrinsic.data(), 3);
    });
}

} // namespace shell::io
