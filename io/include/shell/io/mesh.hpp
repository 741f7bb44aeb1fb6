/// Reading triangle meshes (OFF, OBJ, PLY, STL) through CGAL's polygon-soup IO.
#pragma once

#include "shell/io/io_error.hpp"
#include "shell/mesh.hpp"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/IO/polygon_soup_io.h>

#include <cmath>
#include <cstddef>
#include <filesystem>
#include <string>
#include <vector>

namespace shell::io {

/// The mesh in `path`; polygons of more than three corners are split into a fan of triangles.
/// Throws io_error naming the file for one that is missing, unreadable, of an unknown format,
/// empty, or holding a non-finite point, a polygon of fewer than three corners or an index out
/// of range.
inline triangle_mesh read_mesh(const std::string& path) {
    namespace fs = std::filesystem;
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) throw io_error(path + ": no such file");
    std::string ext = fs::path(path).extension().string();
    for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
    if (ext != ".off" && ext != ".obj" && ext != ".ply" && ext != ".stl")
        throw io_error(path + ": not a mesh (OFF, OBJ, PLY or STL by its extension)");
    using point = CGAL::Exact_predicates_inexact_constructions_kernel::Point_3;
    std::vector<point> points;
    std::vector<std::vector<std::size_t>> polygons;
    if (!CGAL::IO::read_polygon_soup(path, points, polygons, CGAL::parameters::verbose(false)))
        throw io_error(path + ": not a readable " + ext.substr(1) + " mesh");
    triangle_mesh m;
    m.points.reserve(points.size());
    for (const point& p : points) {
        if (!(std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.z())))
            throw io_error(path + ": a point is not finite");
        m.points.push_back({p.x(), p.y(), p.z()});
    }
    for (const auto& polygon : polygons) {
        if (polygon.size() < 3) throw io_error(path + ": a face has fewer than three corners");
        for (std::size_t i : polygon)
            if (i >= points.size())
                throw io_error(path + ": a face names point " + std::to_string(i) + " of " +
                               std::to_string(points.size()));
        for (std::size_t k = 1; k + 1 < polygon.size(); ++k)
            m.triangles.push_back({std::uint32_t(polygon[0]), std::uint32_t(polygon[k]),
                                   std::uint32_t(polygon[k + 1])});
    }
    if (m.triangles.empty()) throw io_error(path + ": the mesh has no faces");
    return m;
}

} // namespace shell::io
