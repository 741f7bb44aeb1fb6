// Volume input (shell::io): every format written by an independent writer (ITK's, or an INR
// header spelled out here) reads back to the same voxels at the same world positions; axis flips
// are undone; what cannot be read is refused with the file and the reason.
#include "shell/io/volume.hpp"
#include "shell/phantom.hpp"
#include "support/scratch.hpp"

#include <doctest/doctest.h>
#include <itkImageFileWriter.h>
#include <itkImageSeriesWriter.h>
#include <itkNumericSeriesFileNames.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

using namespace shell;
namespace fs = std::filesystem;

namespace {

fs::path scratch(const std::string& name) {
    return test::scratch_file("shell-io-tests", name);
}

/// A small int16 CT with odd sizes and an off-centre origin.
volume<float> sample() {
    volume<float> v = thorax_phantom({11, 7, 5}, {1.5, 1.25, 2.5}, 0.0);
    v.grid.origin = {-7.5, 3.25, 10.0};
    return v;
}

using short_image = itk::Image<std::int16_t, 3>;

/// The volume as an ITK image of pixel type T, with the given direction diagonal (axis flips).
template <class T = std::int16_t>
typename itk::Image<T, 3>::Pointer to_itk(const volume<float>& v,
                                          std::array<int, 3> flip = {0, 0, 0}) {
    using short_image = itk::Image<T, 3>;
    auto image = short_image::New();
    typename short_image::SizeType size;
    typename short_image::SpacingType spacing;
    typename short_image::PointType origin;
    typename short_image::DirectionType direction;
    direction.SetIdentity();
    for (int a = 0; a < 3; ++a) {
        size[a] = std::size_t(v.grid.dims[a]);
        spacing[a] = v.grid.spacing[a];
        // A flipped axis stores voxel n-1 first: its first voxel is the last one's position.
        origin[a] = v.grid.origin[a] + (flip[a] ? v.grid.spacing[a] * (v.grid.dims[a] - 1) : 0.0);
        direction[a][a] = flip[a] ? -1.0 : 1.0;
    }
    image->SetRegions(typename short_image::RegionType(size));
    image->SetSpacing(spacing);
    image->SetOrigin(origin);
    image->SetDirection(direction);
    image->Allocate();
    for (int z = 0; z < v.grid.dims[2]; ++z)
        for (int y = 0; y < v.grid.dims[1]; ++y)
            for (int x = 0; x < v.grid.dims[0]; ++x) {
                const int sx = flip[0] ? v.grid.dims[0] - 1 - x : x;
                const int sy = flip[1] ? v.grid.dims[1] - 1 - y : y;
                const int sz = flip[2] ? v.grid.dims[2] - 1 - z : z;
                image->SetPixel({sx, sy, sz}, T(v.at(x, y, z)));
            }
    return image;
}

template <class Image>
void write_itk(const Image* image, const fs::path& path) {
    io::register_itk_formats();
    auto writer = itk::ImageFileWriter<Image>::New();
    writer->SetInput(image);
    writer->SetFileName(path.string());
    writer->Update();
}

void check_same(const volume<float>& want, const io::loaded_volume& got) {
    REQUIRE(got.voxels.grid.dims == want.grid.dims);
    for (int a = 0; a < 3; ++a) {
        CHECK(got.voxels.grid.spacing[a] == doctest::Approx(want.grid.spacing[a]));
        CHECK(got.voxels.grid.origin[a] == doctest::Approx(want.grid.origin[a]));
    }
    std::size_t different = 0;
    for (std::size_t i = 0; i < want.values.size(); ++i)
        different += got.voxels.values[i] != want.values[i];
    CHECK(different == 0);
}

} // namespace

TEST_CASE("io: MetaImage, NRRD and NIfTI read back voxel for voxel") {
    const volume<float> v = sample();
    for (const char* name : {"ct.mha", "ct.nrrd", "ct.nii", "ct.nii.gz"}) {
        INFO(name);
        const fs::path path = scratch(name);
        write_itk(to_itk(v).GetPointer(), path);
        const io::loaded_volume got = io::read_volume(path.string());
        check_same(v, got);
        CHECK(got.info.voxel_type == "int16");
        CHECK(got.info.min == doctest::Approx(*std::min_element(v.values.begin(), v.values.end())));
    }
    CHECK(io::read_volume(scratch("ct.mha").string()).info.format == "MetaImage");
    CHECK(io::read_volume(scratch("ct.nrrd").string()).info.format == "NRRD");
    CHECK(io::read_volume(scratch("ct.nii.gz").string()).info.format == "NIfTI");
}

TEST_CASE("io: uint8, uint16 and float voxels read back; other types are refused") {
    volume<float> v = sample();
    auto check_type = [&](auto image, const char* name, const char* type) {
        const fs::path path = scratch(name);
        write_itk(image.GetPointer(), path);
        const io::loaded_volume got = io::read_volume(path.string());
        CHECK(got.info.voxel_type == std::string(type));
        return got;
    };
    volume<float> bytes = v, words = v, reals = v;
    for (float& x : bytes.values) x = std::clamp(std::round((x + 1000.0f) / 16.0f), 0.0f, 255.0f);
    for (float& x : words.values) x = x + 1024.0f;
    for (float& x : reals.values) x = 0.5f * x + 0.25f;
    check_same(bytes, check_type(to_itk<std::uint8_t>(bytes), "u8.nrrd", "uint8"));
    check_same(words, check_type(to_itk<std::uint16_t>(words), "u16.mha", "uint16"));
    check_same(reals, check_type(to_itk<float>(reals), "f32.nii", "float"));
    write_itk(to_itk<std::int32_t>(v).GetPointer(), scratch("i32.mha"));
    CHECK_THROWS_WITH_AS(io::read_volume(scratch("i32.mha").string()),
                         doctest::Contains("is not supported"), io::io_error);
}

TEST_CASE("io: an orientation of axis flips is undone, keeping world positions") {
    const volume<float> v = sample();
    for (std::array<int, 3> flip : {std::array<int, 3>{1, 0, 0}, {0, 1, 1}, {1, 1, 1}}) {
        INFO("flips ", flip[0], flip[1], flip[2]);
        const fs::path path = scratch("flipped.nrrd");
        write_itk(to_itk(v, flip).GetPointer(), path);
        const io::loaded_volume got = io::read_volume(path.string());
        check_same(v, got);
        CHECK(got.info.flipped == flip);
    }
}

TEST_CASE("io: an oblique orientation is refused") {
    auto image = to_itk(sample());
    short_image::DirectionType d;
    d.SetIdentity();
    d[0][0] = d[1][1] = std::sqrt(0.5);
    d[0][1] = -std::sqrt(0.5);
    d[1][0] = std::sqrt(0.5);
    image->SetDirection(d);
    const fs::path path = scratch("oblique.mha");
    write_itk(image.GetPointer(), path);
    CHECK_THROWS_WITH_AS(io::read_volume(path.string()), doctest::Contains("obliquely"),
                         io::io_error);
}

TEST_CASE("io: an INR volume reads back") {
    const volume<float> v = sample();
    std::string header = "#INRIMAGE-4#{\nXDIM=11\nYDIM=7\nZDIM=5\nVDIM=1\nTYPE=signed fixed\n"
                         "PIXSIZE=16 bits\nSCALE=2**0\nCPU=decm\nVX=1.5\nVY=1.25\nVZ=2.5\n"
                         "TX=-7.5\nTY=3.25\nTZ=10\n";
    header.resize(256 - 4, '\n');
    header += "##}\n";
    const fs::path path = scratch("ct.inr");
    {
        std::ofstream out(path, std::ios::binary);
        out << header;
        for (float value : v.values) {
            const std::int16_t s = std::int16_t(value);
            out.write(reinterpret_cast<const char*>(&s), sizeof s);
        }
    }
    const io::loaded_volume got = io::read_volume(path.string());
    CHECK(got.info.format == "INR");
    CHECK(got.info.voxel_type == "int16");
    check_same(v, got);
}

TEST_CASE("io: a DICOM series reads back in slice order with rescale applied") {
    const volume<float> v = sample();
    const fs::path dir = scratch("dicom");
    fs::remove_all(dir);
    fs::create_directories(dir);
    io::register_itk_formats();
    using slice = itk::Image<std::int16_t, 2>;
    auto writer = itk::ImageSeriesWriter<short_image, slice>::New();
    auto dicom = itk::GDCMImageIO::New();
    auto names = itk::NumericSeriesFileNames::New();
    names->SetSeriesFormat((dir / "slice%03d.dcm").string());
    names->SetStartIndex(1);
    names->SetEndIndex(v.grid.dims[2]);
    writer->SetInput(to_itk(v));
    writer->SetImageIO(dicom);
    writer->SetFileNames(names->GetFileNames());
    writer->Update();
    const io::loaded_volume got = io::read_volume(dir.string());
    CHECK(got.info.format == "DICOM series");
    CHECK(got.info.slices == std::size_t(v.grid.dims[2]));
    REQUIRE(got.voxels.grid.dims == v.grid.dims);
    std::size_t different = 0;
    for (std::size_t i = 0; i < v.values.size(); ++i)
        different += got.voxels.values[i] != v.values[i];
    CHECK(different == 0);
}

TEST_CASE("io: what cannot be read is refused with the file and the reason") {
    CHECK_THROWS_WITH_AS(io::read_volume(scratch("absent.mha").string()),
                         doctest::Contains("no such file"), io::io_error);
    const fs::path text = scratch("not-a-volume.txt");
    std::ofstream(text) << "hello\n";
    CHECK_THROWS_AS(io::read_volume(text.string()), io::io_error);
    const fs::path empty = scratch("empty-dicom");
    fs::create_directories(empty);
    CHECK_THROWS_WITH_AS(io::read_volume(empty.string()), doctest::Contains("no DICOM series"),
                         io::io_error);
    // A MetaImage whose data stops short of what its header promises.
    write_itk(to_itk(sample()).GetPointer(), scratch("whole.mha"));
    std::ifstream in(scratch("whole.mha"), std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::ofstream(scratch("truncated.mha"), std::ios::binary) << bytes.substr(0, bytes.size() - 40);
    CHECK_THROWS_AS(io::read_volume(scratch("truncated.mha").string()), io::io_error);
}
