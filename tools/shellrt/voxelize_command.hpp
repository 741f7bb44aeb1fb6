/// `shellrt voxelize`: closed meshes (organ models, solids) as one label map, mesh k's inside
/// label k + 1 (voxel centres inside it, exactly: shell/partitioners/mesh_labels.hpp), on a grid
/// of cubic voxels over all of them, written as a MetaImage that `shellrt drr --labels` projects.
/// Kept apart from main.cpp so that the tests run the command itself.
#pragma once

#include "shell/io/atomic_file.hpp"
#include "shell/io/image_output.hpp"
#include "shell/io/mesh.hpp"
#include "shell/mesh.hpp"
#include "shell/partitioners/mesh_labels.hpp"
#include "shell/pipeline/job.hpp"

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace shell::rt {

struct voxelize_request {
    std::vector<std::string> meshes;
    std::string output;
    int resolution = 128; ///< voxels along the longest side of the meshes' common box
    bool force = false;
};

struct voxelize_summary {
    grid g;
    std::vector<std::size_t> voxels; ///< per mesh, the voxels labelled with it
    double seconds = 0.0;
};

inline voxelize_summary run_voxelize(const voxelize_request& q) {
    if (q.meshes.empty()) throw std::invalid_argument("voxelize needs at least one mesh");
    if (q.meshes.size() > 255)
        throw std::invalid_argument("voxelize labels at most 255 meshes, not " +
                                    std::to_string(q.meshes.size()));
    if (!io::detail::ends_with(io::detail::lower(q.output), ".mha"))
        throw std::invalid_argument(q.output + ": label maps are written as MetaImage (.mha)");
    io::check_writable(q.output, q.force);
    const auto start = pipeline::clock::now();
    std::vector<triangle_mesh> meshes;
    triangle_mesh all; // every mesh's points, for the common grid
    for (const std::string& path : q.meshes) {
        meshes.push_back(io::read_mesh(path));
        const auto first = std::uint32_t(all.points.size());
        all.points.insert(all.points.end(), meshes.back().points.begin(),
                          meshes.back().points.end());
        for (const auto& t : meshes.back().triangles)
            all.triangles.push_back({first + t[0], first + t[1], first + t[2]});
    }
    voxelize_summary out;
    out.g = mesh_grid(all, q.resolution);
    volume<float> labels(out.g, 0.0f);
    for (std::size_t k = 0; k < meshes.size(); ++k) {
        std::vector<std::uint8_t> in;
        try {
            in = partitioners::inside_voxels(meshes[k], out.g);
        } catch (const std::invalid_argument& e) {
            throw std::invalid_argument(q.meshes[k] + ": " + e.what());
        }
        for (std::size_t i = 0; i < in.size(); ++i)
            if (in[i]) labels.values[i] = float(k + 1);
    }
    out.voxels.assign(meshes.size(), 0);
    for (float v : labels.values)
        if (v > 0.0f) ++out.voxels[std::size_t(v) - 1];
    io::write_label_map(q.output, labels);
    out.seconds = pipeline::seconds_since(start);
    return out;
}

} // namespace shell::rt
