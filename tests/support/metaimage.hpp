/// A minimal MetaImage (.mha) reader for the tests: uncompressed, little-endian MET_SHORT or
/// MET_FLOAT, identity orientation. The product's readers (ITK) live in shell::io.
#pragma once

#include "shell/grid.hpp"

#include <cstdint>
#include <cstring>
#include <fstream>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>

namespace shell::test {

inline volume<float> read_metaimage(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error("cannot open " + path);
    grid g;
    std::string type, line;
    bool local = false;
    while (!local && std::getline(in, line)) {
        const auto eq = line.find('=');
        if (eq == std::string::npos) continue;
        std::string key = line.substr(0, eq);
        key.erase(key.find_last_not_of(' ') + 1);
        std::istringstream value(line.substr(eq + 1));
        if (key == "DimSize") value >> g.dims[0] >> g.dims[1] >> g.dims[2];
        if (key == "ElementSpacing") value >> g.spacing[0] >> g.spacing[1] >> g.spacing[2];
        if (key == "Offset") value >> g.origin[0] >> g.origin[1] >> g.origin[2];
        if (key == "ElementType") value >> type;
        if (key == "CompressedData") {
            std::string c;
            value >> c;
            if (c == "True") throw std::runtime_error(path + ": compressed data not supported");
        }
        if (key == "TransformMatrix") {
            double m[9];
            for (double& x : m) value >> x;
            const double id[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
            for (int i = 0; i < 9; ++i)
                if (m[i] != id[i]) throw std::runtime_error(path + ": non-identity orientation");
        }
        if (key == "ElementDataFile") {
            std::string f;
            value >> f;
            if (f != "LOCAL") throw std::runtime_error(path + ": detached data not supported");
            local = true;
        }
    }
    if (!local) throw std::runtime_error(path + ": no ElementDataFile = LOCAL");
    volume<float> v(g);
    if (type == "MET_SHORT") {
        std::vector<std::int16_t> raw(v.values.size());
        in.read(reinterpret_cast<char*>(raw.data()), std::streamsize(raw.size() * 2));
        if (!in) throw std::runtime_error(path + ": truncated data");
        for (std::size_t i = 0; i < raw.size(); ++i) v.values[i] = raw[i];
    } else if (type == "MET_FLOAT") {
        in.read(reinterpret_cast<char*>(v.values.data()), std::streamsize(v.values.size() * 4));
        if (!in) throw std::runtime_error(path + ": truncated data");
    } else {
        throw std::runtime_error(path + ": element type " + type + " not supported");
    }
    return v;
}

/// The shared lung CT, if this checkout sits beside ../shared (SHELL_LUNG_CT overrides the path).
inline std::optional<volume<float>> lung_ct() {
    const char* env = std::getenv("SHELL_LUNG_CT");
    const std::string path = env ? env : SHELL_SOURCE_DIR "/../shared/data/lung-t0.mha";
    if (!std::ifstream(path)) return std::nullopt;
    return read_metaimage(path);
}

} // namespace shell::test
