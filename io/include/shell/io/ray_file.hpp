/// Ray files, as `shellrt trace` reads them:
/// - CSV (`.csv`): one ray per line, `ox,oy,oz,dx,dy,dz[,t_min,t_max]` in world units (mm);
///   t_min and t_max default to 0 and infinity (`inf` is accepted); lines starting with `#` and a
///   first line of names (a header: no field a number) are skipped. Anything else is refused with
///   its line: a blank line, an empty field (`1,,2`, a trailing comma), a field that is not a
///   number, a count other than 6 or 8.
/// - binary (any other name): little-endian float32 records of 8 values, in that order.
///
/// Reading checks the form only; whether each ray can be traced is shell::require_valid's call.
#pragma once

#include "shell/io/io_error.hpp"
#include "shell/ray.hpp"

#include <cstdlib>
#include <fstream>
#include <istream>
#include <limits>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

namespace shell::io {

/// Whether a file name says CSV.
inline bool is_csv(const std::string& path) {
    return path.ends_with(".csv");
}

/// One CSV line's fields, each trimmed of blanks and tabs, or nothing where a field is empty (a
/// trailing comma among them). The dialect of ray files and of the files read beside them.
inline std::optional<std::vector<std::string>> csv_fields(const std::string& line) {
    std::vector<std::string> out;
    std::istringstream fields(line);
    for (std::string field; std::getline(fields, field, ',');) {
        const std::size_t first = field.find_first_not_of(" \t");
        if (first == std::string::npos) return std::nullopt;
        const std::size_t last = field.find_last_not_of(" \t");
        out.push_back(field.substr(first, last - first + 1));
    }
    if (!line.empty() && line.back() == ',') return std::nullopt;
    return out;
}

/// The rays of a ray file's contents, CSV or binary (`path` names it in errors); throws naming the
/// line or the size at fault.
inline std::vector<ray> parse_rays(std::istream& in, const std::string& path, bool csv) {
    std::vector<ray> rays;
    if (csv) {
        std::string line;
        for (std::size_t number = 1; std::getline(in, line); ++number) {
            if (!line.empty() && line.back() == '\r') line.pop_back(); // CRLF files
            if (!line.empty() && line[0] == '#') continue;
            auto refuse = [&](const std::string& why) {
                return io_error(path + ": line " + std::to_string(number) + " " + why +
                                " (ox,oy,oz,dx,dy,dz[,t_min,t_max])");
            };
            if (line.find_first_not_of(" \t") == std::string::npos) throw refuse("is blank");
            float v[8] = {0, 0, 0, 0, 0, 0, 0, std::numeric_limits<float>::infinity()};
            int read = 0, names = 0;
            const std::optional<std::vector<std::string>> tokens = csv_fields(line);
            if (!tokens) throw refuse("has an empty field");
            for (const std::string& token : *tokens) {
                char* end = nullptr;
                const float value = std::strtof(token.c_str(), &end); // takes inf and nan
                if (*end || end == token.c_str()) {
                    ++names;
                } else if (read < 8) {
                    v[read] = value;
                }
                ++read;
            }
            if (names == read && number == 1) continue; // a header of names
            if (names > 0) throw refuse("holds a field that is not a number");
            if (read != 6 && read != 8) throw refuse("is not 6 or 8 numbers");
            ray r;
            r.origin = {v[0], v[1], v[2]};
            r.direction = {v[3], v[4], v[5]};
            r.t_min = read == 8 ? v[6] : 0.0f;
            r.t_max = read == 8 ? v[7] : std::numeric_limits<float>::infinity();
            rays.push_back(r);
        }
        return rays;
    }
    in.seekg(0, std::ios::end);
    const std::streamoff size = in.tellg();
    if (size % std::streamoff(8 * sizeof(float)) != 0)
        throw io_error(path + ": " + std::to_string(size) +
                       " bytes is not a whole number of 32-byte ray records");
    in.seekg(0);
    rays.resize(std::size_t(size) / (8 * sizeof(float)));
    for (ray& r : rays) {
        float v[8];
        if (!in.read(reinterpret_cast<char*>(v), sizeof v))
            throw io_error(path + ": reading the ray records failed");
        r.origin = {v[0], v[1], v[2]};
        r.direction = {v[3], v[4], v[5]};
        r.t_min = v[6];
        r.t_max = v[7];
    }
    return rays;
}

/// The rays of a CSV (`.csv`) or binary ray file.
inline std::vector<ray> read_rays(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw io_error(path + ": cannot open the ray file");
    return parse_rays(in, path, is_csv(path));
}

} // namespace shell::io
