/// Reading triangle meshes (OFF, OBJ, PLY, STL) through CGAL's polygon-soup IO.
#pragma once

#include "shell/io/io_error.hpp"
#include "shell/mesh.hpp"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/IO/polygon_soup_io.h>

#include <cmath>
#include <cstddef>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace shell::io {

namespace detail {

/// CGAL's ASCII OFF reader converts each face's corner count and corner indices from double to
/// std::size_t unchecked (undefined for a negative, huge or NaN entry), so they are checked here
/// first, read as CGAL reads them: after the counts line, one vertex or face per line that is not
/// blank and does not start with '#', anything after a '#' ignored, the counts `V F E` on one line.
template <class count_check>
void check_off_faces(const std::string& path, std::istream& in, const count_check& too_many) {
    std::string line, word;
    std::vector<std::string> counts;
    while (std::getline(in, line)) {
        std::istringstream words(line);
        if (!(words >> word) || word[0] == '#') continue;
        if (word.find("OFF") != std::string::npos) {
            if (word.find("nOFF") != std::string::npos)
                throw io_error(path + ": an " + word + " file is not 3-D; shellrt reads 3-D OFF");
            if (!(words >> word) || word[0] == '#') continue;
        }
        if (word == "BINARY") return; // the counts and indices follow as 32-bit integers
        for (counts = {word}; words >> word && word[0] != '#';) counts.push_back(word);
        break;
    }
    if (counts.empty()) return; // CGAL finds no header
    if (counts.size() != 3)
        throw io_error(path + ": the OFF counts line must hold the vertex, face and edge counts");
    too_many(counts[0], "OFF vertex");
    too_many(counts[1], "OFF face");
    const unsigned long long vertices = std::stoull(counts[0]), faces = std::stoull(counts[1]);
    unsigned long long record = 0;
    while (record < vertices + faces && std::getline(in, line)) {
        const std::size_t first = line.find_first_not_of(" \t\r\v\f");
        if (first == std::string::npos || line[first] == '#') continue;
        if (record++ < vertices) continue;
        std::istringstream numbers(line.substr(0, line.find('#')));
        std::vector<double> entries;
        for (double d; numbers >> d;) entries.push_back(d);
        auto refuse = [&](const char* what, double entry) {
            std::ostringstream message;
            message << path << ": OFF face " << record - vertices << ": corner " << what << " "
                    << entry << " is not a 32-bit count or index";
            throw io_error(message.str());
        };
        auto is_index = [](double entry) { return entry >= 0 && entry < 4294967296.0; };
        if (entries.empty()) continue; // CGAL refuses the face
        if (!is_index(entries[0])) refuse("count", entries[0]);
        const std::size_t corners = std::min(entries.size() - 1, std::size_t(entries[0]));
        for (std::size_t k = 1; k <= corners; ++k)
            if (!is_index(entries[k])) refuse("index", entries[k]);
    }
}

/// Refuses what CGAL's readers would act on unchecked (they take the header's word): a PLY
/// property before any element (CGAL 5.5 reads elements_.back() of an empty vector), a vertex
/// coordinate that is not a float or a double, and element
/// or OFF counts beyond what the file's bytes could hold (CGAL reserves them).
inline void check_mesh_header(const std::string& path, const std::string& ext) {
    std::ifstream in(path, std::ios::binary);
    std::error_code ec;
    const std::uintmax_t bytes = std::filesystem::file_size(path, ec);
    auto too_many = [&](const std::string& count, const char* what) {
        std::size_t used = 0;
        unsigned long long n = 0;
        try {
            n = std::stoull(count, &used);
        } catch (const std::exception&) {
            throw io_error(path + ": " + what + " count \"" + count + "\" is not a number");
        }
        if (used != count.size() || count[0] == '-')
            throw io_error(path + ": " + what + " count \"" + count + "\" is not a number");
        if (n > bytes)
            throw io_error(path + ": " + what + " count " + count + " exceeds what its " +
                           std::to_string(bytes) + " bytes can hold");
    };
    std::string line;
    if (ext == ".ply") {
        bool element = false;
        std::string current; // the element whose properties follow
        for (int k = 0; k < 10000 && std::getline(in, line); ++k) {
            std::istringstream words(line);
            std::string word, name, count;
            words >> word;
            if (word == "end_header") return;
            if (word == "element") {
                if (!(words >> name >> count))
                    throw io_error(path + ": a PLY element line lacks its name or count");
                too_many(count, "PLY element");
                element = true;
                current = name;
            } else if (word == "property" && !element) {
                throw io_error(path + ": a PLY property comes before any element");
            } else if (word == "property" && current == "vertex") {
                // CGAL reads a coordinate of another type through a null pointer (an assertion
                // where CGAL's checks are on).
                std::string type, property;
                words >> type >> property;
                const bool real =
                    type == "float" || type == "float32" || type == "double" || type == "float64";
                if ((property == "x" || property == "y" || property == "z") && !real)
                    throw io_error(path + ": PLY vertex coordinate " + property + " is of type " +
                                   type + "; shellrt reads float or double coordinates");
            }
        }
        throw io_error(path + ": the PLY header does not end (no end_header)");
    }
    if (ext == ".off") check_off_faces(path, in, too_many);
}

} // namespace detail

/// The mesh in `path`; polygons of more than three corners are split into a fan of triangles.
/// Throws io_error naming the file for one that is missing, unreadable, of an unknown format,
/// empty, or holding a non-finite point, a polygon of fewer than three corners or an index out
/// of range, or a header whose counts exceed the file.
inline triangle_mesh read_mesh(const std::string& path) {
    namespace fs = std::filesystem;
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) throw io_error(path + ": no such file");
    std::string ext = fs::path(path).extension().string();
    for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
    if (ext != ".off" && ext != ".obj" && ext != ".ply" && ext != ".stl")
        throw io_error(path + ": not a mesh (OFF, OBJ, PLY or STL by its extension)");
    detail::check_mesh_header(path, ext);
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
