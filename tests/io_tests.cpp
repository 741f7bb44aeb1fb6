// Volume input (shell::io): every format written by an independent writer (ITK's, or an INR
// header spelled out here) reads back to the same voxels at the same world positions; axis flips
// are undone; what cannot be read is refused with the file and the reason.
#include "shell/io/camera_file.hpp"
#include "shell/io/image_output.hpp"
#include "shell/io/volume.hpp"
#include "shell/phantom.hpp"
#include "support/scratch.hpp"

#include <doctest/doctest.h>
#include <itkImageFileWriter.h>
#include <itkImageSeriesWriter.h>
#include <itkNumericSeriesFileNames.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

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

TEST_CASE("io: uint8, uint16 and float voxels read back, other types are refused") {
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

namespace {

/// Files in a folder whose names contain `part`.
std::size_t files_containing(const fs::path& folder, const std::string& part) {
    std::size_t n = 0;
    for (const auto& entry : fs::directory_iterator(folder))
        n += entry.path().filename().string().find(part) != std::string::npos;
    return n;
}

} // namespace

TEST_CASE("io: a write interrupted by a signal leaves neither the output nor a temporary file") {
    const fs::path out = scratch("interrupted.raw");
    fs::remove(out);
    for (const auto& entry : fs::directory_iterator(out.parent_path())) // earlier runs' leftovers
        if (entry.path().filename().string().starts_with("interrupted.raw."))
            fs::remove(entry.path());
    for (int signal : {SIGTERM, SIGINT}) {
        const pid_t child = ::fork();
        REQUIRE(child >= 0);
        if (child == 0) {
            std::signal(signal, SIG_DFL); // as in a program of its own, not under doctest
            io::write_atomically(out.string(), [&](std::FILE* f) {
                std::fputs("half an image", f);
                std::fflush(f);
                ::raise(signal);
            });
            ::_exit(0); // not reached: the signal ends the process
        }
        int status = 0;
        REQUIRE(::waitpid(child, &status, 0) == child);
        CHECK(WIFSIGNALED(status));
        CHECK(WTERMSIG(status) == signal);
        CHECK(!fs::exists(out));
        CHECK(files_containing(out.parent_path(), "interrupted.raw.") == 0);
    }
}

TEST_CASE("io: a failed write keeps the existing file, and never touches a user's .partial file") {
    const fs::path out = scratch("kept.raw"), users = scratch("kept.raw.partial");
    std::ofstream(out) << "the user's image";
    std::ofstream(users) << "the user's own file";
    CHECK_THROWS_WITH(
        io::write_atomically(out.string(), [](std::FILE*) { throw std::runtime_error("stop"); }),
        "stop");
    std::ifstream a(out), b(users);
    std::string first, second;
    std::getline(a, first);
    std::getline(b, second);
    CHECK(first == "the user's image");
    CHECK(second == "the user's own file");
    const float pixel = 1.5f;
    io::write_raw(out.string(), 1, 1, &pixel);
    CHECK(fs::file_size(out) == 4);
    CHECK(fs::file_size(users) == std::string("the user's own file").size());
    CHECK(files_containing(out.parent_path(), "kept.raw.") == 1); // the user's file alone
}

TEST_CASE("io: PFM and PGM are written as plastimatch writes them") {
    const std::vector<float> pixels{0.25f, -3.0f, 2.5f, 70000.0f, std::nanf(""), 1.49f};
    const fs::path pfm = scratch("image.pfm"), pgm = scratch("image.pgm");
    io::write_pfm(pfm.string(), 3, 2, pixels.data());
    io::write_pgm(pgm.string(), 3, 2, pixels.data());

    std::ifstream f(pfm, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    const std::string header = "Pf\n3 2\n-1\n";
    REQUIRE(bytes.size() == header.size() + 6 * sizeof(float));
    CHECK(bytes.substr(0, header.size()) == header);
    // Row 0 first, as in plastimatch's raw files.
    std::vector<float> back(6);
    std::memcpy(back.data(), bytes.data() + header.size(), 6 * sizeof(float));
    for (std::size_t i = 0; i < 6; ++i)
        if (!std::isnan(pixels[i])) CHECK(back[i] == pixels[i]);

    std::ifstream g(pgm);
    std::string magic, comment, rest;
    int w = 0, h = 0, top = 0;
    g >> magic;
    std::getline(g, rest);
    std::getline(g, comment);
    g >> w >> h >> top;
    CHECK(magic == "P2");
    CHECK(comment.front() == '#');
    CHECK((w == 3 && h == 2 && top == 65535));
    // Rounded to the nearest level, clamped to 0..65535, NaN to 0.
    std::vector<long> levels;
    for (long v; g >> v;) levels.push_back(v);
    CHECK(levels == std::vector<long>{0, 0, 3, 65535, 0, 1});
}

TEST_CASE("io: a view's camera file maps every pixel's point to that pixel") {
    drr_geometry g;
    g.sad = 800.0;
    g.sid = 1300.0;
    g.normal = {0.3, -1.0, 0.2};
    g.vup = {0.1, 0.0, 1.0};
    g.resolution = {7, 5};
    g.size_mm = {350.0, 210.0};
    g.center_px = {2.0, 3.5};
    g.isocenter = vec3{4.0, -2.0, 7.5};
    const drr_view view = view_of(g, sample().grid);
    const camera_matrices m = camera_of(view, g.sad);
    const fs::path path = scratch("view.txt");
    io::write_camera(path.string(), m);

    // Read the file back as plastimatch's readers do: numbers in order, two headings.
    std::ifstream in(path);
    std::vector<double> numbers;
    std::vector<std::string> headings;
    for (std::string word; in >> word;) {
        if (word == "Extrinsic" || word == "Intrinsic")
            headings.push_back(word);
        else
            numbers.push_back(std::stod(word));
    }
    CHECK(headings == std::vector<std::string>{"Extrinsic", "Intrinsic"});
    REQUIRE(numbers.size() == 2 + 12 + 2 + 3 + 16 + 12);
    CHECK(numbers[14] == doctest::Approx(800.0));
    CHECK(numbers[15] == doctest::Approx(1300.0));
    // Every pixel's point on the detector, and a point halfway along its ray, land on the pixel.
    for (int r = 0; r < 5; ++r)
        for (int c = 0; c < 7; ++c) {
            const ray pixel = drr_ray(view, std::size_t(r) * 7 + std::size_t(c));
            for (double t : {1.0, 0.5}) {
                double p[3];
                for (int i = 0; i < 3; ++i) {
                    p[i] = numbers[2 + 4 * i + 3];
                    for (int a = 0; a < 3; ++a)
                        p[i] += numbers[2 + 4 * i + a] *
                                (double(pixel.origin[a]) + t * double(pixel.direction[a]));
                }
                CHECK(numbers[0] + p[0] / p[2] == doctest::Approx(c).epsilon(1e-5));
                CHECK(numbers[1] + p[1] / p[2] == doctest::Approx(r).epsilon(1e-5));
            }
        }
    // A detector not square to its central ray has no camera of this form.
    drr_view skewed = view;
    skewed.v[0] += 0.1 * skewed.u[0];
    skewed.v[1] += 0.1 * skewed.u[1];
    skewed.v[2] += 0.1 * skewed.u[2];
    CHECK_THROWS_WITH_AS(camera_of(skewed, g.sad), doctest::Contains("not square"),
                         std::invalid_argument);
}
