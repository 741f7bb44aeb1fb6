/// Ray files, as `shellrt trace` reads them:
/// - CSV (`.csv`): one ray per line, `ox,oy,oz,dx,dy,dz[,t_min,t_max]` in world units (mm);
///   t_min and t_max default to 0 and infinity (`inf` is accepted); lines starting with `#` and a
///   first line that does not start with a number (a header) are skipped.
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
#include <sstream>
#include <string>
#include <vector>

namespace shell::io {

/// Whether a file name says CSV.
inline bool is_csv(const std::string& path) {
    return path.ends_with(".csv");
}

/// The rays of a ray file's contents, CSV or binary (`path` names it in errors); throws naming the
/// line or the size at fault.
inline std::vector<ray> parse_rays(std::istream& in, const std::string& path, bool csv) {
    std::vector<ray> rays;
    if (csv) {
        std::string line;
        for (std::size_t number = 1; std::getline(in, line); ++number) {
            if (line.empty() || line[0] == '#') continue;
            for (char& c : line)
                if (c == ',') c = ' ';
            std::istringstream fields(line);
            float v[8] = {0, 0, 0, 0, 0, 0, 0, std::numeric_limits<float>::infinity()};
            int read = 0;
            bool numeric = true;
            for (std::string token; fields >> token;) {
                char* end = nullptr;
                const float value = std::strtof(token.c_str(), &end); // takes inf and nan
                if (*end || read == 8) {
                    numeric = false;
                    break;
                }
                v[read++] = value;
            }
            const bool numbers = numeric && (read == 6 || read == 8);
            if (!numbers) {
                if (number == 1 && read == 0) continue; // a header line (no leading number)
                throw io_error(path + ": line " + std::to_string(number) +
                               " is not 6 or 8 numbers (ox,oy,oz,dx,dy,dz[,t_min,t_max])");
            }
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
