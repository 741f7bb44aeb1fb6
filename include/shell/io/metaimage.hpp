/// A dependency-free reader for the simplest MetaImage files: one .mha with LOCAL data, 3-D,
/// binary, uncompressed, one channel, little-endian MET_SHORT, MET_USHORT, MET_UCHAR or MET_FLOAT,
/// identity orientation.
/// Anything else is refused with a message naming the file and the problem.
#pragma once

#include "shell/grid.hpp"

#include <algorithm>
#include <bit>
#include <cctype>
#include <cstdint>
#include <fstream>
#include <istream>
#include <sstream>
#include <stdexcept>
#include <string>

namespace shell::io {

/// The volume in a MetaImage file's contents (`path` names it in errors). The voxel data must be
/// all there before anything is allocated for it.
inline volume<float> read_metaimage(std::istream& in, const std::string& path) {
    static_assert(std::endian::native == std::endian::little,
                  "MetaImage data is read as little-endian");
    grid g;
    std::string type, line;
    bool local = false;
    while (!local && std::getline(in, line)) {
        if (line.find_first_not_of(" \r") == std::string::npos) continue;
        const auto eq = line.find('=');
        std::string key = line.substr(0, eq == std::string::npos ? 0 : eq);
        key.erase(key.find_last_not_of(" \t") + 1);
        key.erase(0, key.find_first_not_of(" \t"));
        // A key split from its value, or holding other bytes, is not guessed at: MetaIO reads
        // some such lines, so skipping them could read the voxels with the wrong geometry.
        const bool word = !key.empty() && std::all_of(key.begin(), key.end(), [](char c) {
            return std::isalnum(static_cast<unsigned char>(c)) || c == '_';
        });
        if (!word) throw std::runtime_error(path + ": malformed header line");
        std::istringstream value(line.substr(eq + 1));
        if (key == "DimSize") value >> g.dims[0] >> g.dims[1] >> g.dims[2];
        if (key == "ElementSpacing") value >> g.spacing[0] >> g.spacing[1] >> g.spacing[2];
        if (key == "Offset") value >> g.origin[0] >> g.origin[1] >> g.origin[2];
        if (key == "ElementType") value >> type;
        auto refuse_unless = [&](const std::string& expected, const char* what) {
            std::string v;
            value >> v;
            if (v != expected) throw std::runtime_error(path + ": " + what + " not supported");
        };
        if (key == "NDims") refuse_unless("3", "NDims other than 3");
        if (key == "BinaryDataByteOrderMSB" || key == "ElementByteOrderMSB")
            refuse_unless("False", "big-endian data");
        if (key == "BinaryData") refuse_unless("True", "ASCII data");
        if (key == "ElementNumberOfChannels") refuse_unless("1", "more than one channel");
        if (key == "HeaderSize") refuse_unless("0", "a HeaderSize");
        if (key == "CompressedData") refuse_unless("False", "compressed data");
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
    const std::size_t sample_bytes = type == "MET_SHORT" || type == "MET_USHORT" ? 2
                                     : type == "MET_UCHAR"                       ? 1
                                     : type == "MET_FLOAT"                       ? 4
                                                                                 : 0;
    if (sample_bytes == 0)
        throw std::runtime_error(path + ": element type '" + type + "' not supported");
    const std::streamoff data_at = in.tellg();
    in.seekg(0, std::ios::end);
    const std::streamoff available = in.tellg() - data_at;
    in.seekg(data_at);
    // dims[0] * dims[1] * dims[2] <= samples, without forming a product that could overflow.
    std::size_t samples = available > 0 ? std::size_t(available) / sample_bytes : 0;
    for (int a = 0; a < 3; ++a) {
        if (std::size_t(g.dims[a]) > samples)
            throw std::runtime_error(path + ": truncated data (less than DimSize " +
                                     to_string(g.dims) + " needs)");
        samples /= std::size_t(g.dims[a]);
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
    else
        read_as(float{});
    return v;
}

/// The volume in a MetaImage file.
inline volume<float> read_metaimage(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error("cannot open " + path);
    return read_metaimage(in, path);
}

} // namespace shell::io
