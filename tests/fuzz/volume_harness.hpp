/// The fuzz harness of the volume readers behind ITK and CGAL's ImageIO (needs shell::io): see
/// harnesses.hpp for the contract. Debian's ITK headers compile with GCC only, so this harness is
/// not a libFuzzer target; the GCC suites run it on seeds mutated blindly (mutated()).
#pragma once

#include "seeds.hpp"

#include "shell/io/metaimage.hpp"
#include "shell/io/volume.hpp"

#include <itkImageFileWriter.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <optional>
#include <random>
#include <sstream>
#include <string>

namespace shell::fuzz {

/// The file names whose extension picks a reader; the first input byte picks one.
inline constexpr const char* volume_extensions[] = {".mha",    ".nrrd", ".nii",
                                                    ".nii.gz", ".inr",  ".inr.gz"};

/// A volume file's contents (after a first byte that picks its extension): refused with io_error,
/// or read into a valid grid of finite values. A MetaImage file is also given to the
/// dependency-free reader, which must agree with ITK voxel for voxel where both read it (it reads
/// a subset, and ITK refuses some headers for fields that do not touch the voxels).
inline outcome volume_file(bytes data) {
    if (data.empty()) return outcome::refused;
    const std::string ext = volume_extensions[data[0] % std::size(volume_extensions)];
    const std::string contents(data.begin() + 1, data.end());
    const std::filesystem::path path =
        std::filesystem::temp_directory_path() / ("shell-fuzz-" + std::to_string(::getpid()) + ext);
    std::ofstream(path, std::ios::binary) << contents;
    std::optional<io::loaded_volume> itk;
    try {
        itk = io::read_volume(path.string());
    } catch (const io::io_error&) {
    }
    std::filesystem::remove(path);
    if (itk) {
        validate(itk->voxels.grid);
        if (itk->voxels.values.size() != itk->voxels.grid.voxel_count())
            broken("read_volume: voxel count differs from the grid");
        for (float v : itk->voxels.values)
            if (!std::isfinite(v)) broken("read_volume: a voxel is not finite");
    }
    if (ext == ".mha") {
        std::istringstream in(contents);
        std::optional<volume<float>> core;
        try {
            core = io::read_metaimage(in, "input");
        } catch (const std::runtime_error&) {
        }
        if (core && itk &&
            (core->grid.dims != itk->voxels.grid.dims ||
             core->grid.spacing != itk->voxels.grid.spacing || core->values != itk->voxels.values))
            broken("read_metaimage and ITK read different volumes");
    }
    return itk ? outcome::served : outcome::refused;
}

/// A blind mutation of an input: bits flipped, bytes set to edge values, numbers in a text header
/// replaced by hostile ones, a chunk repeated or cut, or the input truncated (the first byte, which
/// picks the format, is kept).
inline std::vector<std::uint8_t> mutated(std::vector<std::uint8_t> in, std::mt19937& rng) {
    auto pick = [&](std::size_t n) { return std::size_t(rng() % std::max<std::size_t>(n, 1)); };
    const char* numbers[] = {"0", "-1", "99999999", "4294967297", "1e308", "nan", "inf", "-0"};
    const int edits = 1 + int(rng() % 4);
    for (int e = 0; e < edits && in.size() > 1; ++e) {
        const std::size_t at = 1 + pick(in.size() - 1);
        switch (rng() % 6) {
        case 0:
            in[at] ^= std::uint8_t(1u << (rng() % 8));
            break;
        case 1: {
            const std::uint8_t edge[] = {0, 0xff, 0x7f, 0x80, ' ', '\n', '=', '9'};
            in[at] = edge[rng() % 8];
            break;
        }
        case 2: { // a run of digits becomes a hostile number
            std::size_t b = at;
            while (b < in.size() && !std::isdigit(in[b])) ++b;
            std::size_t end = b;
            while (end < in.size() && (std::isdigit(in[end]) || in[end] == '.')) ++end;
            const std::string n = numbers[rng() % std::size(numbers)];
            in.erase(in.begin() + std::ptrdiff_t(b), in.begin() + std::ptrdiff_t(end));
            in.insert(in.begin() + std::ptrdiff_t(b), n.begin(), n.end());
            break;
        }
        case 3: { // repeat a chunk
            const std::size_t length = 1 + pick(std::min<std::size_t>(64, in.size() - at));
            const std::vector<std::uint8_t> chunk(in.begin() + std::ptrdiff_t(at),
                                                  in.begin() + std::ptrdiff_t(at + length));
            in.insert(in.begin() + std::ptrdiff_t(at), chunk.begin(), chunk.end());
            break;
        }
        case 4: // cut a chunk
            in.erase(in.begin() + std::ptrdiff_t(at),
                     in.begin() +
                         std::ptrdiff_t(at + pick(std::min<std::size_t>(64, in.size() - at))));
            break;
        default:
            in.resize(at);
        }
    }
    return in;
}

/// A small int16 volume in every format volume_file reads (INR written by hand: a 256-byte header).
inline std::vector<seed> volume_file_seeds() {
    namespace fs = std::filesystem;
    using image = itk::Image<short, 3>;
    auto im = image::New();
    image::SizeType size;
    size[0] = 4, size[1] = 3, size[2] = 2;
    im->SetRegions(size);
    im->Allocate();
    short value = -1000;
    for (short* p = im->GetBufferPointer(); p != im->GetBufferPointer() + 24; ++p) *p = value += 97;
    image::SpacingType spacing;
    spacing[0] = 0.5, spacing[1] = 0.75, spacing[2] = 2.0;
    im->SetSpacing(spacing);
    io::register_itk_formats();
    std::vector<seed> out;
    const fs::path folder = fs::temp_directory_path();
    for (std::size_t k = 0; k < std::size(volume_extensions); ++k) {
        const std::string ext = volume_extensions[k];
        const fs::path path = folder / ("shell-fuzz-seed-" + std::to_string(::getpid()) + ext);
        if (ext == ".inr") {
            std::string header = "#INRIMAGE-4#{\nXDIM=4\nYDIM=3\nZDIM=2\nVDIM=1\nTYPE=signed "
                                 "fixed\nPIXSIZE=16 bits\nCPU=decm\nVX=0.5\nVY=0.75\nVZ=2\n";
            header += std::string(256 - header.size() - 4, '\n') + "##}\n";
            std::ofstream(path, std::ios::binary)
                .write(header.data(), std::streamsize(header.size()))
                .write(reinterpret_cast<const char*>(im->GetBufferPointer()), 48);
        } else if (ext == ".inr.gz") {
            continue;
        } else {
            auto writer = itk::ImageFileWriter<image>::New();
            writer->SetFileName(path.string());
            writer->SetInput(im);
            writer->Update();
        }
        std::vector<std::uint8_t> bytes{std::uint8_t(k)};
        const std::vector<std::uint8_t> file = detail::file_bytes(path);
        bytes.insert(bytes.end(), file.begin(), file.end());
        fs::remove(path);
        out.push_back({ext.substr(1), bytes});
    }
    return out;
}

} // namespace shell::fuzz
