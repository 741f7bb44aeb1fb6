/// Reading CT volumes in the formats medical users have (target shell::io): MetaImage (.mha/.mhd),
/// NRRD, NIfTI (.nii, .nii.gz) and DICOM series (a folder) through ITK; INR (.inr, .inr.gz)
/// through CGAL's ImageIO. Voxels become float; DICOM slices are ordered by position and their
/// rescale slope and intercept applied by ITK's GDCM reader. An orientation made only of axis
/// flips is undone (the data is mirrored and the origin moved, so world positions are kept);
/// any other orientation is refused.
#pragma once

#include "shell/grid.hpp"
#include "shell/io/io_error.hpp"

#include <CGAL/Image_3.h>
#include <itkGDCMImageIO.h>
#include <itkGDCMImageIOFactory.h>
#include <itkGDCMSeriesFileNames.h>
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkImageIOFactory.h>
#include <itkImageSeriesReader.h>
#include <itkMetaImageIOFactory.h>
#include <itkNiftiImageIOFactory.h>
#include <itkNrrdImageIOFactory.h>
#include <itkOutputWindow.h>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <regex>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace shell::io {

/// What `shellrt info` prints: the file as stored.
struct volume_info {
    std::string format;     ///< "MetaImage", "NRRD", "NIfTI", "DICOM series", "INR"
    std::string voxel_type; ///< "int16", "uint8", "uint16", "float"
    index3 dims{};
    vec3 spacing{};
    vec3 origin{};                ///< after undoing flips: the centre of voxel (0,0,0)
    std::array<int, 3> flipped{}; ///< 1 where the stored axis ran backwards and was mirrored
    float min = 0.0f, max = 0.0f;
    std::size_t slices = 0; ///< DICOM: files in the series
};

struct loaded_volume {
    volume<float> voxels;
    volume_info info;
};

/// Registers ITK's readers and writers of the formats above (read_volume does it; call it before
/// writing with ITK yourself).
inline void register_itk_formats() {
    static const bool once = [] {
        itk::MetaImageIOFactory::RegisterOneFactory();
        itk::NrrdImageIOFactory::RegisterOneFactory();
        itk::NiftiImageIOFactory::RegisterOneFactory();
        itk::GDCMImageIOFactory::RegisterOneFactory();
        return true;
    }();
    (void)once;
}

namespace detail {

/// Collects what ITK prints while it reads: some readers (MetaImage's on a truncated file) only
/// warn, and a warning must not become a silently wrong volume.
class itk_messages : public itk::OutputWindow {
  public:
    ITK_DISALLOW_COPY_AND_MOVE(itk_messages);
    using Self = itk_messages;
    using Pointer = itk::SmartPointer<Self>;
    itkNewMacro(Self) void DisplayText(const char* text) override { log += text; }
    std::string log;

  protected:
    itk_messages() = default;
};

/// For one scope, collects what ITK and the libraries under it say: ITK through its output
/// window, MetaIO straight to std::cerr.
struct capture_itk_messages {
    itk_messages::Pointer window = itk_messages::New();
    itk::OutputWindow::Pointer previous = itk::OutputWindow::GetInstance();
    std::ostringstream cerr_text;
    std::streambuf* previous_cerr = std::cerr.rdbuf(cerr_text.rdbuf());
    capture_itk_messages() { itk::OutputWindow::SetInstance(window); }
    ~capture_itk_messages() {
        itk::OutputWindow::SetInstance(previous);
        std::cerr.rdbuf(previous_cerr);
    }
    capture_itk_messages(const capture_itk_messages&) = delete;
    capture_itk_messages& operator=(const capture_itk_messages&) = delete;
    std::string text() const { return window->log + cerr_text.str(); }
};

inline std::string lower(std::string s) {
    for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

inline bool ends_with(const std::string& s, const std::string& tail) {
    return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

/// The first line of an ITK exception's description.
inline std::string itk_reason(const itk::ExceptionObject& e) {
    std::string text = e.GetDescription();
    if (text.find("Could not create IO object") != std::string::npos)
        return "not a volume shellrt reads (MetaImage .mha/.mhd, NRRD, NIfTI .nii[.gz], a DICOM "
               "folder, INR)";
    return text.substr(0, text.find('\n'));
}

inline std::string itk_type_name(itk::IOComponentEnum t) {
    switch (t) {
    case itk::IOComponentEnum::SHORT:
        return "int16";
    case itk::IOComponentEnum::UCHAR:
        return "uint8";
    case itk::IOComponentEnum::USHORT:
        return "uint16";
    case itk::IOComponentEnum::FLOAT:
        return "float";
    default:
        return itk::ImageIOBase::GetComponentTypeAsString(t);
    }
}

inline void require_supported_type(const std::string& path, const std::string& type,
                                   bool rescaled) {
    if (type == "int16" || type == "uint8" || type == "uint16" || type == "float" || rescaled)
        return;
    throw io_error(path + ": voxel type " + type +
                   " is not supported (int16, uint8, uint16 or float)");
}

using itk_image = itk::Image<float, 3>;

/// The ITK image as a shell volume, axis flips undone; anything but a signed identity refused.
inline loaded_volume from_itk(const std::string& path, const itk_image* image, volume_info info) {
    const auto size = image->GetLargestPossibleRegion().GetSize();
    const auto direction = image->GetDirection();
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) {
            const double d = direction[r][c];
            const bool ok = r == c ? std::fabs(std::fabs(d) - 1.0) < 1e-6 : std::fabs(d) < 1e-6;
            if (!ok)
                throw io_error(path +
                               ": the volume is oriented obliquely or with permuted axes "
                               "(direction matrix not diagonal); resample it to the identity "
                               "orientation first");
        }
    grid g;
    for (int a = 0; a < 3; ++a) {
        if (size[a] < 1 || size[a] > 1u << 16)
            throw io_error(path + ": dimension " + std::to_string(size[a]) + " is out of range");
        g.dims[a] = int(size[a]);
        g.spacing[a] = image->GetSpacing()[a];
        if (!(g.spacing[a] > 0.0) || !std::isfinite(g.spacing[a]))
            throw io_error(path + ": spacing must be positive and finite");
        info.flipped[a] = direction[a][a] < 0.0 ? 1 : 0;
        // A backward axis: voxel i lies at origin - spacing * i, so mirrored voxel 0 sits at
        // origin - spacing * (n - 1).
        g.origin[a] =
            image->GetOrigin()[a] - (info.flipped[a] ? g.spacing[a] * double(g.dims[a] - 1) : 0.0);
    }
    loaded_volume out{volume<float>(g), info};
    const float* data = image->GetBufferPointer();
    for (int z = 0; z < g.dims[2]; ++z)
        for (int y = 0; y < g.dims[1]; ++y)
            for (int x = 0; x < g.dims[0]; ++x) {
                const int sx = info.flipped[0] ? g.dims[0] - 1 - x : x;
                const int sy = info.flipped[1] ? g.dims[1] - 1 - y : y;
                const int sz = info.flipped[2] ? g.dims[2] - 1 - z : z;
                out.voxels.at(x, y, z) = data[g.linear_index(sx, sy, sz)];
            }
    return out;
}

inline loaded_volume read_dicom(const std::string& path) {
    auto names = itk::GDCMSeriesFileNames::New();
    names->SetUseSeriesDetails(true);
    names->SetDirectory(path);
    const std::vector<std::string>& series = names->GetSeriesUIDs();
    if (series.empty()) throw io_error(path + ": no DICOM series in this folder");
    if (series.size() > 1)
        throw io_error(path + ": the folder holds " + std::to_string(series.size()) +
                       " DICOM series; give a folder with one");
    const std::vector<std::string> files = names->GetFileNames(series.front());
    auto dicom = itk::GDCMImageIO::New();
    auto reader = itk::ImageSeriesReader<itk_image>::New();
    reader->SetImageIO(dicom);
    reader->SetFileNames(files);
    reader->Update();
    volume_info info;
    info.format = "DICOM series";
    info.voxel_type = itk_type_name(dicom->GetComponentType());
    info.slices = files.size();
    require_supported_type(path, info.voxel_type, true);
    return from_itk(path, reader->GetOutput(), info);
}

/// Throws unless every number in `values` (space-, comma- or bracket-separated) is finite and
/// within 10^6 (a kilometre, or a direction component): VNL aborts the process on a direction
/// matrix that is not finite (found by fuzzing: a MetaImage TransformMatrix entry of 1e308).
inline void require_plausible(const std::string& path, const std::string& field,
                              std::string values) {
    for (char& c : values)
        if (c == ',' || c == '(' || c == ')' || c == '[' || c == ']') c = ' ';
    std::istringstream in(values);
    for (std::string token; in >> token;) {
        char* end = nullptr;
        const double v = std::strtod(token.c_str(), &end);
        if (*end != '\0' || !std::isfinite(v) || std::fabs(v) > 1e6)
            throw io_error(path + ": " + field + " value " + token + " is not plausible");
    }
}

/// MetaIO loops or allocates without bound on a hostile NDims (found by fuzzing: NDims =
/// 99999999 hangs it), and VNL aborts on a non-finite orientation: a MetaImage header's NDims and
/// geometry are checked before ITK sees the file.
inline void check_metaimage_header(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::string line;
    for (int n = 0; n < 256 && std::getline(in, line); ++n) {
        const auto eq = line.find('=');
        if (eq == std::string::npos) continue;
        std::string key = line.substr(0, eq);
        key.erase(key.find_last_not_of(' ') + 1);
        if (key == "ElementDataFile") return;
        const std::string value = line.substr(eq + 1);
        if (key == "TransformMatrix" || key == "Rotation" || key == "Orientation" ||
            key == "Offset" || key == "Position" || key == "Origin" || key == "ElementSpacing" ||
            key == "ElementSize" || key == "CenterOfRotation")
            require_plausible(path, "MetaImage " + key, value);
        if (key != "NDims") continue;
        std::istringstream words(value);
        std::string dims, rest;
        words >> dims >> rest;
        const bool small = !dims.empty() && dims.size() <= 2 && rest.empty() &&
                           std::all_of(dims.begin(), dims.end(), ::isdigit);
        if (!small || std::stoi(dims) < 1 || std::stoi(dims) > 16)
            throw io_error(path + ": MetaImage NDims" + value + " is out of range");
    }
}

/// The same for a NRRD header's geometry and sizes (text up to the first blank line).
inline void check_nrrd_header(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::string line;
    for (int n = 0; n < 256 && std::getline(in, line) && !line.empty(); ++n) {
        const auto colon = line.find(':');
        if (colon == std::string::npos) continue;
        const std::string field = line.substr(0, colon);
        const std::string value = line.substr(colon + 1);
        if (field == "space directions" || field == "space origin" || field == "spacings")
            require_plausible(path, "NRRD " + field,
                              std::regex_replace(value, std::regex("none"), ""));
        // teem allocates per axis and per voxel from these before ITK can look (found by
        // fuzzing: a 48 GB calloc).
        if (field == "dimension" || field == "sizes") {
            std::istringstream words(value);
            for (std::string word; words >> word;) {
                const bool number =
                    word.size() <= 5 && std::all_of(word.begin(), word.end(), ::isdigit);
                if (!number || std::stol(word) < 1 ||
                    std::stol(word) > (field == "sizes" ? 65536 : 16))
                    throw io_error(path + ": NRRD " + field + " " + word + " is out of range");
            }
        }
    }
}

/// ITK's NIfTI reader does not return on some hostile orientations (found by fuzzing: an sform
/// entry of -1.7e38 hangs it), so a NIfTI-1 header (.nii, .nii.gz, .hdr) is checked first: its
/// spacing, quaternion, offsets and sform rows must be finite and within 10^6 (a kilometre), the
/// voxel offset within 2^31.
inline void check_nifti_header(const std::string& path) {
    const gzFile file = gzopen(path.c_str(), "rb");
    if (!file) return; // ITK reports what cannot be opened
    unsigned char h[348];
    const int got = gzread(file, h, sizeof h);
    gzclose(file);
    if (got != int(sizeof h)) return;
    std::int32_t size;
    std::memcpy(&size, h, 4);
    const bool swapped = size == 0x5c010000;
    if (size != 348 && !swapped) return; // not NIfTI-1: ITK decides
    auto value = [&](int at) {
        unsigned char b[4];
        for (int i = 0; i < 4; ++i) b[i] = h[at + (swapped ? 3 - i : i)];
        float v;
        std::memcpy(&v, b, 4);
        return v;
    };
    auto check = [&](int at, int count, double limit, const char* field) {
        for (int i = 0; i < count; ++i) {
            const float v = value(at + 4 * i);
            if (!std::isfinite(v) || std::fabs(v) > limit)
                throw io_error(path + ": NIfTI " + field + " value " + std::to_string(v) +
                               " is not plausible");
        }
    };
    check(76, 8, 1e6, "pixdim");
    check(108, 1, 2147483648.0, "vox_offset");
    check(256, 6, 1e6, "quaternion or offset");
    check(280, 12, 1e6, "sform");
}

/// Whether the voxel data of a file ITK reads lies in the file itself (so that the file's size
/// bounds it).
inline bool holds_its_data(const std::string& name, itk::ImageIOBase* io) {
    const std::string kind = io->GetNameOfClass();
    if (kind == "NiftiImageIO") return !ends_with(name, ".hdr");
    if (kind == "NrrdImageIO") return !ends_with(name, ".nhdr");
    if (kind == "MetaImageIO") return !ends_with(name, ".mhd");
    return false;
}

inline loaded_volume read_itk_file(const std::string& path) {
    const std::string name = lower(path);
    if (ends_with(name, ".mha") || ends_with(name, ".mhd")) check_metaimage_header(path);
    if (ends_with(name, ".nrrd") || ends_with(name, ".nhdr")) check_nrrd_header(path);
    if (ends_with(name, ".nii") || ends_with(name, ".nii.gz") || ends_with(name, ".hdr"))
        check_nifti_header(path);
    auto reader = itk::ImageFileReader<itk_image>::New();
    reader->SetFileName(path);
    reader->UpdateOutputInformation();
    itk::ImageIOBase* image_io = reader->GetImageIO();
    volume_info info;
    const std::string kind = image_io->GetNameOfClass();
    info.format = kind == "MetaImageIO"    ? "MetaImage"
                  : kind == "NrrdImageIO"  ? "NRRD"
                  : kind == "NiftiImageIO" ? "NIfTI"
                  : kind == "GDCMImageIO"  ? "DICOM file"
                                           : kind;
    info.voxel_type = itk_type_name(image_io->GetComponentType());
    if (image_io->GetNumberOfComponents() != 1)
        throw io_error(path + ": " + std::to_string(image_io->GetNumberOfComponents()) +
                       " components per voxel; a CT has one");
    if (image_io->GetNumberOfDimensions() != 3)
        throw io_error(path + ": " + std::to_string(image_io->GetNumberOfDimensions()) +
                       "-dimensional image; a volume has 3");
    require_supported_type(path, info.voxel_type, false);
    // Nothing is allocated for a size the file cannot hold: every dimension within the range
    // from_itk accepts, and, where the data is in the file, no more than zlib's largest ratio
    // (1032:1) could expand it to.
    for (unsigned a = 0; a < 3; ++a)
        if (image_io->GetDimensions(a) < 1 || image_io->GetDimensions(a) > 1u << 16)
            throw io_error(path + ": dimension " + std::to_string(image_io->GetDimensions(a)) +
                           " is out of range");
    const std::uintmax_t size = std::filesystem::file_size(path);
    if (holds_its_data(name, image_io) &&
        std::uintmax_t(image_io->GetImageSizeInBytes()) / 1032 > size)
        throw io_error(path + ": the header's size (" + std::to_string(image_io->GetDimensions(0)) +
                       "x" + std::to_string(image_io->GetDimensions(1)) + "x" +
                       std::to_string(image_io->GetDimensions(2)) +
                       ") needs more data than the file holds (truncated?)");
    reader->Update();
    return from_itk(path, reader->GetOutput(), info);
}

/// CGAL's ImageIO allocates what an INR header says before reading: the header's sizes are checked
/// against the file first (no more than zlib's largest ratio, 1032:1, for .inr.gz).
inline void check_inr_header(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::string header(256, '\0');
    in.read(header.data(), 256);
    if (ends_with(lower(path), ".gz")) return; // sizes are inside the compressed stream
    std::uintmax_t bytes = 1;
    for (const char* key : {"XDIM=", "YDIM=", "ZDIM=", "VDIM="}) {
        const auto at = header.find(key);
        long n = 1;
        if (at != std::string::npos) n = std::strtol(header.c_str() + at + 5, nullptr, 10);
        if (n < 1 || n > (1L << 16))
            throw io_error(path + ": INR " + std::string(key, 4) + " " + std::to_string(n) +
                           " is out of range");
        bytes *= std::uintmax_t(n);
    }
    const auto pixsize = header.find("PIXSIZE=");
    const long bits =
        pixsize == std::string::npos ? 8 : std::strtol(header.c_str() + pixsize + 8, nullptr, 10);
    if (bits < 8 || bits > 64)
        throw io_error(path + ": INR PIXSIZE " + std::to_string(bits) + " is out of range");
    if (bytes * std::uintmax_t(bits / 8) > std::filesystem::file_size(path))
        throw io_error(path + ": the INR header's size needs more data than the file holds "
                              "(truncated?)");
}

inline loaded_volume read_inr(const std::string& path) {
    check_inr_header(path);
    CGAL::Image_3 image;
    if (!image.read(path)) throw io_error(path + ": not a readable INR image");
    const _image* im = image.image();
    volume_info info;
    info.format = "INR";
    if (im->vdim != 1) throw io_error(path + ": vector-valued INR image; a CT has one value");
    if (im->wordKind == WK_FLOAT && im->wdim == 4)
        info.voxel_type = "float";
    else if (im->wordKind == WK_FIXED && im->wdim == 1 && im->sign == SGN_UNSIGNED)
        info.voxel_type = "uint8";
    else if (im->wordKind == WK_FIXED && im->wdim == 2 && im->sign == SGN_SIGNED)
        info.voxel_type = "int16";
    else if (im->wordKind == WK_FIXED && im->wdim == 2 && im->sign == SGN_UNSIGNED)
        info.voxel_type = "uint16";
    else
        throw io_error(path + ": INR voxel type is not supported (int16, uint8, uint16 or float)");
    grid g;
    g.dims = {int(im->xdim), int(im->ydim), int(im->zdim)};
    g.spacing = {im->vx, im->vy, im->vz};
    g.origin = {im->tx, im->ty, im->tz};
    for (int a = 0; a < 3; ++a)
        if (g.dims[a] < 1 || !(g.spacing[a] > 0.0))
            throw io_error(path + ": INR header has a zero size or spacing");
    loaded_volume out{volume<float>(g), info};
    const std::size_t n = g.voxel_count();
    for (std::size_t i = 0; i < n; ++i) {
        const void* p = im->data;
        out.voxels.values[i] =
            info.voxel_type == "float"   ? static_cast<const float*>(p)[i]
            : info.voxel_type == "uint8" ? float(static_cast<const unsigned char*>(p)[i])
            : info.voxel_type == "int16" ? float(static_cast<const short*>(p)[i])
                                         : float(static_cast<const unsigned short*>(p)[i]);
    }
    return out;
}

} // namespace detail

/// Reads a volume: a folder is a DICOM series, .inr/.inr.gz goes to CGAL, anything else to ITK,
/// which recognises the format by its content. Throws io_error naming the file and the reason.
inline loaded_volume read_volume(const std::string& path) {
    namespace fs = std::filesystem;
    std::error_code ec;
    if (!fs::exists(path, ec)) throw io_error(path + ": no such file or folder");
    const std::string name = detail::lower(path);
    loaded_volume out;
    const detail::capture_itk_messages messages;
    try {
        register_itk_formats();
        if (fs::is_directory(path, ec))
            out = detail::read_dicom(path);
        else if (detail::ends_with(name, ".inr") || detail::ends_with(name, ".inr.gz"))
            out = detail::read_inr(path);
        else
            out = detail::read_itk_file(path);
    } catch (const itk::ExceptionObject& e) {
        throw io_error(path + ": " + detail::itk_reason(e));
    }
    if (messages.text().find("not read completely") != std::string::npos)
        throw io_error(path + ": the file ends before its voxel data does (truncated?)");
    const auto [lo, hi] = std::minmax_element(out.voxels.values.begin(), out.voxels.values.end());
    out.info.dims = out.voxels.grid.dims;
    out.info.spacing = out.voxels.grid.spacing;
    out.info.origin = out.voxels.grid.origin;
    out.info.min = *lo;
    out.info.max = *hi;
    try {
        require_finite(out.voxels);
    } catch (const std::invalid_argument& e) {
        throw io_error(path + ": " + e.what());
    }
    return out;
}

} // namespace shell::io
