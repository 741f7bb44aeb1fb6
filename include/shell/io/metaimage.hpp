/// A dependency-free reader for the simplest MetaImage files: one .mha with LOCAL data,
/// uncompressed, little-endian MET_SHORT, MET_USHORT, MET_UCHAR or MET_FLOAT, identity orientation.
/// Anything else is refused with a message naming the file and the problem.
#pragma once

#include "shell/grid.hpp"

#include <bit>
#include <cstdint>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>

namespace shell::io {

inline volume<float> read_metaimage(const std::string& path) {
    static_assert(std::endian::native == std::endian::little,
                  "MetaImage data is read as little-endian");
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
    try {
        validate(g);
    } catch (const std::invalid_argument& e) {
        throw std::runtime_error(path + ": " + e.what());
    }
    volume<float> v(g);
    auto read_as = [&](auto sample) {
        std::vector<decltype(sample)> raw(v.values.size());
        in.read(reinterpret_cast<char*>(raw.data()), std::streamsize(raw.size() * sizeof(sample)));
        if (!in) throw std::runtime_error(path + ": truncated data");
        for (std::size_t i = 0; i < raw.size(); ++i) v.values[i] = float(raw[i]);
    };
    if (type == "MET_SHORT")
        read_as(std::int16_t{});
    else if (type == "MET_USHORT")
        read_as(std::uint16_t{});
    else if (type == "MET_UCHAR")
        read_as(std::uint8_t{});
    else if (type == "MET_FLOAT")
        read_as(float{});
    else
        throw std::runtime_error(path + ": element type '" + type + "' not supported");
    return v;
}

} // namespace shell::io
