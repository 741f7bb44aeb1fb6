// shellrt drr: the geometry equals an independent spelling of plastimatch's formulas, and the
// images of the phantom and of a real CT (the lung CT, else the head CT of scripts/fetch-data)
// through a lossless partition equal the exact oracle per pixel, on every structure and backend.
#include "backproject_command.hpp"
#include "drr_command.hpp"
#include "progress_line.hpp"
#include "support/lung.hpp"
#include "support/scratch.hpp"
#include "trace_command.hpp"

#include "shell/bench/evaluation.hpp"

#include "shell/oracle.hpp"
#include "shell/phantom.hpp"

#include <doctest/doctest.h>
#include <itkImageFileWriter.h>
#include <png.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>

using namespace shell;
namespace fs = std::filesystem;

namespace {

fs::path scratch(const std::string& name) {
    return test::scratch_file("shell-shellrt-tests", name);
}

/// The noise-free phantom's tissue classes as labels: 0 (air), 3 (soft tissue), 7 (bone).
volume<float> tissue_labels(const index3& dims) {
    volume<float> labels = thorax_phantom(dims, {1.953, 1.953, 2.5}, 0.0);
    for (float& x : labels.values) x = x < -500.0f ? 0.0f : (x < 100.0f ? 3.0f : 7.0f);
    return labels;
}

/// Writes a volume as MetaImage through ITK (an independent writer), its voxels as Pixel.
template <class Pixel = float>
void write_volume(const volume<float>& v, const fs::path& path) {
    io::register_itk_formats();
    using image = itk::Image<Pixel, 3>;
    auto out = image::New();
    typename image::SizeType size;
    typename image::SpacingType spacing;
    typename image::PointType origin;
    for (int a = 0; a < 3; ++a) {
        size[a] = std::size_t(v.grid.dims[a]);
        spacing[a] = v.grid.spacing[a];
        origin[a] = v.grid.origin[a];
    }
    out->SetRegions(typename image::RegionType(size));
    out->SetSpacing(spacing);
    out->SetOrigin(origin);
    out->Allocate();
    std::transform(v.values.begin(), v.values.end(), out->GetBufferPointer(),
                   [](float x) { return Pixel(x); });
    auto writer = itk::ImageFileWriter<image>::New();
    writer->SetInput(out);
    writer->SetFileName(path.string());
    writer->Update();
}

/// The bytes of a saved scene of a 12x10x8 phantom (octree, std-dev 30 HU), written as
/// STEM.shell beside its volume.
std::vector<unsigned char> phantom_scene(const std::string& stem,
                                         const std::string& layout = "paper") {
    const fs::path path = scratch(stem + "-volume.mha"), scene = scratch(stem + ".shell");
    write_volume(thorax_phantom({12, 10, 8}), path);
    rt::scene_request b;
    b.volume = path.string();
    b.criterion = 30.0;
    b.layout = layout;
    rt::run_build(b, scene.string(), true);
    std::ifstream in(scene, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::vector<float> read_raw(const std::string& path, std::size_t count) {
    std::vector<float> out(count);
    std::ifstream in(path, std::ios::binary);
    in.read(reinterpret_cast<char*>(out.data()), std::streamsize(count * sizeof(float)));
    REQUIRE(in.gcount() == std::streamsize(count * sizeof(float)));
    return out;
}

/// Every pixel of every view against the oracle, relative 1e-5 of the integral of magnitudes
/// (float rays, float images).
void check_against_oracle(const rt::drr_request& q, const volume<float>& v, double tolerance) {
    const rt::drr_summary s = rt::run_drr(q);
    const std::vector<drr_view> views = pipeline::views(q, v.grid);
    REQUIRE(s.files.size() == views.size());
    const oracle::raw_grid raw{
        {v.grid.dims[0], v.grid.dims[1], v.grid.dims[2]}, v.grid.spacing, v.grid.origin, v.values};
    std::size_t failures = 0;
    for (std::size_t k = 0; k < views.size(); ++k) {
        const std::vector<ray> rays = drr_rays(views[k]);
        const std::vector<float> image = read_raw(s.files[k], rays.size());
        for (std::size_t i = 0; i < rays.size(); ++i) {
            const ray& r = rays[i];
            const oracle::integral exact =
                oracle::line_integral(raw, {{r.origin[0], r.origin[1], r.origin[2]},
                                            {r.direction[0], r.direction[1], r.direction[2]},
                                            r.t_min,
                                            r.t_max});
            if (std::fabs(image[i] - exact.value) > tolerance * exact.magnitude + 1e-6 &&
                ++failures <= 3) {
                INFO("view ", k, " pixel ", i, ": ", image[i], " vs oracle ", exact.value);
                CHECK(false);
            }
        }
    }
    CHECK(failures == 0);
}

/// Rays from outside and from inside the volume, in every direction.
std::vector<ray> testing_rays(const grid& g) {
    std::vector<ray> rays;
    for (int i = 0; i < 200; ++i) {
        const double a = 0.37 * i, b = 0.11 * i;
        ray r;
        const bool inside = i % 3 == 0;
        for (int k = 0; k < 3; ++k) {
            const double centre = g.origin[k] + 0.5 * (g.dims[k] - 1) * g.spacing[k];
            r.origin[k] = float(centre + (inside ? 0.2 : 3.0) * g.dims[k] * g.spacing[k] *
                                             std::sin(a + 2.1 * k));
        }
        r.direction = {float(std::cos(a) * std::cos(b)), float(std::sin(a) * std::cos(b)),
                       float(std::sin(b) + 0.01)};
        if (!inside)
            for (int k = 0; k < 3; ++k) r.direction[k] = -r.origin[k] + 0.3f * r.direction[k];
        rays.push_back(r);
    }
    return rays;
}

} // namespace

TEST_CASE("shellrt: pixel rays follow plastimatch's geometry, spelled out independently") {
    drr_geometry g;
    g.sad = 700.0;
    g.sid = 1100.0;
    g.normal = {0.3, -1.0, 0.2};
    g.vup = {0.0, 0.1, 1.0};
    g.resolution = {7, 5};
    g.size_mm = {140.0, 90.0};
    g.center_px = {2.5, 1.0};
    g.isocenter = vec3{10.0, -4.0, 3.0};
    const std::vector<ray> rays = drr_rays(g, grid{}); // an isocenter given: the grid is not used
    // n = unit(normal); plt = unit(n x vup); pup = unit(plt x n); src = iso + sad n;
    // pixel = src - sid n + (c - c0)(Wmm/W)(-plt) + (r - r0)(Hmm/H)(-pup).
    const double len = std::sqrt(0.09 + 1.0 + 0.04);
    const double n[3] = {0.3 / len, -1.0 / len, 0.2 / len};
    double plt[3] = {n[1] * 1.0 - n[2] * 0.1, n[2] * 0.0 - n[0] * 1.0, n[0] * 0.1 - n[1] * 0.0};
    const double pl = std::sqrt(plt[0] * plt[0] + plt[1] * plt[1] + plt[2] * plt[2]);
    for (double& x : plt) x /= pl;
    double pup[3] = {plt[1] * n[2] - plt[2] * n[1], plt[2] * n[0] - plt[0] * n[2],
                     plt[0] * n[1] - plt[1] * n[0]};
    const double pu = std::sqrt(pup[0] * pup[0] + pup[1] * pup[1] + pup[2] * pup[2]);
    for (double& x : pup) x /= pu;
    for (int r = 0; r < 5; ++r)
        for (int c = 0; c < 7; ++c) {
            const ray& got = rays[std::size_t(r) * 7 + c];
            for (int a = 0; a < 3; ++a) {
                const double src = (*g.isocenter)[a] + 700.0 * n[a];
                const double pixel =
                    src - 1100.0 * n[a] + (c - 2.5) * 20.0 * -plt[a] + (r - 1.0) * 18.0 * -pup[a];
                CHECK(got.origin[a] == doctest::Approx(src).epsilon(1e-6));
                CHECK(got.origin[a] + got.direction[a] == doctest::Approx(pixel).epsilon(1e-5));
            }
            CHECK(got.t_min == 0.0f);
            CHECK(got.t_max == 1.0f);
        }
    // Row 0 lies on the vup side.
    CHECK(rays.front().direction[2] > rays.back().direction[2]);
}

TEST_CASE("DRR geometry: an isocenter left unset is the centre of the volume's box") {
    grid volume;
    volume.dims = {10, 20, 5};
    volume.spacing = {1.0, 0.5, 2.0};
    volume.origin = {-3.0, 4.0, 10.0};
    drr_geometry g;
    g.resolution = {3, 2};
    const std::vector<ray> centred = drr_rays(g, volume);
    g.isocenter = vec3{1.5, 8.75, 14.0}; // origin + (dims - 1) spacing / 2
    const std::vector<ray> given = drr_rays(g, volume);
    REQUIRE(centred.size() == given.size());
    for (std::size_t i = 0; i < given.size(); ++i)
        for (int a = 0; a < 3; ++a) {
            CHECK(centred[i].origin[a] == given[i].origin[a]);
            CHECK(centred[i].direction[a] == given[i].direction[a]);
        }
}

TEST_CASE("shellrt: DRRs of the phantom through lossless partitions equal the oracle per pixel") {
    const volume<float> v = thorax_phantom({40, 32, 24});
    const fs::path path = scratch("phantom.mha");
    write_volume(v, path);
    rt::drr_request q;
    q.volume = path.string();
    q.hu_conversion = pipeline::hu_conversion::none; // the oracle integrates the HU as they are
    q.format = pipeline::image_format::raw;
    q.force = true;
    q.geometry.resolution = {48, 40};
    q.geometry.size_mm = {160.0, 120.0};
    q.angles = 3;
    q.start_angle = 20.0;
    for (const char* structure : {"shell", "kdrope", "dda"})
        for (const char* backend : {"scalar", "simd", "opencl"}) {
            const std::string label = std::string(structure) + " on " + backend;
            INFO(label);
            q.structure = parse<pipeline::structure_kind>(structure);
            q.backend = parse<backend_kind>(backend);
            q.prefix =
                (scratch("phantom-") += std::string(structure) + "-" + backend + "-").string();
            // Float walks of rays from a source a metre away carry about 1e-4 mm per boundary in
            // t: 5e-4 of the magnitude covers the pixels that only clip a corner of the volume.
            check_against_oracle(q, v, std::string(backend) == "scalar" ? 1e-5 : 5e-4);
        }
}

TEST_CASE("shellrt: a DRR of a real CT at threshold 0 equals the oracle per pixel") {
    const std::optional<test::real_ct> ct = test::any_real_ct();
    if (!ct) {
        MESSAGE(test::real_ct_absent);
        return;
    }
    MESSAGE("on the ", ct->name, " CT, ", ct->path);
    rt::drr_request q;
    q.volume = ct->path;
    q.hu_conversion = pipeline::hu_conversion::none; // the oracle integrates the HU as they are
    q.structure = pipeline::structure_kind::shell;
    q.format = pipeline::image_format::raw;
    q.force = true;
    q.prefix = scratch(ct->name + "-").string();
    q.bounded = false; // the paper's std-dev threshold, at 0: lossless
    q.geometry.resolution = {64, 48};
    q.geometry.size_mm = {800.0, 600.0};
    check_against_oracle(q, ct->ct, 1e-5);
}

TEST_CASE("shellrt: outputs are refused before any work when they cannot be written") {
    const volume<float> v = thorax_phantom({8, 8, 8});
    const fs::path path = scratch("small.mha");
    write_volume(v, path);
    rt::drr_request q;
    q.volume = path.string();
    q.prefix = scratch("exists-").string();
    q.format = pipeline::image_format::raw;
    q.force = true;
    rt::run_drr(q);
    q.force = false;
    CHECK_THROWS_WITH(rt::run_drr(q), doctest::Contains("exists (use --force"));
    // A missing folder is made, as plastimatch makes it; one that cannot be (under a file) is
    // refused before anything is read.
    fs::remove_all(scratch("missing-folder"));
    q.prefix = (scratch("missing-folder") / "x").string();
    CHECK(fs::exists(rt::run_drr(q).files[0]));
    q.prefix = (scratch("exists-0000.raw") / "x").string();
    CHECK_THROWS_WITH(rt::run_drr(q), doctest::Contains("the output folder cannot be made"));
    q.prefix = scratch("inside-").string();
    q.geometry.sad = 1.0;
    CHECK_THROWS_WITH(rt::run_drr(q), doctest::Contains("source lies inside"));
    q.geometry.sad = 1000.0;
    q.geometry.size_mm = {0.0, 10.0};
    CHECK_THROWS_WITH(rt::run_drr(q), doctest::Contains("detector size must be positive"));
    q.geometry.size_mm = {100.0, 100.0};
    drr_view inside;
    inside.source = {0.0, -900.0, 0.0};
    inside.center = {0.0, 0.0, 0.0}; // the phantom's centre
    inside.u = {1.0, 0.0, 0.0};
    inside.v = {0.0, 0.0, -1.0};
    inside.resolution = {8, 8};
    q.explicit_view = inside;
    CHECK_THROWS_WITH(rt::run_drr(q), doctest::Contains("detector lies inside"));
    CHECK(!fs::exists(scratch("inside-0000.raw")));
}

TEST_CASE("shellrt: a saved and reloaded scene traces identically, and a damaged one is refused") {
    const volume<float> v = thorax_phantom({30, 26, 20});
    const fs::path path = scratch("scene-volume.mha"), scene = scratch("phantom.shell");
    write_volume(v, path);
    rt::scene_request b;
    b.volume = path.string();
    b.criterion = 20.0; // max deviation, HU: a lossy partition
    const rt::build_summary built = rt::run_build(b, scene.string(), true);
    CHECK(built.regions > 0);
    CHECK(built.regions < v.grid.voxel_count());
    CHECK_THROWS_WITH(rt::run_build(b, scene.string(), false), doctest::Contains("exists"));

    rt::drr_request q;
    static_cast<rt::scene_request&>(q) = b;
    q.format = pipeline::image_format::raw;
    q.force = true;
    q.geometry.resolution = {40, 32};
    q.geometry.size_mm = {150.0, 120.0};
    q.prefix = scratch("from-volume-").string();
    const rt::drr_summary direct = rt::run_drr(q);
    q.volume = scene.string();
    q.prefix = scratch("from-scene-").string();
    const rt::drr_summary saved = rt::run_drr(q);
    CHECK(saved.regions == direct.regions);
    CHECK(read_raw(saved.files[0], 40 * 32) == read_raw(direct.files[0], 40 * 32));
    // The scene states its partition's bound, and keeps it: every pixel within the largest
    // deviation times its chord (the oracle's integral of ones) of the volume's exact DRR.
    CHECK(built.max_deviation > 0.0);
    CHECK(saved.max_deviation == doctest::Approx(built.max_deviation));
    CHECK(direct.max_deviation == doctest::Approx(built.max_deviation));
    {
        rt::drr_request exact = q;
        exact.volume = path.string();
        exact.structure = pipeline::structure_kind::dda;
        exact.prefix = scratch("exact-").string();
        const std::vector<float> want = read_raw(rt::run_drr(exact).files[0], 40 * 32),
                                 got = read_raw(saved.files[0], 40 * 32);
        const std::vector<ray> rays = drr_rays(pipeline::views(q, v.grid)[0]);
        // The grid holds a view of its values: they must outlive it.
        const std::vector<float> unit(v.values.size(), 1.0f);
        const oracle::raw_grid ones{
            {v.grid.dims[0], v.grid.dims[1], v.grid.dims[2]}, v.grid.spacing, v.grid.origin, unit};
        std::size_t beyond = 0, off = 0;
        for (std::size_t i = 0; i < rays.size(); ++i) {
            const ray& r = rays[i];
            const double chord =
                oracle::line_integral(ones, {{r.origin[0], r.origin[1], r.origin[2]},
                                             {r.direction[0], r.direction[1], r.direction[2]},
                                             r.t_min,
                                             r.t_max})
                    .value;
            const double error = std::fabs(double(got[i]) - double(want[i]));
            beyond += error > built.max_deviation * chord + 1e-5 * std::fabs(want[i]) + 1e-6;
            off += error > 1e-5 * std::fabs(want[i]) + 1e-6;
        }
        CHECK(beyond == 0);
        CHECK(off > 0); // lossy indeed, so the bound is what keeps these pixels
    }
    q.structure = pipeline::structure_kind::kdrope;
    q.prefix = scratch("from-scene-kd-").string();
    const rt::drr_summary kd = rt::run_drr(q);
    const std::vector<float> a = read_raw(kd.files[0], 40 * 32),
                             c = read_raw(direct.files[0], 40 * 32);
    for (std::size_t i = 0; i < a.size(); ++i) CHECK(a[i] == doctest::Approx(c[i]).epsilon(1e-5));

    std::ifstream in(scene, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::string flipped = bytes;
    flipped[bytes.size() / 2] ^= 0x10;
    std::ofstream(scratch("flipped.shell"), std::ios::binary) << flipped;
    CHECK_THROWS_WITH_AS(io::load_scene<density>(scratch("flipped.shell").string()),
                         doctest::Contains("checksum"), io::io_error);
    std::ofstream(scratch("short.shell"), std::ios::binary) << bytes.substr(0, bytes.size() / 3);
    CHECK_THROWS_AS(io::load_scene<density>(scratch("short.shell").string()), io::io_error);
    q.volume = scratch("short.shell").string();
    CHECK_THROWS_AS(rt::run_drr(q), io::io_error);
}

TEST_CASE("shellrt: every layout builds, saves and traces the same DRR, and limits refuse first") {
    const volume<float> v = thorax_phantom({30, 26, 20});
    const fs::path path = scratch("layout-volume.mha");
    write_volume(v, path);
    rt::drr_request q;
    q.volume = path.string();
    q.criterion = 20.0;
    q.format = pipeline::image_format::raw;
    q.force = true;
    q.geometry.resolution = {40, 32};
    q.geometry.size_mm = {150.0, 120.0};
    q.prefix = scratch("layout-paper-").string();
    const std::vector<float> paper = read_raw(rt::run_drr(q).files[0], 40 * 32);
    std::size_t paper_bytes = 0;
    std::size_t narrow_bytes = 0;
    for (const char* layout : {"paper", "faces", "compressed", "narrow"}) {
        CAPTURE(layout);
        rt::scene_request b = q;
        b.layout = layout;
        const fs::path scene = scratch(std::string(layout) + ".shell");
        const rt::build_summary built = rt::run_build(b, scene.string(), true);
        CHECK(built.layout == layout);
        if (built.layout == "paper") paper_bytes = built.structure_bytes;
        if (built.layout != "paper") CHECK(built.structure_bytes < paper_bytes);
        if (built.layout == "narrow") narrow_bytes = built.structure_bytes;
        CHECK(io::layout_name(io::scene_layout(scene.string())) == layout);
        // The file holds the partition beside the Shell: both sizes are reported, and agree.
        CHECK(built.file_bytes == fs::file_size(scene));
        CHECK(built.file_bytes > built.structure_bytes);
        CHECK(rt::read_scene_info(scene.string()).file_bytes == built.file_bytes);
        for (const std::string& input : {path.string(), scene.string()}) {
            rt::drr_request d = q;
            d.volume = input;
            d.layout = layout;
            d.prefix = scratch(std::string("layout-") + layout + "-").string();
            const rt::drr_summary s = rt::run_drr(d);
            CHECK(s.layout == layout);
            CHECK(s.structure_bytes == built.structure_bytes);
            const std::vector<float> image = read_raw(s.files[0], 40 * 32);
            for (std::size_t i = 0; i < image.size(); ++i)
                CHECK(image[i] == doctest::Approx(paper[i]).epsilon(1e-6));
        }
        // A scene keeps its layout: asking for another is refused, none is taken as its own.
        rt::drr_request other = q;
        other.volume = scene.string();
        other.layout = built.layout == "faces" ? "compressed" : "faces";
        CHECK_THROWS_WITH(rt::run_drr(other), doctest::Contains("rebuild it with --layout"));
        other.layout.clear();
        CHECK(rt::run_drr(other).layout == layout);
    }
    CHECK_THROWS_WITH_AS(io::load_scene<density>(scratch("compressed.shell").string()),
                         doctest::Contains("holds the compressed layout, not the paper layout"),
                         io::io_error);

    // --max-memory: refused with the planned size before anything is built or written.
    rt::scene_request limited = q;
    limited.layout = "compressed";
    limited.max_memory = 1000;
    const fs::path refused = scratch("refused.shell");
    fs::remove(refused);
    CHECK_THROWS_WITH(rt::run_build(limited, refused.string(), true),
                      doctest::Contains("more than --max-memory"));
    CHECK(!fs::exists(refused));
    rt::drr_request limited_drr = q;
    static_cast<rt::scene_request&>(limited_drr) = limited;
    limited_drr.prefix = scratch("refused-").string();
    fs::remove(scratch("refused-0000.raw"));
    // The request's images and rays are sized first, before the volume is read; a detector of
    // 2x2 pixels fits the 1000 bytes, and its Shell is refused.
    CHECK_THROWS_WITH(rt::run_drr(limited_drr),
                      doctest::Contains("1 view of 40 x 32 pixels would need "));
    limited_drr.geometry.resolution = {2, 2};
    CHECK_THROWS_WITH(rt::run_drr(limited_drr), doctest::Contains("compressed-layout Shell"));
    CHECK(!fs::exists(scratch("refused-0000.raw")));
    limited.max_memory = std::uint64_t(paper_bytes); // the compressed layout fits where paper would
    CHECK(rt::run_build(limited, refused.string(), true).structure_bytes <= paper_bytes);
    limited.layout = "paper";
    limited.max_memory = std::uint64_t(paper_bytes) - 1;
    CHECK_THROWS_WITH(rt::run_build(limited, refused.string(), true),
                      doctest::Contains((std::to_string(paper_bytes) + " bytes").c_str()));

    // Without --layout, drr takes the fastest layout whose plan fits --max-memory, and says so.
    rt::drr_request fitting = q;
    fitting.prefix = scratch("fitting-").string();
    fitting.max_memory = narrow_bytes;
    const rt::drr_summary fitted = rt::run_drr(fitting);
    CHECK(fitted.layout == "narrow");
    CHECK(fitted.structure_bytes == narrow_bytes);
    std::vector<std::string> planned;
    for (const std::string& line : fitted.explain)
        if (line.rfind("layout ", 0) == 0) planned.push_back(line);
    REQUIRE(planned.size() == 4);
    CHECK(planned[0].find("layout paper: planned") == 0);
    CHECK(planned[0].find("does not fit") != std::string::npos);
    CHECK(planned[3].find("layout narrow: planned") == 0);
    CHECK(planned[3].find("fits: chosen") != std::string::npos);
    const std::vector<float> image = read_raw(fitted.files[0], 40 * 32);
    for (std::size_t i = 0; i < image.size(); ++i)
        CHECK(image[i] == doctest::Approx(paper[i]).epsilon(1e-6));
    fitting.max_memory = paper_bytes;
    CHECK(rt::run_drr(fitting).layout == "paper");
    fitting.max_memory = narrow_bytes - 1;
    CHECK_THROWS_WITH(rt::run_drr(fitting), doctest::Contains("(the smallest layout)"));
}

TEST_CASE("shellrt: version-1 and version-2 scenes still load, without deviations") {
    const std::vector<unsigned char> saved = phantom_scene("v3");
    const fs::path scene = scratch("v3.shell");
    const std::string bytes(saved.begin(), saved.end());
    std::uint64_t regions;
    std::memcpy(&regions, saved.data() + 80, 8);
    // Version 2 is version 3 without the deviations after the values (104-byte header, then
    // 24-byte boxes and 4-byte values per region); version 1 is version 2 without the layout word
    // after the attribute. Each re-checksummed.
    const std::size_t deviations_at = 104 + 28 * std::size_t(regions);
    const std::string v2 =
        bytes.substr(0, 8) + std::string("\x02\0\0\0", 4) + bytes.substr(12, deviations_at - 12) +
        bytes.substr(deviations_at + 4 * regions, bytes.size() - 4 - deviations_at - 4 * regions);
    const std::string v1 =
        v2.substr(0, 8) + std::string("\x01\0\0\0", 4) + v2.substr(12, 4) + v2.substr(20);
    for (const auto& [name, content] : {std::pair{"v2.shell", v2}, std::pair{"v1.shell", v1}}) {
        std::string file = content;
        const auto crc = std::uint32_t(
            crc32(0L, reinterpret_cast<const Bytef*>(file.data()), static_cast<uInt>(file.size())));
        file.append(reinterpret_cast<const char*>(&crc), 4);
        std::ofstream(scratch(name), std::ios::binary) << file;
    }
    CHECK(io::scene_layout(scratch("v1.shell").string()) == SHELL_LAYOUT_PAPER);
    const auto a = io::load_scene<density>(scene.string());
    CHECK(a.deviations.size() == regions);
    CHECK(*std::max_element(a.deviations.begin(), a.deviations.end()) > 0.0f); // lossy: 30 HU
    for (const char* old : {"v2.shell", "v1.shell"}) {
        CAPTURE(old);
        const auto c = io::load_scene<density>(scratch(old).string());
        CHECK(c.deviations.empty());
        CHECK(a.shell.units.size() == c.shell.units.size());
        CHECK(std::memcmp(a.shell.units.data(), c.shell.units.data(),
                          a.shell.units.size() * sizeof(shell_unit)) == 0);
    }
    std::string future = bytes;
    future[8] = 9;
    std::ofstream(scratch("v9.shell"), std::ios::binary) << future;
    CHECK_THROWS_WITH(io::scene_layout(scratch("v9.shell").string()),
                      doctest::Contains("version 9 is not supported"));
}

TEST_CASE("shellrt: a scene altered behind a valid checksum is refused, not traced") {
    const std::vector<unsigned char> good = phantom_scene("altered");
    const auto loaded = io::parse_scene<density>(good, "good");
    const std::size_t regions = loaded.parts.regions(), units = loaded.shell.units.size();
    // Sections after the 104-byte header: boxes, values, deviations, tree nodes, bases, units,
    // checksum.
    const std::size_t boxes_at = 104, deviations_at = boxes_at + 28 * regions,
                      nodes_at = boxes_at + 32 * regions,
                      bases_at = nodes_at + 20 * (2 * regions - 1),
                      units_at = bases_at + 4 * regions;
    REQUIRE(units_at + 16 * units + 4 == good.size());
    auto altered = [&](std::size_t at, std::uint32_t value) {
        std::vector<unsigned char> bytes = good;
        std::memcpy(bytes.data() + at, &value, 4);
        const auto crc = std::uint32_t(crc32(0L, bytes.data(), uInt(bytes.size() - 4)));
        std::memcpy(bytes.data() + bytes.size() - 4, &crc, 4);
        return bytes;
    };
    auto word = [&](std::size_t at) {
        std::uint32_t value;
        std::memcpy(&value, good.data() + at, 4);
        return value;
    };
    const std::size_t last_unit = units_at + 16 * (units - 1);
    std::size_t wide = 0; // a box more than one voxel wide in x: moving its lo keeps it inside
    while (loaded.parts.boxes[wide].extent()[0] < 2) ++wide;
    const std::size_t wide_lo = boxes_at + 24 * wide;
    const std::pair<std::vector<unsigned char>, const char*> cases[] = {
        {altered(last_unit + 12, word(last_unit + 12) ^ 1u), "differs from the one its partition"},
        {altered(last_unit, word(last_unit) + 1), "differs from the one its partition"},
        {altered(last_unit + 8, 0x7fffffffu), "differs from the one its partition"},
        {altered(bases_at, word(bases_at) + 1), "differs from the one its partition"},
        {altered(wide_lo, word(wide_lo) + 1), "split tree is invalid"},
        {altered(nodes_at + 8, std::uint32_t(2 * regions)), "split tree is invalid"},
        {altered(nodes_at + 4, 0), "split tree is invalid"},
        {altered(20, 40), "split tree is invalid"},
        {altered(80, std::uint32_t(regions + 1)), "sizes are corrupt"},
        {altered(96, std::uint32_t(units - 1)), "trailing bytes"},
        {altered(deviations_at, 0xbf800000u), "deviation that is negative"},     // -1.0f
        {altered(deviations_at + 4, 0x7fc00000u), "deviation that is negative"}, // one NaN
    };
    for (const auto& [bytes, reason] : cases) {
        INFO(reason);
        CHECK_THROWS_WITH_AS(io::parse_scene<density>(bytes, "altered"), doctest::Contains(reason),
                             io::io_error);
    }
    // A paper Shell relabelled as faces: a valid partition whose units are not the faces layout's.
    const auto relabelled = altered(16, SHELL_LAYOUT_FACES);
    auto as_faces = [&] {
        return io::parse_scene<density, faces_layout>(relabelled, "relabelled");
    };
    CHECK_THROWS_WITH_AS(as_faces(), doctest::Contains("Shell units where its partition needs"),
                         io::io_error);
}

TEST_CASE("shellrt: a scene with any one unit replaced by another is refused, in every layout") {
    // The loader checks the units in place instead of rebuilding them; the structure a partition
    // builds is unique, so every unit that differs from it must be found.
    for (const std::string layout : {"paper", "faces", "compressed", "narrow"}) {
        CAPTURE(layout);
        const std::vector<unsigned char> good = phantom_scene("swapped-" + layout, layout);
        std::uint64_t units;
        std::memcpy(&units, good.data() + 96, 8);
        const std::size_t units_at = good.size() - 4 - 16 * units;
        auto unit = [&](std::size_t i) { return good.data() + units_at + 16 * i; };
        auto parse = [&](const std::vector<unsigned char>& bytes) {
            if (layout == "faces")
                return io::parse_scene<density, faces_layout>(bytes, "swapped").shell.units.size();
            if (layout == "compressed")
                return io::parse_scene<density, compressed_layout>(bytes, "swapped")
                    .shell.units.size();
            if (layout == "narrow")
                return io::parse_scene<density, narrow_layout>(bytes, "swapped").shell.units.size();
            return io::parse_scene<density, paper_layout>(bytes, "swapped").shell.units.size();
        };
        REQUIRE(parse(good) == units);
        std::size_t tried = 0;
        for (std::size_t i = 0; i < units; ++i) {
            // The next unit that differs: one naming another region, or the outside.
            std::size_t j = i + 1;
            while (j < units && std::memcmp(unit(i), unit(j), 16) == 0) ++j;
            if (j == units) continue;
            std::vector<unsigned char> bytes = good;
            std::memcpy(bytes.data() + units_at + 16 * i, unit(j), 16);
            const auto crc = std::uint32_t(crc32(0L, bytes.data(), uInt(bytes.size() - 4)));
            std::memcpy(bytes.data() + bytes.size() - 4, &crc, 4);
            ++tried;
            CAPTURE(i);
            CHECK_THROWS_WITH_AS(parse(bytes), doctest::Contains("Shell"), io::io_error);
        }
        CHECK(tried > units / 2);
    }
}

TEST_CASE(
    "shellrt: a narrow scene whose words name no record, or whose padding is set, is refused") {
    const std::vector<unsigned char> good = phantom_scene("narrow-words", "narrow");
    std::uint64_t regions, units;
    std::memcpy(&regions, good.data() + 80, 8);
    std::memcpy(&units, good.data() + 96, 8);
    const std::size_t units_at = good.size() - 4 - 16 * units;
    const std::size_t table = units - regions - 1; // the first record: the OSU's
    auto parse_with = [&](std::size_t at, std::uint32_t word) {
        std::vector<unsigned char> bytes = good;
        std::memcpy(bytes.data() + units_at + at, &word, 4);
        const auto crc = std::uint32_t(crc32(0L, bytes.data(), uInt(bytes.size() - 4)));
        std::memcpy(bytes.data() + bytes.size() - 4, &crc, 4);
        return io::parse_scene<density, narrow_layout>(bytes, "narrow-words");
    };
    std::uint32_t first;
    std::memcpy(&first, good.data() + units_at, 4);
    CHECK(parse_with(0, first).shell.units.size() == units);
    // A word naming a unit of the words, one beyond the array, another region's record.
    for (const std::uint32_t word :
         {std::uint32_t(0), std::uint32_t(table - 1), std::uint32_t(units), std::uint32_t(-1),
          std::uint32_t(first == table + 1 ? table + 2 : table + 1)}) {
        CAPTURE(word);
        CHECK_THROWS_WITH_AS(parse_with(0, word), doctest::Contains("Shell"), io::io_error);
    }
    // The last word before the table: a padding word where the cells do not fill their units.
    std::uint32_t last;
    std::memcpy(&last, good.data() + units_at + 16 * table - 4, 4);
    if (last == 0)
        CHECK_THROWS_WITH_AS(parse_with(16 * table - 4, 1), doctest::Contains("padding"),
                             io::io_error);
}

TEST_CASE("shellrt: trace reads CSV and binary rays, starting inside too, and refuses bad files") {
    const volume<float> v = thorax_phantom({24, 20, 16});
    const fs::path path = scratch("trace-volume.mha");
    write_volume(v, path);
    std::vector<ray> rays = testing_rays(v.grid);
    {
        std::ofstream csv(scratch("rays.csv"));
        csv << "ox,oy,oz,dx,dy,dz,t_min,t_max\n# a comment\n";
        csv.precision(9);
        for (const ray& r : rays)
            csv << r.origin[0] << "," << r.origin[1] << "," << r.origin[2] << "," << r.direction[0]
                << "," << r.direction[1] << "," << r.direction[2] << "," << r.t_min << ","
                << (std::isinf(r.t_max) ? 1e30f : r.t_max) << "\n";
        std::ofstream bin(scratch("rays.bin"), std::ios::binary);
        for (const ray& r : rays) {
            const float record[8] = {r.origin[0],    r.origin[1],    r.origin[2], r.direction[0],
                                     r.direction[1], r.direction[2], r.t_min,     r.t_max};
            bin.write(reinterpret_cast<const char*>(record), sizeof record);
        }
    }
    const std::vector<ray> from_csv = io::read_rays(scratch("rays.csv").string());
    const std::vector<ray> from_bin = io::read_rays(scratch("rays.bin").string());
    REQUIRE(from_csv.size() == rays.size());
    REQUIRE(from_bin.size() == rays.size());

    rt::trace_request q;
    q.volume = path.string();
    q.hu_conversion = pipeline::hu_conversion::none;
    q.structure = pipeline::structure_kind::shell;
    q.backend = backend_kind::scalar; // the double walk, bit for bit the one below
    q.rays = scratch("rays.bin").string();
    q.output = scratch("integrals.raw").string();
    q.force = true;
    rt::run_trace(q);
    const auto parts =
        make_partition<density>(v, partitioners::octree(partitioners::max_deviation(0.0)));
    const std::vector<float> expected = scalar::path_integrals(build_shell(parts), rays);
    CHECK(read_raw(q.output, rays.size()) == expected);

    // The simd backend's DDA packets trace the same rays, within float rounding of the brightest.
    q.structure = pipeline::structure_kind::dda;
    q.backend = backend_kind::simd;
    q.output = scratch("integrals-simd.raw").string();
    rt::run_trace(q);
    const std::vector<float> packets = read_raw(q.output, rays.size());
    const std::vector<float> exact = scalar::path_integrals(build_dda(v), rays);
    float brightest = 0.0f;
    for (float x : exact) brightest = std::max(brightest, std::fabs(x));
    std::size_t off = 0;
    for (std::size_t i = 0; i < rays.size(); ++i)
        off += std::fabs(packets[i] - exact[i]) > 1e-4f * brightest;
    CHECK(off == 0);
    q.structure = pipeline::structure_kind::shell;
    q.backend = backend_kind::scalar;

    q.query = pipeline::query_kind::regions;
    q.rays = scratch("rays.csv").string();
    q.output = scratch("regions.csv").string();
    rt::run_trace(q);
    std::ifstream lines(q.output);
    std::string header, line;
    std::getline(lines, header);
    CHECK(header == "ray,region,t_enter,t_exit,value");
    std::size_t count = 0;
    while (std::getline(lines, line)) ++count;
    std::size_t want = 0;
    for (const auto& list : scalar::region_lists(build_shell(parts), from_csv)) want += list.size();
    CHECK(count == want);

    std::ofstream(scratch("bad.csv")) << "1,2,3,0,0,1\n1,2,x\n";
    CHECK_THROWS_WITH(io::read_rays(scratch("bad.csv").string()), doctest::Contains("line 2"));
    std::ofstream(scratch("bad.bin"), std::ios::binary) << "0123456789";
    CHECK_THROWS_WITH(io::read_rays(scratch("bad.bin").string()),
                      doctest::Contains("not a whole number"));
}

TEST_CASE("shellrt bench: every structure on the same rays, checked against the scalar backend") {
    bench::options o;
    o.criteria = {{"octree", false, 30.0}, {"bsp", true, 40.0}};
    o.layouts = {"paper", "compressed"};
    o.rays = {300};
    o.drr_size = 12;
    o.views = 1;
    o.repeat = 1;
    o.sample = 64;
    const bench::evaluation e =
        bench::evaluate(thorax_phantom({24, 20, 16}), "phantom", o, nullptr);
    // (4 paper sets + 1 DRR) x (Shell in two layouts and Kd-rope per criterion, and the 3D-DDA).
    REQUIRE(e.rows.size() == 5 * 7);
    CHECK(e.worst_check() < 1e-4);
    for (const bench::row& r : e.rows) {
        CHECK(r.kernel_s > 0.0);
        CHECK(r.totals.regions > 0);
        if (r.structure->name == "Shell") {
            // One 16-byte unit per region, one more at most at the scene's edge.
            CHECK(r.totals.bytes_per_ray() >= 16.0 * r.totals.regions_per_ray());
            CHECK(r.totals.bytes_per_ray() <= 16.0 * (r.totals.regions_per_ray() + 1.0));
            CHECK(r.vs_kdrope > 0.0);
        }
        if (r.structure->name == "Shell compressed") {
            // Faces only: one unit per region and one per zero-length pass, none at the edge.
            CHECK(r.totals.bytes_per_ray() >= 16.0 * r.totals.regions_per_ray());
            CHECK(r.totals.bytes_per_ray() <= 16.0 * (r.totals.regions_per_ray() + 1.0) +
                                                  16.0 * double(r.totals.passes) / r.rays);
            CHECK(r.vs_paper > 0.0);
            CHECK(r.vs_kdrope > 0.0);
        }
        if (r.rays_label.rfind("DRR", 0) == 0) CHECK(r.drr_max >= 0.0);
    }
}

TEST_CASE("shellrt drr: HU recognised and converted, auto plans, a tolerance is kept and said") {
    const volume<float> hu = thorax_phantom({40, 32, 24});
    const fs::path path = scratch("tolerance-phantom.mha");
    write_volume(hu, path);
    volume<float> mu = hu;
    to_attenuation(mu);
    rt::drr_request q;
    q.volume = path.string();
    q.format = pipeline::image_format::raw;
    q.force = true;
    q.geometry.resolution = {48, 40};
    q.geometry.size_mm = {160.0, 120.0};
    q.angles = 2;

    // Defaults: HU converted (with a note), the planner's exact DDA, equal to the oracle of mu.
    q.prefix = scratch("auto-").string();
    const rt::drr_summary exact = rt::run_drr(q);
    CHECK(exact.note.find("values in HU") != std::string::npos);
    CHECK(exact.structure == pipeline::structure_kind::dda);
    CHECK(exact.plan.find("exact 3D-DDA") != std::string::npos);
    CHECK(exact.explain.size() == 3);
    CHECK(!exact.measured);
    q.hu_conversion = pipeline::hu_conversion::linear;
    check_against_oracle(q, mu, 1e-5);
    q.hu_conversion = pipeline::hu_conversion::automatic;

    // A tolerance through Shell, each check: calibrated, measured on random rays, and kept on
    // every body pixel of the images written (against the exact images above); certified, with
    // its bound and retrace stated.
    for (const auto check :
         {planner::tolerance_check::certified, planner::tolerance_check::sampled})
        for (const double tolerance : {0.02, 0.005}) {
            CAPTURE(tolerance);
            CAPTURE(shell::name(check));
            q.structure = pipeline::structure_kind::shell;
            q.tolerance = tolerance;
            q.check = check;
            q.prefix = scratch("tolerance-").string();
            const rt::drr_summary s = rt::run_drr(q);
            CHECK(s.measured);
            CHECK(s.error.worst <= tolerance);
            CHECK(s.error.body_rays > 0);
            CHECK(s.partition.find("calibrated") != std::string::npos);
            CHECK(s.regions < mu.grid.voxel_count());
            CHECK(s.bounded == (check == planner::tolerance_check::certified));
            if (s.bounded) {
                CHECK(s.certificate.pixels == 2u * 48u * 40u);
                CHECK(s.certificate.candidates > 0);
                CHECK(s.certificate.worst_bound <= tolerance);
            }
            for (std::size_t k = 0; k < s.files.size(); ++k) {
                const std::vector<float> image = read_raw(s.files[k], 48 * 40),
                                         truth = read_raw(exact.files[k], 48 * 40);
                CHECK(relative_error(image, truth).worst <= tolerance);
            }
        }
    q.check = planner::tolerance_check::certified;

    // A lossy partition without a tolerance states its measured error and its largest
    // deviation, which bounds every pixel's error by that times its chord (at most the volume's
    // diagonal).
    q.tolerance = 0.0;
    q.criterion = 60.0;
    q.bounded = false;
    q.prefix = scratch("lossy-").string();
    const rt::drr_summary lossy = rt::run_drr(q);
    CHECK(lossy.measured);
    CHECK(lossy.error.worst > 0.0);
    CHECK(!lossy.bounded);
    CHECK(lossy.max_deviation > 0.0);
    double diagonal = 0.0;
    for (int a = 0; a < 3; ++a) diagonal += std::pow(mu.grid.dims[a] * mu.grid.spacing[a], 2.0);
    diagonal = std::sqrt(diagonal);
    for (std::size_t k = 0; k < lossy.files.size(); ++k) {
        const std::vector<float> image = read_raw(lossy.files[k], 48 * 40),
                                 truth = read_raw(exact.files[k], 48 * 40);
        double worst = 0.0;
        for (std::size_t i = 0; i < image.size(); ++i)
            worst = std::max(worst, std::fabs(double(image[i]) - truth[i]));
        CHECK(worst <= lossy.max_deviation * diagonal * 1.0001);
    }

    // Raw HU through a lossy partition: integrals of air are negative, so a view may have no
    // body to measure; the run says so rather than failing.
    q.hu_conversion = pipeline::hu_conversion::none;
    q.prefix = scratch("lossy-raw-").string();
    const rt::drr_summary raw = rt::run_drr(q);
    CHECK(raw.measured);
    CHECK(raw.error.rays == 2 * 48 * 40); // every pixel sampled: 1,920 of 16,384 asked

    // A PNG shows the integrals, -e's exp(-integral) taken back to them: air dark, bone bright.
    const std::vector<float> transmitted{1.0f, 0.5f, 0.1f};
    CHECK(rt::detail::png_pixels(transmitted, true, {{0.0, -std::log(0.1)}}) ==
          std::vector<std::uint8_t>{0, 77, 255});
    CHECK(rt::detail::png_pixels({0.0f, 2.0f}, false) == std::vector<std::uint8_t>{0, 255});
    // Without a window, the body's 1st to 99th percentile: air and a body of integrals 1..100;
    // the body (10 and more, a tenth of the largest) has 91 pixels, the percentiles 10 and 99.
    std::vector<float> radiograph(100, 0.0f);
    for (int k = 1; k <= 100; ++k) radiograph.push_back(float(k));
    CHECK(rt::detail::auto_window(radiograph) == std::array<double, 2>{10.0, 99.0});
}

namespace {

/// A grey PNG's pixels, read back through libpng's simplified API.
std::vector<std::uint8_t> read_png(const std::string& path) {
    png_image image{};
    image.version = PNG_IMAGE_VERSION;
    REQUIRE(png_image_begin_read_from_file(&image, path.c_str()) != 0);
    image.format = PNG_FORMAT_GRAY;
    std::vector<std::uint8_t> pixels(PNG_IMAGE_SIZE(image));
    REQUIRE(png_image_finish_read(&image, nullptr, pixels.data(), 0, nullptr) != 0);
    return pixels;
}

} // namespace

TEST_CASE("shellrt drr: -e PNGs of a real CT spread the body over the grey levels, or --window") {
    const std::optional<test::real_ct> ct = test::any_real_ct();
    if (!ct) {
        MESSAGE(test::real_ct_absent);
        return;
    }
    MESSAGE("on the ", ct->name, " CT, ", ct->path);
    rt::drr_request q;
    q.volume = ct->path;
    q.force = true;
    q.exponential = true;
    q.geometry.resolution = {128, 128};
    q.geometry.size_mm = {800.0, 800.0}; // the whole body, with air about it
    q.prefix = scratch("window-" + ct->name + "-").string();
    q.format = pipeline::image_format::raw;
    const std::vector<float> transmitted = read_raw(rt::run_drr(q).files[0], 128 * 128);
    q.format = pipeline::image_format::png;
    const std::vector<std::uint8_t> png = read_png(rt::run_drr(q).files[0]);
    REQUIRE(png.size() == transmitted.size());

    // The body: integral at least a tenth of the view's largest. Linear in exp(-integral) over
    // the view's range, 60 % of the head CT's body pixels were 250 or more (48 % of the lung
    // CT's here); linear in the integral over the body's percentiles, about 3 % are.
    const float edge = std::pow(*std::min_element(transmitted.begin(), transmitted.end()), 0.1f);
    std::vector<int> body;
    for (std::size_t i = 0; i < png.size(); ++i)
        if (transmitted[i] <= edge) body.push_back(png[i]);
    REQUIRE(body.size() > 1000);
    const auto saturated = std::count_if(body.begin(), body.end(), [](int p) { return p >= 250; });
    CHECK(double(saturated) / double(body.size()) < 0.05);
    std::sort(body.begin(), body.end());
    CHECK(body[body.size() * 95 / 100] - body[body.size() * 5 / 100] >= 128);

    // --window fixes it: integrals from 0 to 5 over 0 to 255.
    q.window = std::array<double, 2>{0.0, 5.0};
    const std::vector<std::uint8_t> fixed = read_png(rt::run_drr(q).files[0]);
    std::size_t off = 0;
    for (std::size_t i = 0; i < fixed.size(); ++i) {
        const double grey = std::clamp(-std::log(transmitted[i]) / 5.0 * 255.0, 0.0, 255.0);
        off += std::abs(int(fixed[i]) - int(std::lround(grey))) > 1;
    }
    CHECK(off == 0);
    q.format = pipeline::image_format::mha;
    CHECK_THROWS_WITH(rt::run_drr(q), doctest::Contains("--window sets a PNG's grey levels"));
    q.format = pipeline::image_format::png;
    q.window = std::array<double, 2>{1.0, 0.0};
    CHECK_THROWS_WITH(rt::run_drr(q), doctest::Contains("--window needs LO below HI"));
}

TEST_CASE("shellrt drr: plastimatch's -s and --autoscale, and an output folder made") {
    const volume<float> v = thorax_phantom({32, 24, 20});
    const fs::path path = scratch("plastimatch-phantom.mha");
    write_volume(v, path);
    rt::drr_request q;
    q.volume = path.string();
    q.format = pipeline::image_format::raw;
    q.force = true;
    q.geometry.resolution = {24, 20};
    q.geometry.size_mm = {200.0, 160.0};
    fs::remove_all(scratch("made"));
    q.prefix = scratch("made/plain-").string();
    const std::vector<float> plain = read_raw(rt::run_drr(q).files[0], 24 * 20);
    CHECK(fs::is_directory(scratch("made")));
    // -s: the integrals times the scale, before -e.
    q.intensity_scale = 0.1;
    q.exponential = true;
    q.prefix = scratch("made/scaled-").string();
    const std::vector<float> scaled = read_raw(rt::run_drr(q).files[0], 24 * 20);
    for (std::size_t i = 0; i < plain.size(); ++i)
        CHECK(scaled[i] == doctest::Approx(std::exp(-0.1 * plain[i])).epsilon(1e-6));
    // --autoscale: each image's own range onto 0..255 (or the range given), linearly.
    q.intensity_scale = 1.0;
    q.exponential = false;
    q.autoscale = std::array<double, 2>{0.0, 255.0};
    q.prefix = scratch("made/autoscaled-").string();
    const std::vector<float> autoscaled = read_raw(rt::run_drr(q).files[0], 24 * 20);
    const auto [lo, hi] = std::minmax_element(plain.begin(), plain.end());
    REQUIRE(*hi > *lo);
    for (std::size_t i = 0; i < plain.size(); ++i)
        CHECK(autoscaled[i] ==
              doctest::Approx(255.0 * (plain[i] - *lo) / (*hi - *lo)).epsilon(1e-5).scale(255.0));
    q.intensity_scale = -1.0;
    CHECK_THROWS_WITH(rt::run_drr(q), doctest::Contains("the intensity scale must be positive"));
}

TEST_CASE("shellrt drr: a sampled check refuses a view one of its random rays finds beyond it") {
    planner::ray_sample sample;
    sample.indices = {0, 1, 2};
    sample.exact = {10.0f, 10.0f, 10.0f};
    const std::vector<float> within{10.0f, 10.05f, 9.95f}, beyond{10.0f, 10.2f, 10.0f};
    CHECK(pipeline::measured(within, sample, 0.01, "view 0").worst ==
          doctest::Approx(0.005).epsilon(1e-3));
    CHECK_THROWS_WITH(pipeline::measured(beyond, sample, 0.01, "view 3"),
                      doctest::Contains("view 3: sampled body rays up to 2%"));
    // Without a tolerance (a certified one, or none) nothing is refused, only measured.
    CHECK(pipeline::measured(beyond, sample, 0.0, "view 3").worst ==
          doctest::Approx(0.02).epsilon(1e-3));
}

TEST_CASE("shellrt drr --labels: per-label chord lengths equal the oracle's, Shell's the DDA's") {
    // Labels 0 (air), 3 (soft tissue), 7 (bone) of the noise-free phantom, as uint8.
    const volume<float> labels = tissue_labels({24, 20, 16});
    const fs::path path = scratch("labels.mha");
    write_volume<std::uint8_t>(labels, path);
    rt::drr_request q;
    q.labels = path.string();
    q.format = pipeline::image_format::raw;
    q.force = true;
    q.angles = 2;
    q.geometry.resolution = {24, 20};
    q.geometry.size_mm = {200.0, 160.0};
    q.prefix = scratch("labels-auto-").string();
    const rt::drr_summary all = rt::run_drr(q);
    REQUIRE(all.labels == std::vector<std::uint32_t>{0, 3, 7});
    REQUIRE(all.files.size() == 6);
    CHECK(all.files[4] == scratch("labels-auto-0001-label3.raw").string());

    // Every pixel's channels against the oracle's voxel walk over the label map.
    const std::vector<drr_view> views = pipeline::views(q, labels.grid);
    const oracle::raw_grid raw{{labels.grid.dims[0], labels.grid.dims[1], labels.grid.dims[2]},
                               labels.grid.spacing,
                               labels.grid.origin,
                               labels.values};
    std::size_t failures = 0;
    double longest = 0.0;
    for (std::size_t k = 0; k < views.size(); ++k) {
        const std::vector<ray> rays = drr_rays(views[k]);
        std::vector<std::vector<float>> images;
        for (std::size_t c = 0; c < 3; ++c)
            images.push_back(read_raw(all.files[k * 3 + c], rays.size()));
        for (std::size_t i = 0; i < rays.size(); ++i) {
            const ray& r = rays[i];
            const oracle::ray o{{r.origin[0], r.origin[1], r.origin[2]},
                                {r.direction[0], r.direction[1], r.direction[2]},
                                r.t_min,
                                r.t_max};
            const double scale =
                std::sqrt(o.direction[0] * o.direction[0] + o.direction[1] * o.direction[1] +
                          o.direction[2] * o.direction[2]);
            std::map<float, double> exact;
            double length = 0.0;
            for (const oracle::voxel_segment& seg : oracle::voxel_walk(raw, o)) {
                const double l = (seg.t_exit - seg.t_enter) * scale;
                exact[labels.at(int(seg.voxel[0]), int(seg.voxel[1]), int(seg.voxel[2]))] += l;
                length += l;
            }
            longest = std::max(longest, exact[7.0f]);
            const float label_of_channel[3] = {0.0f, 3.0f, 7.0f};
            for (std::size_t c = 0; c < 3; ++c)
                if (std::fabs(images[c][i] - exact[label_of_channel[c]]) > 1e-5 * length + 1e-6 &&
                    ++failures <= 3) {
                    INFO("view ", k, " pixel ", i, " channel ", c);
                    CHECK(images[c][i] == doctest::Approx(exact[label_of_channel[c]]));
                }
        }
    }
    CHECK(failures == 0);
    CHECK(longest > 1.0); // the bone channel is not empty

    // Shell and the DDA write the same channels bit for bit; a subset is those channels.
    auto files_of = [&](const std::string& prefix, pipeline::structure_kind structure) {
        rt::drr_request r = q;
        r.prefix = scratch(prefix).string();
        r.structure = structure;
        return rt::run_drr(r);
    };
    const rt::drr_summary shell = files_of("labels-shell-", pipeline::structure_kind::shell);
    const rt::drr_summary dda = files_of("labels-dda-", pipeline::structure_kind::dda);
    CHECK(shell.structure == pipeline::structure_kind::shell);
    CHECK(shell.regions < dda.regions / 2);
    for (std::size_t f = 0; f < all.files.size(); ++f) {
        CHECK(read_raw(shell.files[f], 24 * 20) == read_raw(dda.files[f], 24 * 20));
        CHECK(read_raw(all.files[f], 24 * 20) == read_raw(dda.files[f], 24 * 20));
    }
    q.label_values = {7, 3};
    q.prefix = scratch("labels-some-").string();
    const rt::drr_summary some = rt::run_drr(q);
    REQUIRE(some.files.size() == 4);
    CHECK(some.files[0] == scratch("labels-some-0000-label7.raw").string());
    CHECK(read_raw(some.files[0], 24 * 20) == read_raw(all.files[2], 24 * 20));
    CHECK(read_raw(some.files[3], 24 * 20) == read_raw(all.files[4], 24 * 20));

    // What labels cannot be asked.
    q.label_values = {5};
    CHECK_THROWS_WITH(rt::run_drr(q), "label 5 is not in the label map (its labels: 0, 3, 7)");
    q.label_values.clear();
    q.tolerance = 0.01;
    CHECK_THROWS_WITH(rt::run_drr(q), "labels are traced exactly: drop --tolerance");
    q.tolerance = 0.0;
    q.exponential = true;
    CHECK_THROWS_WITH(rt::run_drr(q), doctest::Contains("--labels alone writes chord lengths"));
    q.exponential = false;
    const fs::path ct = scratch("labels-as-float.mha");
    write_volume(labels, ct);
    q.labels = ct.string();
    CHECK_THROWS_WITH(rt::run_drr(q), doctest::Contains("a label map holds integers"));
}

TEST_CASE("shellrt build --labels: a label scene's masks equal the label map's, bit for bit") {
    const volume<float> labels = tissue_labels({24, 20, 16});
    const fs::path map = scratch("scene-labels.mha");
    write_volume<std::uint8_t>(labels, map);
    rt::scene_request b;
    b.labels = map.string();
    b.label_values = {7, 0}; // a subset, out of order: label 3 counts nowhere
    b.partitioner = pipeline::partitioner_kind::bsp;
    const fs::path scene = scratch("labels.shell");
    const rt::build_summary built = rt::run_build(b, scene.string(), true);
    CHECK(built.labels == std::vector<std::uint32_t>{7, 0});
    CHECK(built.regions * 10 < labels.grid.voxel_count());
    const rt::scene_info info = rt::read_scene_info(scene.string());
    CHECK(info.holds_labels);
    CHECK(info.labels == std::vector<std::uint32_t>{7, 0});
    CHECK(info.regions == built.regions);

    rt::drr_request q;
    q.labels = map.string();
    q.label_values = {7, 0};
    q.format = pipeline::image_format::raw;
    q.force = true;
    q.angles = 3;
    q.geometry.resolution = {24, 20};
    q.geometry.size_mm = {200.0, 160.0};
    q.prefix = scratch("from-map-").string();
    q.structure = pipeline::structure_kind::dda;
    const rt::drr_summary from_map = rt::run_drr(q);
    rt::drr_request s = q;
    s.labels.clear();
    s.label_values.clear();
    s.volume = scene.string();
    for (const auto structure : {pipeline::structure_kind::automatic,
                                 pipeline::structure_kind::shell, pipeline::structure_kind::dda}) {
        CAPTURE(int(structure));
        s.structure = structure;
        s.prefix = scratch("from-scene-").string();
        const rt::drr_summary from_scene = rt::run_drr(s);
        CHECK(from_scene.labels == from_map.labels);
        REQUIRE(from_scene.files.size() == 6);
        CHECK(from_scene.files[1] == scratch("from-scene-0000-label0.raw").string());
        CHECK(from_scene.structure == (structure == pipeline::structure_kind::dda
                                           ? pipeline::structure_kind::dda
                                           : pipeline::structure_kind::shell));
        for (std::size_t f = 0; f < from_map.files.size(); ++f)
            CHECK(read_raw(from_scene.files[f], 24 * 20) == read_raw(from_map.files[f], 24 * 20));
    }
    // The Kd-rope over the scene's tree: the same lengths within the conformance suite's
    // allowance for the Kd-rope.
    s.structure = pipeline::structure_kind::kdrope;
    const rt::drr_summary kd = rt::run_drr(s);
    for (std::size_t f = 0; f < from_map.files.size(); ++f) {
        const std::vector<float> a = read_raw(kd.files[f], 24 * 20),
                                 e = read_raw(from_map.files[f], 24 * 20);
        for (std::size_t i = 0; i < a.size(); ++i)
            CHECK(std::fabs(a[i] - e[i]) <= 1e-4 * (1.0 + e[i])); // as the conformance suite
    }

    // What a label scene cannot be asked, each in one line.
    s.structure = pipeline::structure_kind::automatic;
    s.exponential = true;
    CHECK_THROWS_WITH(rt::run_drr(s), doctest::Contains("a label scene writes chord lengths"));
    s.exponential = false;
    s.label_values = {7};
    CHECK_THROWS_WITH(rt::run_drr(s), doctest::Contains("--label-values chooses labels of"));
    s.label_values.clear();
    s.tolerance = 0.01;
    CHECK_THROWS(rt::run_drr(s));
    b.volume = map.string();
    CHECK_THROWS_WITH(rt::run_build(b, scene.string(), true),
                      "build needs one input: VOLUME, or --labels LABELS");
    b.volume.clear();
    b.label_values = {5};
    CHECK_THROWS_WITH(rt::run_build(b, scratch("other.shell").string(), true),
                      doctest::Contains("label 5 is not in the label map"));
    CHECK_FALSE(fs::exists(scratch("other.shell")));
}

TEST_CASE("scene files: a label scene keeps its channels' labels, and a bad table is refused") {
    const volume<float> labels = tissue_labels({12, 10, 8});
    const std::vector<std::uint32_t> chosen{3, 7};
    const volume<float> channels = label_channels(labels, chosen);
    const hierarchical_partition hp =
        partitioners::bsp(partitioners::max_deviation(0.0)).partition_tree(channels);
    const partition<label> parts = make_partition<label>(channels, hp.boxes);
    const shell_structure<label> shell = build_shell<label>(parts);
    const fs::path path = scratch("table.shell");
    io::save_scene(path.string(), parts, hp.tree, shell, true, {}, chosen);
    CHECK(io::holds_labels(path.string()));
    const auto back = io::load_scene<label>(path.string());
    CHECK(back.labels == chosen);
    CHECK(back.parts.values == parts.values);
    CHECK_THROWS_WITH(io::load_scene<density>(path.string()),
                      doctest::Contains("scene holds another attribute type"));

    // Refused when saved: a label twice, a region beyond the channels.
    CHECK_THROWS_WITH(io::save_scene(scratch("bad.shell").string(), parts, hp.tree, shell, true, {},
                                     std::vector<std::uint32_t>{3, 3}),
                      doctest::Contains("label 3 stands for two channels"));
    CHECK_THROWS_WITH(io::save_scene(scratch("bad.shell").string(), parts, hp.tree, shell, true, {},
                                     std::vector<std::uint32_t>{3}),
                      doctest::Contains("is channel 2 of 1"));
    // Refused when read: a table whose label count is corrupt (re-checksummed), and the same
    // table naming fewer channels than the regions use.
    std::ifstream in(path, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const std::size_t count_at = 104; // after the header's sizes
    std::uint32_t count;
    std::memcpy(&count, bytes.data() + count_at, 4);
    REQUIRE(count == 2);
    auto rewrite = [&](std::string content, const char* name) {
        content.resize(content.size() - 4);
        const auto crc = std::uint32_t(crc32(0L, reinterpret_cast<const Bytef*>(content.data()),
                                             static_cast<uInt>(content.size())));
        content.append(reinterpret_cast<const char*>(&crc), 4);
        std::ofstream(scratch(name), std::ios::binary) << content;
        return scratch(name).string();
    };
    std::string huge = bytes;
    const std::uint32_t many = 0x7fffffffu;
    std::memcpy(huge.data() + count_at, &many, 4);
    CHECK_THROWS_WITH(io::load_scene<label>(rewrite(huge, "huge.shell")),
                      doctest::Contains("sizes are corrupt"));
    // One channel, its label the first of the two: the regions of channel 1 are then beyond it.
    std::string fewer = bytes.substr(0, count_at) + std::string("\x01\0\0\0", 4) +
                        bytes.substr(count_at + 4, 4) + bytes.substr(count_at + 12);
    CHECK_THROWS_WITH(io::load_scene<label>(rewrite(fewer, "fewer.shell")),
                      doctest::Contains("is channel 2 of 1"));
    // A label scene of version 3 (no table) loads, its values the labels themselves; the
    // pipeline asks for a rebuild.
    std::string v3 = bytes.substr(0, count_at) + bytes.substr(count_at + 12);
    v3[8] = 3;
    const std::string old = rewrite(v3, "v3-labels.shell");
    CHECK(io::load_scene<label>(old).labels.empty());
    CHECK_THROWS_WITH(pipeline::job(pipeline::load_label_scene(old), pipeline::request{},
                                    backend_choice(backend_kind::scalar)),
                      doctest::Contains("rebuild it"));
}

TEST_CASE("shellrt drr CT --labels: per-label DRRs sum to the DRR, other grids and scenes "
          "refused") {
    // The phantom in HU (int16) and its labels 0, 3, 7 (uint8), on one grid.
    const volume<float> ct = thorax_phantom({24, 20, 16}, {1.953, 1.953, 2.5});
    const volume<float> labels = tissue_labels({24, 20, 16});
    const fs::path ct_path = scratch("per-label-ct.mha"), labels_path = scratch("per-label.mha");
    write_volume<std::int16_t>(ct, ct_path);
    write_volume<std::uint8_t>(labels, labels_path);
    rt::drr_request q;
    q.volume = ct_path.string();
    q.format = pipeline::image_format::raw;
    q.force = true;
    q.angles = 2;
    q.geometry.resolution = {24, 20};
    q.geometry.size_mm = {200.0, 160.0};
    q.prefix = scratch("per-label-drr-").string();
    const rt::drr_summary whole = rt::run_drr(q);
    q.labels = labels_path.string();
    q.prefix = scratch("per-label-").string();
    const rt::drr_summary per_label = rt::run_drr(q);
    REQUIRE(per_label.labels == std::vector<std::uint32_t>{0, 3, 7});
    REQUIRE(per_label.files.size() == 6);
    CHECK(per_label.files[5] == scratch("per-label-0001-label7.raw").string());
    CHECK(per_label.note.find("line integral through its label's voxels") != std::string::npos);
    CHECK(per_label.note.find("HU") != std::string::npos); // the CT's conversion is stated
    std::size_t failures = 0;
    double bone = 0.0;
    for (std::size_t k = 0; k < 2; ++k) {
        const std::vector<float> image = read_raw(whole.files[k], 24 * 20);
        std::vector<std::vector<float>> channels;
        for (std::size_t c = 0; c < 3; ++c)
            channels.push_back(read_raw(per_label.files[k * 3 + c], 24 * 20));
        for (std::size_t i = 0; i < image.size(); ++i) {
            const double sum = double(channels[0][i]) + channels[1][i] + channels[2][i];
            bone = std::max(bone, double(channels[2][i]));
            if (std::fabs(sum - image[i]) > 2e-5 * std::fabs(image[i]) + 1e-5 && ++failures <= 3)
                CHECK(sum == doctest::Approx(image[i]));
        }
    }
    CHECK(failures == 0);
    CHECK(bone > 0.1);
    // -e is transmission per label; -G writes the CT's geometry.
    q.exponential = true;
    q.prefix = scratch("per-label-e-").string();
    const rt::drr_summary transmission = rt::run_drr(q);
    CHECK(read_raw(transmission.files[1], 24 * 20)[240] ==
          doctest::Approx(std::exp(-read_raw(per_label.files[1], 24 * 20)[240])));
    q.exponential = false;

    // A label map on another grid, and a saved scene for the CT.
    volume<float> moved = labels;
    moved.grid.origin[0] += 1.0;
    const fs::path moved_path = scratch("per-label-moved.mha");
    write_volume<std::uint8_t>(moved, moved_path);
    q.labels = moved_path.string();
    CHECK_THROWS_WITH(rt::run_drr(q), doctest::Contains("the label map's grid (24x20x16 voxels"));
    q.labels = labels_path.string();
    rt::scene_request build;
    build.volume = ct_path.string();
    const fs::path scene = scratch("per-label.scene");
    rt::run_build(build, scene.string(), true);
    q.volume = scene.string();
    CHECK_THROWS_WITH(rt::run_drr(q), doctest::Contains("per-label DRRs need the CT itself"));
}

TEST_CASE("shellrt backproject: trace's adjoint, read back through ITK, and bad input refused") {
    const volume<float> v = thorax_phantom({17, 13, 11}, {1.3, 1.1, 2.0});
    const fs::path path = scratch("backproject-volume.mha");
    write_volume(v, path);
    const std::vector<ray> rays = testing_rays(v.grid);
    {
        std::ofstream bin(scratch("backproject-rays.bin"), std::ios::binary);
        for (const ray& r : rays) {
            const float record[8] = {r.origin[0],    r.origin[1],    r.origin[2], r.direction[0],
                                     r.direction[1], r.direction[2], r.t_min,     r.t_max};
            bin.write(reinterpret_cast<const char*>(record), sizeof record);
        }
    }
    // The weights: trace's own integrals of the volume, as its CSV, so <A x, A x> = <x, Aᵀ A x>.
    rt::trace_request t;
    t.volume = path.string();
    t.hu_conversion = pipeline::hu_conversion::none;
    t.structure = pipeline::structure_kind::dda;
    t.backend = backend_kind::scalar;
    t.rays = scratch("backproject-rays.bin").string();
    t.output = scratch("backproject-integrals.raw").string();
    t.force = true;
    rt::run_trace(t);
    const std::vector<float> ax = read_raw(t.output, rays.size());
    t.output = scratch("backproject-weights.csv").string();
    rt::run_trace(t);

    rt::backproject_request q;
    q.volume = path.string();
    q.rays = t.rays;
    q.weights = t.output;
    q.output = scratch("backprojected.mha").string();
    q.force = true;
    const rt::backproject_summary s = rt::run_backproject(q);
    CHECK(s.rays == rays.size());
    const volume<float> out = io::read_volume(q.output).voxels;
    CHECK(out.grid.dims == v.grid.dims);
    CHECK(out.grid.spacing == v.grid.spacing);
    CHECK(out.grid.origin == v.grid.origin);
    double left = 0.0, right = 0.0, terms = 0.0;
    for (float x : ax) {
        left += double(x) * x;
        terms += double(x) * x;
    }
    for (std::size_t k = 0; k < out.values.size(); ++k)
        right += double(v.values[k]) * out.values[k];
    CHECK(terms > 1e3);
    CHECK(std::fabs(left - right) <= 1e-6 * terms);
    // Equal, voxel for voxel, to the library's back projection of the same weights.
    std::vector<double> weights(ax.begin(), ax.end());
    const std::vector<double> expected = scalar::back_project(
        build_dda(v), std::span<const ray>(rays), std::span<const double>(weights));
    for (std::size_t k = 0; k < expected.size(); ++k)
        CHECK(out.values[k] == doctest::Approx(expected[k]).epsilon(1e-6).scale(1.0));

    // Refusals, one line each, the output untouched.
    std::ofstream(scratch("backproject-short.csv")) << "weight\n1\n2\n";
    q.weights = scratch("backproject-short.csv").string();
    CHECK_THROWS_WITH(rt::run_backproject(q), doctest::Contains("2 weights for the 200 rays"));
    std::ofstream(scratch("backproject-bad.csv")) << "weight\n1\nx\n";
    q.weights = scratch("backproject-bad.csv").string();
    CHECK_THROWS_WITH(rt::run_backproject(q), doctest::Contains("row 3 is not a number"));
    std::ofstream(scratch("backproject-trailing.csv")) << "weight\n1\n2x\n";
    q.weights = scratch("backproject-trailing.csv").string();
    CHECK_THROWS_WITH(rt::run_backproject(q), doctest::Contains("row 3 is not a number"));
    q.weights = t.output;
    q.force = false;
    CHECK_THROWS_AS(rt::run_backproject(q), io::output_error);
    q.output = scratch("backprojected.nii").string();
    CHECK_THROWS_WITH(rt::run_backproject(q), doctest::Contains("MetaImage"));
    CHECK(io::read_volume(scratch("backprojected.mha").string()).voxels.values == out.values);
}

TEST_CASE("shellrt: progress on a terminal, a count line once a run passes a second") {
    char* text = nullptr;
    std::size_t size = 0;
    std::FILE* out = open_memstream(&text, &size);
    REQUIRE(out);
    using clock = rt::progress_line::clock;
    clock::time_point now{};
    {
        rt::progress_line line(out, [&] { return now; });
        const pipeline::progress_report report = line.report();
        pipeline::report_phase(report, "reading ct.mha");
        pipeline::report_count(report, 0, 4);
        now += std::chrono::milliseconds(500);
        pipeline::report_count(report, 1, 4); // under a second: quiet
        now += std::chrono::milliseconds(1500);
        pipeline::report_count(report, 2, 4); // 2 views in 2 s
        pipeline::report_phase(report, "a phase ends the count's line");
        now += std::chrono::seconds(2);
        pipeline::report_count(report, 4, 4);
    }
    std::fclose(out);
    const std::string printed(text, size);
    std::free(text);
    CHECK(printed == "shellrt: reading ct.mha\n"
                     "\rshellrt: view 2/4, 1 views/s, 2 s left\x1b[K\n"
                     "shellrt: a phase ends the count's line\n"
                     "\rshellrt: view 4/4, 1 views/s, 0 s left\x1b[K\n");
}
