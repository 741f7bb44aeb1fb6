/// `shellrt backproject`: the adjoint of `shellrt trace`'s path integrals over a volume's voxels.
/// Each ray's weight is spread along it, weight x its length (mm) in each voxel, summed over the
/// rays: Aᵀw for the A whose rows `shellrt trace --structure dda` computes, so that
/// <A x, w> = <x, Aᵀ w> (SIRT, CGLS and other reconstructions need both). The scalar backend's
/// back projection (shell/gradients.hpp) on every core, in double; written as float32.
///
/// Inputs: the volume whose grid the result lies on (its values are not used), a ray file
/// (shell/io/ray_file.hpp), and one weight per ray: float32 (.raw, .f32, .bin, as `shellrt trace`
/// writes integrals) or CSV (one number per row, the last column: `shellrt trace`'s `ray,integral`
/// rows serve; a header row and `#` comments are skipped, as in ray files). Output: a MetaImage (.mha) on the volume's grid as
/// shellrt reads it (`shellrt info`), written atomically.
#pragma once

#include "drr_command.hpp"
#include "trace_command.hpp"

#include "shell/backends/scalar.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/io/atomic_file.hpp"
#include "shell/io/ray_file.hpp"

#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace shell::rt {

struct backproject_request {
    std::string volume;
    std::string rays;
    std::string weights;
    std::string output;
    bool force = false;
};

struct backproject_summary {
    std::size_t rays = 0;
    index3 dims{};
    double read_s = 0.0;
    double trace_s = 0.0;
};

namespace detail {

/// One weight per ray: float32 records, or the last column of each CSV row.
inline std::vector<double> read_weights(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw io::io_error(path + ": cannot open the weights file");
    std::vector<double> out;
    if (!io::is_csv(path)) {
        if (!is_float32_name(path))
            throw std::invalid_argument(path + ": weights are read as .csv or as float32 "
                                               "(.raw, .f32, .bin)");
        float w = 0.0f;
        while (in.read(reinterpret_cast<char*>(&w), sizeof w)) out.push_back(double(w));
        if (in.gcount() != 0)
            throw io::io_error(path + ": its size is not a whole number of float32 weights");
    } else {
        // The dialect of ray files (io::csv_fields): `#` comments, a first row of names, no
        // blank rows or empty fields.
        std::string line;
        for (std::size_t row = 1; std::getline(in, line); ++row) {
            if (!line.empty() && line.back() == '\r') line.pop_back();
            if (!line.empty() && line[0] == '#') continue;
            auto refuse = [&](const std::string& why) {
                return io::io_error(path + ": row " + std::to_string(row) + " " + why);
            };
            if (line.find_first_not_of(" \t") == std::string::npos) throw refuse("is blank");
            const std::optional<std::vector<std::string>> fields = io::csv_fields(line);
            if (!fields) throw refuse("has an empty field");
            const std::string& last = fields->back();
            char* end = nullptr;
            const double w = std::strtod(last.c_str(), &end);
            if (*end || end == last.c_str()) {
                if (row == 1) continue; // a header of names
                throw refuse("is not a number");
            }
            out.push_back(w);
        }
    }
    for (std::size_t i = 0; i < out.size(); ++i)
        if (!std::isfinite(out[i]))
            throw io::io_error(path + ": weight " + std::to_string(i) + " is not finite");
    return out;
}

/// A float32 MetaImage with its data in the same file (.mha), written atomically.
inline void write_metaimage(const std::string& path, const grid& g,
                            const std::vector<double>& values) {
    std::vector<float> narrow(values.begin(), values.end());
    io::write_atomically(path, [&](std::FILE* f) {
        std::fprintf(f,
                     "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = "
                     "False\nTransformMatrix = 1 0 0 0 1 0 0 0 1\nOffset = %.17g %.17g %.17g\n"
                     "ElementSpacing = %.17g %.17g %.17g\nDimSize = %d %d %d\n"
                     "ElementType = MET_FLOAT\nElementDataFile = LOCAL\n",
                     g.origin[0], g.origin[1], g.origin[2], g.spacing[0], g.spacing[1],
                     g.spacing[2], g.dims[0], g.dims[1], g.dims[2]);
        std::fwrite(narrow.data(), sizeof(float), narrow.size(), f);
    });
}

} // namespace detail

inline backproject_summary run_backproject(const backproject_request& q) {
    if (!q.output.ends_with(".mha"))
        throw std::invalid_argument(q.output + ": the back projection is written as MetaImage "
                                               "(.mha)");
    detail::require_input(q.volume);
    detail::require_input(q.rays);
    detail::require_input(q.weights);
    io::check_writable(q.output, q.force);
    backproject_summary summary;
    auto start = detail::clock::now();
    const io::loaded_volume loaded = io::read_volume(q.volume);
    const std::vector<ray> rays = io::read_rays(q.rays);
    require_valid(rays);
    const std::vector<double> weights = detail::read_weights(q.weights);
    if (weights.size() != rays.size())
        throw std::invalid_argument(q.weights + " holds " + std::to_string(weights.size()) +
                                    (weights.size() == 1 ? " weight" : " weights") + " for the " +
                                    std::to_string(rays.size()) + " rays of " + q.rays);
    summary.read_s = detail::seconds_since(start);
    start = detail::clock::now();
    const dda_structure<> dda = build_dda(loaded.voxels);
    const std::vector<double> out =
        scalar::back_project(dda, std::span<const ray>(rays), std::span<const double>(weights));
    summary.trace_s = detail::seconds_since(start);
    detail::write_metaimage(q.output, dda.grid, out);
    summary.rays = rays.size();
    summary.dims = dda.grid.dims;
    return summary;
}

} // namespace shell::rt
