/// Writing 2-D float images (target shell::images; needs libpng): raw float32, MetaImage 2-D,
/// plastimatch's PFM and PGM and 8-bit windowed PNG, and 3-D label maps as MetaImage, each written
/// atomically (atomic_file.hpp).
#pragma once

#include "shell/grid.hpp"
#include "shell/io/atomic_file.hpp"

#include <png.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

namespace shell::io {

/// Float32, little-endian, width x height, row 0 first.
inline void write_raw(const std::string& path, int width, int height, const float* pixels) {
    write_atomically(path, [&](std::FILE* f) {
        std::fwrite(pixels, sizeof(float), std::size_t(width) * std::size_t(height), f);
    });
}

/// A 2-D MetaImage (.mha), float, with the pixel spacing in mm.
inline void write_mha_2d(const std::string& path, int width, int height,
                         std::array<double, 2> spacing, const float* pixels) {
    write_atomically(path, [&](std::FILE* f) {
        std::fprintf(f,
                     "ObjectType = Image\nNDims = 2\nBinaryData = True\n"
                     "BinaryDataByteOrderMSB = False\nCompressedData = False\n"
                     "ElementSpacing = %.17g %.17g\nDimSize = %d %d\nElementType = MET_FLOAT\n"
                     "ElementDataFile = LOCAL\n",
                     spacing[0], spacing[1], width, height);
        std::fwrite(pixels, sizeof(float), std::size_t(width) * std::size_t(height), f);
    });
}

/// A 3-D label map as a MetaImage (.mha), its grid's spacing and origin, in the narrowest
/// unsigned type that holds its largest label (MET_UCHAR, MET_USHORT or MET_UINT). Its voxels
/// must be labels (integers from 0 to 2^24 - 1).
inline void write_label_map(const std::string& path, const volume<float>& labels) {
    static_assert(std::endian::native == std::endian::little, "MetaImage data is little-endian");
    const float largest = labels.values.empty()
                              ? 0.0f
                              : *std::max_element(labels.values.begin(), labels.values.end());
    const char* type = largest <= 255.0f     ? "MET_UCHAR"
                       : largest <= 65535.0f ? "MET_USHORT"
                                             : "MET_UINT";
    const grid& g = labels.grid;
    write_atomically(path, [&](std::FILE* f) {
        std::fprintf(f,
                     "ObjectType = Image\nNDims = 3\nBinaryData = True\n"
                     "BinaryDataByteOrderMSB = False\nCompressedData = False\n"
                     "TransformMatrix = 1 0 0 0 1 0 0 0 1\nOffset = %.17g %.17g %.17g\n"
                     "ElementSpacing = %.17g %.17g %.17g\nDimSize = %d %d %d\n"
                     "ElementType = %s\nElementDataFile = LOCAL\n",
                     g.origin[0], g.origin[1], g.origin[2], g.spacing[0], g.spacing[1],
                     g.spacing[2], g.dims[0], g.dims[1], g.dims[2], type);
        auto put = [&](auto sample) {
            using T = decltype(sample);
            std::vector<T> out(labels.values.size());
            std::transform(labels.values.begin(), labels.values.end(), out.begin(),
                           [](float v) { return T(v); });
            std::fwrite(out.data(), sizeof(T), out.size(), f);
        };
        if (largest <= 255.0f)
            put(std::uint8_t{});
        else if (largest <= 65535.0f)
            put(std::uint16_t{});
        else
            put(std::uint32_t{});
    });
}

/// A Portable Float Map as plastimatch writes it (-t pfm): "Pf", "W H", "-1" (little-endian),
/// then float32 rows, row 0 first (plastimatch's order, as in its raw files; the PFM convention
/// elsewhere stores the bottom row first).
inline void write_pfm(const std::string& path, int width, int height, const float* pixels) {
    static_assert(std::endian::native == std::endian::little, "PFM's -1 promises little-endian");
    write_atomically(path, [&](std::FILE* f) {
        std::fprintf(f, "Pf\n%d %d\n-1\n", width, height);
        std::fwrite(pixels, sizeof(float), std::size_t(width) * std::size_t(height), f);
    });
}

/// A plain (ASCII) 16-bit PGM as plastimatch writes it (-t pgm): each pixel rounded to the
/// nearest integer and clamped to 0..65535 (NaN to 0), so meant for values scaled into that range
/// (-s, --autoscale); at most 70 characters a line, as Netpbm asks.
inline void write_pgm(const std::string& path, int width, int height, const float* pixels) {
    write_atomically(path, [&](std::FILE* f) {
        std::fprintf(f, "P2\n# shellrt\n%d %d\n65535\n", width, height);
        const std::size_t count = std::size_t(width) * std::size_t(height);
        std::size_t line = 0;
        for (std::size_t i = 0; i < count; ++i) {
            const float p = std::isnan(pixels[i]) ? 0.0f : pixels[i];
            const long level = long(std::floor(std::clamp(p, 0.0f, 65535.0f) + 0.5f));
            char text[8];
            const int n = std::snprintf(text, sizeof text, "%ld", level);
            if (line > 0 && line + 1 + std::size_t(n) > 70) {
                std::fputc('\n', f);
                line = 0;
            }
            if (line > 0) {
                std::fputc(' ', f);
                ++line;
            }
            std::fputs(text, f);
            line += std::size_t(n);
        }
        std::fputc('\n', f);
    });
}

/// An 8-bit greyscale PNG.
inline void write_png(const std::string& path, int width, int height,
                      const std::vector<std::uint8_t>& pixels) {
    write_atomically(path, [&](std::FILE* file) {
        png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
        png_infop info = png ? png_create_info_struct(png) : nullptr;
        if (!png || !info || setjmp(png_jmpbuf(png))) {
            png_destroy_write_struct(&png, &info);
            throw output_error(path + ": libpng failed");
        }
        png_init_io(png, file);
        png_set_IHDR(png, info, png_uint_32(width), png_uint_32(height), 8, PNG_COLOR_TYPE_GRAY,
                     PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
        png_write_info(png, info);
        for (int r = 0; r < height; ++r)
            png_write_row(png, pixels.data() + std::size_t(r) * std::size_t(width));
        png_write_end(png, nullptr);
        png_destroy_write_struct(&png, &info);
    });
}

/// Float pixels windowed linearly from [lo, hi] to [0, 255] (NaN to 0).
inline std::vector<std::uint8_t> windowed(const std::vector<float>& pixels, float lo, float hi) {
    std::vector<std::uint8_t> out(pixels.size());
    const float scale = hi > lo ? 255.0f / (hi - lo) : 0.0f;
    for (std::size_t i = 0; i < pixels.size(); ++i) {
        const float v = std::isnan(pixels[i]) ? 0.0f : (pixels[i] - lo) * scale;
        out[i] = std::uint8_t(std::clamp(v, 0.0f, 255.0f) + 0.5f);
    }
    return out;
}

} // namespace shell::io
