// shellrt: the command line of the Shell library for CT volumes and voxelised meshes.
//
//   shellrt info VOLUME [--json]
//   shellrt build VOLUME -o SCENE.shell [--partitioner ...] [--threshold T | --max-deviation E]
//                 [--layout paper|faces|compressed] [--max-memory SIZE] [--device D]
//   shellrt drr VOLUME|SCENE.shell -O PREFIX [geometry] [--structure ...] [--backend ...]
//   shellrt trace VOLUME|SCENE.shell --rays FILE -o OUT [--query integrals|regions]
//   shellrt bench VOLUME [--threshold HU ...] [--max-deviation HU ...] [--rays N ...] [--json]
//   shellrt render MESH -o IMAGE.png [camera] [--resolution N] [--structure ...] [--backend ...]
//
// Every failure is one line on stderr and exit status 1, or 2 for a malformed command line.
#include "drr_command.hpp"
#include "render_command.hpp"
#include "trace_command.hpp"

#include "shell/bench/evaluation.hpp"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <unistd.h>

#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <iostream>
#include <limits>
#include <sstream>
#include <string>

namespace {

/// `text` as a whole number in decimal from lo to hi, rewritten without leading zeros; or what
/// is wrong with it ("is out of range (LO to HI)").
template <class T>
std::string whole_number(std::string& text, T lo, T hi) {
    const std::size_t sign = !text.empty() && text[0] == '-' ? 1 : 0;
    if (text.size() == sign || text.find_first_not_of("0123456789", sign) != std::string::npos)
        return text + " is not a whole number";
    T value{};
    const char* end = text.data() + text.size();
    const auto [stop, error] = std::from_chars(text.data(), end, value);
    if (error != std::errc{} || stop != end || value < lo || value > hi)
        return text + " is out of range (" + std::to_string(lo) + " to " + std::to_string(hi) + ")";
    text = std::to_string(value);
    return {};
}

/// A whole number from lo to hi, checked and rewritten before CLI11 converts it: CLI11 reads
/// "010" as octal, turns "-1" into the largest value of an unsigned option, and saturates a
/// number past 64 bits. A transform, so that it runs before any other check of the option.
template <class T>
CLI::Validator whole(T lo = std::numeric_limits<T>::min(), T hi = std::numeric_limits<T>::max()) {
    return CLI::Validator([lo, hi](std::string& text) { return whole_number(text, lo, hi); }, "");
}

/// --max-memory's number before its unit (512M), checked and rewritten as whole() does it, for
/// the same reasons.
CLI::Validator byte_count() {
    return CLI::Validator(
        [](std::string& text) -> std::string {
            const std::size_t unit = std::min(text.find_first_not_of("-0123456789"), text.size());
            std::string number = text.substr(0, unit);
            if (number.empty()) return text + " is not a byte count (bytes, or 512M, 4G)";
            const std::string problem =
                whole_number<std::uint64_t>(number, 0, std::numeric_limits<std::uint64_t>::max());
            if (!problem.empty()) return text + problem.substr(number.size());
            text = number + text.substr(unit);
            return {};
        },
        "");
}

/// --layout and --max-memory, the same on build, drr and trace.
void add_memory_options(CLI::App* command, shell::rt::scene_request& q) {
    command
        ->add_option("--layout", q.layout,
                     "Shell unit layout: paper (faces, edges, corners), faces (faces only), "
                     "compressed (a face with one region beyond it in one unit) or narrow "
                     "(compressed, in 4-byte words naming a table of regions); a scene keeps "
                     "its own (default paper)")
        ->check(CLI::IsMember({"paper", "faces", "compressed", "narrow"}));
    command
        ->add_option("--max-memory", q.max_memory,
                     "refuse, before building, a structure larger than this, and before "
                     "reading, a request whose images and rays would take more (bytes, or with "
                     "a unit: 512M, 4G; K/M/G are powers of 1024)")
        ->transform(CLI::AsSizeValue(false))
        ->transform(byte_count()); // transforms run last added first: this one before the units
}

/// N numbers from one argument ("512 512", "0 0 1"; commas also separate), as plastimatch takes
/// them.
template <std::size_t N>
std::array<double, N> numbers(const std::string& option, const std::string& text) {
    std::string spaced = text;
    for (char& c : spaced)
        if (c == ',') c = ' ';
    std::istringstream in(spaced);
    std::array<double, N> out{};
    for (std::size_t i = 0; i < N; ++i)
        if (!(in >> out[i]))
            throw std::invalid_argument(option + " needs " + std::to_string(N) +
                                        " numbers, not \"" + text + "\"");
    std::string rest;
    if (in >> rest)
        throw std::invalid_argument(option + " needs " + std::to_string(N) + " numbers, not \"" +
                                    text + "\"");
    return out;
}

/// Two pixel counts from one argument ("512 512"), each whole and within an int: a larger count
/// would wrap into a small or negative one.
std::array<int, 2> pixel_counts(const std::string& option, const std::string& text) {
    const auto wh = numbers<2>(option, text);
    std::array<int, 2> out{};
    for (std::size_t i = 0; i < 2; ++i) {
        if (wh[i] != std::floor(wh[i]))
            throw std::invalid_argument(option + " needs whole pixel counts, not \"" + text + "\"");
        if (!(wh[i] >= 1 && wh[i] <= std::numeric_limits<int>::max())) {
            char value[32];
            std::snprintf(value, sizeof value, "%.17g", wh[i]);
            throw std::invalid_argument(option + ": " + value + " is out of range (1 to " +
                                        std::to_string(std::numeric_limits<int>::max()) +
                                        " pixels)");
        }
        out[i] = int(wh[i]);
    }
    return out;
}

/// "1 view", "16 views".
std::string plural(std::size_t n, const char* noun) {
    return std::to_string(n) + " " + noun + (n == 1 ? "" : "s");
}

/// --tolerance-check and --seed, for drr and trace.
void add_tolerance_check(CLI::App& app, shell::rt::scene_request& q) {
    app.add_option_function<std::string>(
           "--tolerance-check",
           [&q](const std::string& check) {
               q.check = check == "sampled" ? shell::planner::tolerance_check::sampled
                                            : shell::planner::tolerance_check::certified;
           },
           "certified: every body pixel within the tolerance by construction (a certified "
           "bound per pixel, exact retrace where it does not prove it); sampled: checked on "
           "random exact rays, a statistical claim")
        ->check(CLI::IsMember({"certified", "sampled"}))
        ->default_str("certified");
    app.add_option("--seed", q.seed, "of the random exact rays a lossy result is measured on")
        ->capture_default_str();
}

/// The planner's choice and what a lossy result proved and measured, as drr and trace print them.
void print_accuracy(const shell::rt::accuracy_report& a, const std::string& note, bool explain) {
    if (!note.empty()) std::printf("note: %s\n", note.c_str());
    if (!a.plan.empty()) std::printf("planner: %s\n", a.plan.c_str());
    if (explain)
        for (const std::string& line : a.explain) std::printf("  %s\n", line.c_str());
    if (!a.partition.empty() && a.structure != "dda")
        std::printf("partition: %s\n", a.partition.c_str());
    const shell::planner::certification& c = a.certificate;
    if (a.bounded && a.tolerance > 0.0)
        std::printf("tolerance %g%%: certified on every body pixel (largest certified bound of a "
                    "pixel kept %.3g%%); %zu of %zu possible body pixels (%.2g%%) retraced "
                    "exactly, %.2f s\n",
                    100.0 * a.tolerance, 100.0 * c.worst_bound, c.retraced, c.candidates,
                    c.candidates ? 100.0 * double(c.retraced) / double(c.candidates) : 0.0,
                    c.retrace_s);
    if (a.max_deviation > 0.0 && a.tolerance == 0.0)
        std::printf("lossy partition, no tolerance: every voxel within %.3g of its region's value, "
                    "so a ray is off by at most that times its chord through the volume\n",
                    a.max_deviation);
    if (!a.measured) return;
    std::printf("measured on %zu random body rays (seed %llu, apart from the calibration's): worst "
                "%.3g%%, mean %.3g%% off the exact DDA\n",
                a.error.body_rays, static_cast<unsigned long long>(a.seed), 100.0 * a.error.worst,
                100.0 * a.error.mean());
    if (a.tolerance > 0.0 && !a.bounded)
        std::printf("tolerance %g%%, sampled check: %s\n", 100.0 * a.tolerance,
                    shell::planner::sampled_claim(a.error, a.tolerance).c_str());
}

void accuracy_json(nlohmann::json& out, const shell::rt::accuracy_report& a,
                   const std::string& note) {
    out["tolerance"] = a.tolerance;
    out["plan"] = a.plan;
    out["explain"] = a.explain;
    out["partition"] = a.partition;
    out["note"] = note;
    out["tolerance_check"] = shell::planner::name(a.check);
    if (a.measured)
        out["sample_error"] = {{"worst", a.error.worst},
                               {"mean", a.error.mean()},
                               {"body_rays", a.error.body_rays},
                               {"rays", a.error.rays},
                               {"seed", a.seed}};
    else
        out["sample_error"] = nullptr;
    out["max_deviation"] = a.max_deviation;
    if (a.bounded)
        out["certificate"] = {{"worst_bound", a.certificate.worst_bound},
                              {"candidates", a.certificate.candidates},
                              {"retraced", a.certificate.retraced},
                              {"retrace_s", a.certificate.retrace_s}};
    else
        out["certificate"] = nullptr;
}

nlohmann::json info_json(const shell::io::volume_info& i) {
    return {{"format", i.format},    {"voxel_type", i.voxel_type},
            {"dims", i.dims},        {"spacing_mm", i.spacing},
            {"origin_mm", i.origin}, {"flipped_axes", i.flipped},
            {"min", i.min},          {"max", i.max},
            {"slices", i.slices}};
}

} // namespace

int main(int argc, char** argv) {
    CLI::App app{
        "shellrt: radiological paths and DRRs through CT volumes with the Shell structure"};
    app.require_subcommand(1);
    app.set_version_flag("--version", "shellrt " SHELLRT_VERSION);
    bool json = false;

    std::string info_path;
    CLI::App* info = app.add_subcommand(
        "info", "dims, spacing, origin, orientation, value range; a scene's regions and layout");
    info->add_option("INPUT", info_path,
                     "a .mha/.mhd, .nrrd, .nii[.gz], .inr[.gz], DICOM folder, or saved scene")
        ->required();
    info->add_flag("--json", json, "print JSON");

    shell::rt::scene_request b;
    std::string scene_path;
    bool build_force = false;
    std::optional<double> build_threshold, build_max_deviation;
    CLI::App* build =
        app.add_subcommand("build", "partition a volume, build its Shell, save the scene");
    build->add_option("VOLUME", b.volume, "the CT")->required();
    build->add_option("-o,--output", scene_path, "the scene file to write")->required();
    build->add_flag("--force", build_force, "overwrite an existing scene file");
    build->add_option("--partitioner", b.partitioner, "octree, kdtree, bsp or voxels")
        ->capture_default_str();
    auto* bt =
        build->add_option("--threshold", build_threshold, "std-dev split criterion, input units");
    build
        ->add_option("--max-deviation", build_max_deviation,
                     "bound on |voxel - region value|, input units (default 0: lossless)")
        ->excludes(bt);
    build->add_option("--hu-conversion", b.hu_conversion, "none or linear (HU to mu first)")
        ->capture_default_str();
    build->add_option("--mu-water", b.mu_water, "per mm, for --hu-conversion linear")
        ->capture_default_str();
    add_memory_options(build, b);
    build->add_option("--device", b.device,
                      "refuse a structure this OpenCL device (index or name) cannot hold");
    build->add_flag("--json", json, "print a JSON summary");

    shell::rt::trace_request tr;
    // Traces run on the simd backend unless asked otherwise, as DRRs do: its path integrals walk
    // as packets (the DDA ~11x the scalar backend's); region lists walk ray by ray there, as fast
    // as on the scalar backend. Renders stay on the scalar one, whose first hits are as fast.
    tr.backend = "simd";
    std::optional<double> trace_threshold, trace_max_deviation;
    CLI::App* trace = app.add_subcommand("trace", "your rays to path integrals or region lists");
    trace->add_option("INPUT", tr.volume, "a scene saved by shellrt build, or a CT")->required();
    trace
        ->add_option("--rays", tr.rays,
                     "ray file: .csv (ox,oy,oz,dx,dy,dz[,t_min,t_max]) or "
                     "float32 records of those 8 values")
        ->required();
    trace
        ->add_option("-o,--output", tr.output,
                     "integrals: .csv, or float32 (.raw, .f32, .bin); regions: CSV")
        ->required();
    trace->add_option("--query", tr.query, "integrals or regions")->capture_default_str();
    trace
        ->add_option("--structure", tr.structure,
                     "auto (the planner's choice), shell or dda (region lists: voxels)")
        ->capture_default_str();
    trace
        ->add_option("--tolerance", tr.tolerance,
                     "for a CT: relative error every body ray may have")
        ->capture_default_str();
    add_tolerance_check(*trace, tr);
    bool trace_explain = false;
    trace->add_flag("--explain", trace_explain, "print the planner's estimates");
    trace->add_option("--backend", tr.backend, "scalar, simd or opencl")->capture_default_str();
    trace->add_option("--device", tr.device, "OpenCL device: index or name");
    trace->add_flag("--force", tr.force, "overwrite an existing output");
    auto* tp = trace
                   ->add_option("--partitioner", tr.partitioner,
                                "for a CT: octree, kdtree, bsp "
                                "or voxels")
                   ->capture_default_str();
    auto* tt = trace->add_option("--threshold", trace_threshold, "for a CT: std-dev criterion");
    auto* tm =
        trace->add_option("--max-deviation", trace_max_deviation, "for a CT: max-deviation bound")
            ->excludes(tt);
    trace->add_option("--hu-conversion", tr.hu_conversion, "for a CT: auto, none or linear")
        ->capture_default_str();
    add_memory_options(trace, tr);
    trace->add_flag("--json", json, "print a JSON summary");

    shell::bench::options bo;
    std::string bench_partitioner = "octree", bench_csv;
    std::vector<double> bench_thresholds, bench_bounds;
    CLI::App* bench = app.add_subcommand(
        "bench", "Shell vs Kd-rope vs 3D-DDA on an OpenCL device (docs/benchmarks.md)");
    bench->add_option("VOLUME", bo.volume, "the CT, in HU")->required();
    bench->add_option("--partitioner", bench_partitioner, "octree or bsp")->capture_default_str();
    bench->add_option("--threshold", bench_thresholds, "std-dev criteria, HU (repeatable)");
    bench->add_option("--max-deviation", bench_bounds, "max-deviation criteria, HU (repeatable)");
    std::vector<double> bench_tolerances;
    bench->add_option("--tolerance", bench_tolerances,
                      "tolerances on the DRR views' body rays, calibrated (repeatable)");
    bench
        ->add_option("--layout", bo.layouts, "Shell unit layouts: paper, faces, compressed, narrow")
        ->check(CLI::IsMember({"paper", "faces", "compressed", "narrow"}))
        ->capture_default_str();
    bench->add_option("--rays", bo.rays, "ray counts of the paper's sets (repeatable)")
        ->transform(whole<std::size_t>(1));
    bench->add_option("--drr-size", bo.drr_size, "DRR pixels per side")
        ->transform(whole<int>(1))
        ->capture_default_str();
    bench->add_option("--views", bo.views, "DRR views")
        ->transform(whole<int>(1))
        ->capture_default_str();
    bench->add_option("--repeat", bo.repeat, "timed runs per case (median)")
        ->transform(whole<int>(1))
        ->capture_default_str();
    bench->add_option("--sample", bo.sample, "rays per case checked against the scalar backend")
        ->transform(whole<std::size_t>(1))
        ->capture_default_str();
    bench->add_option("--device", bo.device, "OpenCL device: index or name");
    bench->add_option("--work-group", bo.work_group, "work-group size (0: the driver's choice)")
        ->transform(whole<std::size_t>());
    bench->add_option("--csv", bench_csv, "also write every row as CSV");
    bench->add_flag("--json", json, "print every row as JSON instead of tables");

    shell::rt::drr_request q;
    // DRRs trace on the simd backend unless asked otherwise: its exact DDA is ~8x the scalar
    // one's (docs/benchmarks.md); the scalar backend stays the double-precision reference.
    q.backend = "simd";
    std::string resolution = "512 512", size = "400 400", center, isocenter, normal = "0 -1 0",
                vup = "0 0 1", source, detector, u_step, v_step;
    std::optional<double> threshold, max_deviation;
    CLI::App* drr = app.add_subcommand("drr", "cone-beam DRRs, one image per view");
    drr->add_option("INPUT", q.volume, "the CT, or a scene saved by shellrt build")->required();
    drr->add_option("-O,--output-prefix", q.prefix,
                    "outputs are PREFIX0000.EXT, PREFIX0001.EXT, ...")
        ->required();
    drr->add_option("-t,--format", q.format, "raw (float32, row 0 first), mha, or png (windowed)")
        ->capture_default_str();
    drr->add_flag("--force", q.force, "overwrite existing outputs");
    drr->add_option("--sad", q.geometry.sad, "source to isocenter, mm")->capture_default_str();
    drr->add_option("--sid", q.geometry.sid, "source to detector, mm")->capture_default_str();
    drr->add_option("-n,--normal", normal, "isocenter -> source direction \"x y z\"")
        ->capture_default_str();
    drr->add_option("--vup", vup, "detector up \"x y z\"")->capture_default_str();
    drr->add_option("-r,--resolution", resolution, "detector pixels \"W H\"")
        ->capture_default_str();
    drr->add_option("-z,--size", size, "detector size \"Wmm Hmm\"")->capture_default_str();
    drr->add_option("-c,--center", center, "image centre in pixels \"c r\" (default: the middle)");
    drr->add_option("-o,--isocenter", isocenter,
                    "isocenter \"x y z\" mm (default: the volume's centre)");
    drr->add_option("-a,--angles", q.angles, "number of views, rotating the normal about vup")
        ->transform(whole<int>(1))
        ->capture_default_str();
    drr->add_option("--start-angle", q.start_angle, "first view's angle, degrees")
        ->capture_default_str();
    drr->add_option("-N,--angle-step", q.angle_step,
                    "degrees between views (default 360 / angles)");
    drr->add_option("--source", source, "explicit view: source \"x y z\" mm");
    drr->add_option("--detector-center", detector, "explicit view: detector centre \"x y z\" mm");
    drr->add_option("--u-step", u_step, "explicit view: world step to the next pixel in a row");
    drr->add_option("--v-step", v_step, "explicit view: world step to the next row");
    drr->add_option("--hu-conversion", q.hu_conversion,
                    "auto: linear for a volume in HU (signed, minimum about -1000), else none; "
                    "none: pixels are the line integral in value x mm; linear: HU to "
                    "mu = mu_water (1 + HU/1000) >= 0")
        ->capture_default_str();
    drr->add_option("--mu-water", q.mu_water, "per mm, for --hu-conversion linear")
        ->capture_default_str();
    drr->add_flag("-e,--exponential", q.exponential, "write exp(-integral) instead");
    std::vector<std::string> window;
    drr->add_option("--window", window,
                    "PNG: the line integrals spread over the grey levels, \"LO HI\" (-e too: "
                    "its PNG is linear in log transmission, as film; default: the 1st to 99th "
                    "percentile of the view's body pixels)")
        ->expected(1, 2);
    drr->add_option("--tolerance", q.tolerance,
                    "relative error every body ray (exact integral >= a tenth of the view's "
                    "largest) may have (default 0: exact)")
        ->capture_default_str();
    add_tolerance_check(*drr, q);
    auto* drr_partitioner =
        drr->add_option("--partitioner", q.partitioner, "octree, kdtree, bsp or voxels")
            ->capture_default_str();
    auto* t = drr->add_option("--threshold", threshold, "std-dev split criterion, input units");
    auto* drr_bound =
        drr->add_option("--max-deviation", max_deviation,
                        "bound on |voxel - region value|, input units (default 0: lossless)")
            ->excludes(t);
    drr->add_option("--structure", q.structure,
                    "auto (the fastest that keeps the tolerance, by the planner), shell, kdrope "
                    "or dda")
        ->capture_default_str();
    bool explain = false;
    drr->add_flag("--explain", explain, "print the planner's estimates");
    drr->add_option("--backend", q.backend, "scalar, simd or opencl")->capture_default_str();
    drr->add_option("--device", q.device,
                    "OpenCL device(s): index or name, a comma-separated list, all, or all:TEXT "
                    "(every device whose name holds TEXT); default $SHELL_OPENCL_DEVICES, "
                    "$SHELL_OPENCL_DEVICE, else the first GPU");
    add_memory_options(drr, q);
    drr->add_flag("--json", json, "print a JSON summary");

    shell::rt::render_request rq;
    std::string render_size = "1024 1024", render_eye, render_look_at, render_from = "0.3 0.2 1",
                render_up = "0 1 0", render_light = "0.5 1 0.8";
    CLI::App* render = app.add_subcommand(
        "render", "a shaded image of a mesh: primary and shadow rays through its object lists");
    render->add_option("MESH", rq.mesh, "an .off, .obj, .ply or .stl mesh")->required();
    render->add_option("-o,--output", rq.output, "the PNG to write")->required();
    render->add_flag("--force", rq.force, "overwrite an existing image");
    render->add_option("--size", render_size, "image pixels \"W H\"")->capture_default_str();
    // The range of --resolution is run_render's to state; this keeps a value from wrapping.
    render->add_option("--resolution", rq.resolution, "voxels along the mesh's longest side")
        ->transform(whole<int>())
        ->capture_default_str();
    render->add_option("--eye", render_eye, "camera position \"x y z\" (default: framing)");
    render->add_option("--look-at", render_look_at, "point looked at (default: mesh centre)");
    render->add_option("--from", render_from, "without --eye: direction to the camera")
        ->capture_default_str();
    render->add_option("--up", render_up, "image up direction")->capture_default_str();
    render->add_option("--fov", rq.fov, "vertical field of view, degrees")->capture_default_str();
    render->add_option("--light", render_light, "direction towards the light")
        ->capture_default_str();
    render->add_option("--structure", rq.structure, "shell or kdrope")->capture_default_str();
    render->add_option("--backend", rq.backend, "scalar, simd or opencl")->capture_default_str();
    render->add_option("--device", rq.device,
                       "OpenCL device(s): index or name, a comma-separated list, all, or "
                       "all:TEXT");
    render->add_flag("--json", json, "print a JSON summary");

    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        if (e.get_exit_code() == 0) return app.exit(e); // --help is not an error
        std::fprintf(stderr, "shellrt: %s (shellrt --help lists the options)\n", e.what());
        return 2;
    }
    // Long work says what it is doing on a terminal, and nothing when stderr is not one.
    const bool terminal = isatty(STDERR_FILENO);
    const shell::rt::progress_report progress = [terminal](const std::string& phase) {
        if (terminal) std::fprintf(stderr, "shellrt: %s\n", phase.c_str());
    };
    try {
        if (*info) {
            shell::rt::detail::require_input(info_path);
            if (shell::rt::detail::is_scene(info_path)) {
                const shell::rt::scene_info i = shell::rt::read_scene_info(info_path);
                if (json)
                    std::cout << nlohmann::json{{"format", "shell scene"},
                                                {"dims", i.grid.dims},
                                                {"spacing_mm", i.grid.spacing},
                                                {"origin_mm", i.grid.origin},
                                                {"layout", i.layout},
                                                {"regions", i.regions},
                                                {"voxels_per_region", i.voxels_per_region},
                                                {"structure_bytes", i.structure_bytes},
                                                {"min", i.min},
                                                {"max", i.max}}
                                     .dump(2)
                              << "\n";
                else
                    std::printf("%s: shell scene, %d x %d x %d voxels, spacing %g x %g x %g mm, "
                                "origin (%g, %g, %g) mm, %s (%.2f voxels/region), "
                                "%s-layout Shell %.1f MB, region values [%g, %g]\n",
                                info_path.c_str(), i.grid.dims[0], i.grid.dims[1], i.grid.dims[2],
                                i.grid.spacing[0], i.grid.spacing[1], i.grid.spacing[2],
                                i.grid.origin[0], i.grid.origin[1], i.grid.origin[2],
                                plural(i.regions, "region").c_str(), i.voxels_per_region,
                                i.layout.c_str(), i.structure_bytes / 1e6, double(i.min),
                                double(i.max));
                return 0;
            }
            const shell::io::volume_info i = shell::io::read_volume(info_path).info;
            if (json) {
                std::cout << info_json(i).dump(2) << "\n";
            } else {
                std::printf("%s: %s, %s, %d x %d x %d voxels, spacing %g x %g x %g mm, origin "
                            "(%g, %g, %g) mm, values [%g, %g]%s\n",
                            info_path.c_str(), i.format.c_str(), i.voxel_type.c_str(), i.dims[0],
                            i.dims[1], i.dims[2], i.spacing[0], i.spacing[1], i.spacing[2],
                            i.origin[0], i.origin[1], i.origin[2], double(i.min), double(i.max),
                            i.flipped[0] || i.flipped[1] || i.flipped[2]
                                ? ", stored with flipped axes (undone)"
                                : "");
            }
            return 0;
        }
        if (*build) {
            b.bounded = !build_threshold.has_value();
            b.criterion = build_threshold ? *build_threshold : build_max_deviation.value_or(0.0);
            const shell::rt::build_summary s =
                shell::rt::run_build(b, scene_path, build_force, progress);
            if (json)
                std::cout << nlohmann::json{{"scene", scene_path},
                                            {"layout", s.layout},
                                            {"regions", s.regions},
                                            {"voxels_per_region", s.voxels_per_region},
                                            {"structure_bytes", s.structure_bytes},
                                            {"volume_bytes", s.volume_bytes},
                                            {"build_s", s.build_s}}
                                 .dump(2)
                          << "\n";
            else
                std::printf("%s: %zu regions, %.2f voxels/region, %s-layout Shell %.1f MB = %.1fx "
                            "the volume's %.1f MB, built in %.2f s\n",
                            scene_path.c_str(), s.regions, s.voxels_per_region, s.layout.c_str(),
                            s.structure_bytes / 1e6, double(s.structure_bytes) / s.volume_bytes,
                            s.volume_bytes / 1e6, s.build_s);
            return 0;
        }
        if (*bench) {
            if (bench_partitioner != "octree" && bench_partitioner != "bsp")
                throw std::invalid_argument("--partitioner must be octree or bsp");
            for (double t : bench_thresholds) bo.criteria.push_back({bench_partitioner, false, t});
            for (double e : bench_bounds) bo.criteria.push_back({bench_partitioner, true, e});
            for (double e : bench_tolerances) bo.criteria.push_back({"tolerance", true, e});
            if (bo.criteria.empty()) bo.criteria = {{bench_partitioner, false, 60.0}};
            if (bo.rays.empty()) bo.rays = {25600, 1000000};
            shell::volume<float> ct = shell::io::read_volume(bo.volume).voxels;
            const shell::bench::evaluation e =
                shell::bench::evaluate(std::move(ct), bo.volume, bo, json ? nullptr : stdout);
            shell::bench::report(e, json ? nullptr : stdout, bench_csv);
            if (json) {
                nlohmann::json rows = nlohmann::json::array();
                for (const shell::bench::row& r : e.rows)
                    rows.push_back({{"rays_label", r.rays_label},
                                    {"rays", r.rays},
                                    {"structure", r.structure->name},
                                    {"criterion", r.structure->criterion},
                                    {"layout", r.structure->layout},
                                    {"voxels_per_region", r.structure->voxels_per_region},
                                    {"bytes", r.structure->bytes},
                                    {"regions_per_ray", r.totals.regions_per_ray()},
                                    {"bytes_per_ray", r.totals.bytes_per_ray()},
                                    {"kernel_s", r.kernel_s},
                                    {"rays_per_s", double(r.rays) / r.kernel_s},
                                    {"vs_kdrope", r.vs_kdrope},
                                    {"vs_paper", r.vs_paper},
                                    {"vs_dda", r.vs_dda},
                                    {"drr_err_max", r.drr_max},
                                    {"drr_err_mean", r.drr_mean},
                                    {"check", r.check}});
                std::cout << nlohmann::json{{"device", e.device_description}, {"rows", rows}}.dump(
                                 2)
                          << "\n";
            } else {
                std::printf("\nlargest difference from the scalar backend on the samples: %.2e\n",
                            e.worst_check());
            }
            if (e.worst_check() > 1e-3)
                throw std::runtime_error("device and scalar results disagree");
            return 0;
        }
        if (*render) {
            const auto wh = pixel_counts("--size", render_size);
            rq.width = wh[0];
            rq.height = wh[1];
            if (!render_eye.empty()) rq.eye = numbers<3>("--eye", render_eye);
            if (!render_look_at.empty()) rq.look_at = numbers<3>("--look-at", render_look_at);
            rq.from = numbers<3>("--from", render_from);
            rq.up = numbers<3>("--up", render_up);
            rq.light = numbers<3>("--light", render_light);
            const shell::rt::render_summary s = shell::rt::run_render(rq);
            const double primary = s.primary_rays / s.primary_s / 1e6;
            const double shadow = s.shadow_rays / s.shadow_s / 1e6;
            if (json)
                std::cout << nlohmann::json{{"image", rq.output},
                                            {"triangles", s.triangles},
                                            {"grid", s.grid},
                                            {"regions", s.regions},
                                            {"object_lists", s.lists},
                                            {"build_s", s.build_s},
                                            {"primary_rays", s.primary_rays},
                                            {"shadow_rays", s.shadow_rays},
                                            {"primary_mrays_per_s", primary},
                                            {"shadow_mrays_per_s", shadow},
                                            {"device", s.device}}
                                 .dump(2)
                          << "\n";
            else
                std::printf("%s: %zu triangles, grid %dx%dx%d, %zu regions, %zu object lists, "
                            "built in %.2f s; %s on %s: %.2f Mrays/s primary (%zu rays), %.2f "
                            "Mrays/s shadow (%zu rays)\n",
                            rq.output.c_str(), s.triangles, s.grid[0], s.grid[1], s.grid[2],
                            s.regions, s.lists, s.build_s, rq.structure.c_str(), s.device.c_str(),
                            primary, s.primary_rays, shadow, s.shadow_rays);
            return 0;
        }
        if (*trace) {
            tr.bounded = !trace_threshold.has_value();
            tr.criterion = trace_threshold ? *trace_threshold : trace_max_deviation.value_or(0.0);
            tr.criterion_given = tp->count() + tt->count() + tm->count() > 0;
            const shell::rt::trace_summary s = shell::rt::run_trace(tr);
            if (json) {
                nlohmann::json out{{"output", tr.output},  {"rays", s.rays},
                                   {"regions", s.regions}, {"structure", s.structure},
                                   {"read_s", s.read_s},   {"plan_s", s.plan_s},
                                   {"build_s", s.build_s}, {"trace_s", s.trace_s}};
                accuracy_json(out, s, s.note);
                std::cout << out.dump(2) << "\n";
            } else {
                std::printf("%s -> %s (%s) through %s over %zu %s; read %.2f s, plan %.2f s, "
                            "build %.2f s, trace %.3f s on %s\n",
                            plural(s.rays, "ray").c_str(), tr.output.c_str(), tr.query.c_str(),
                            s.structure.c_str(), s.regions,
                            s.structure == "dda" ? "voxels" : "regions", s.read_s, s.plan_s,
                            s.build_s, s.trace_s, tr.backend.c_str());
                print_accuracy(s, s.note, trace_explain);
            }
            return 0;
        }
        const auto r2 = pixel_counts("-r", resolution);
        q.geometry.resolution = {r2[0], r2[1]};
        if (!window.empty()) {
            // --window "LO HI" as -r takes its pair, or --window LO HI.
            const std::string both = window.size() == 1 ? window[0] : window[0] + " " + window[1];
            const auto lh = numbers<2>("--window", both);
            q.window = {lh[0], lh[1]};
        }
        const auto z2 = numbers<2>("-z", size);
        q.geometry.size_mm = {z2[0], z2[1]};
        if (!center.empty()) {
            const auto c = numbers<2>("-c", center);
            q.geometry.center_px = {c[0], c[1]};
        }
        if (!isocenter.empty()) {
            const auto o = numbers<3>("-o", isocenter);
            q.geometry.isocenter = shell::vec3{o[0], o[1], o[2]};
        }
        const auto n = numbers<3>("-n", normal), up = numbers<3>("--vup", vup);
        q.geometry.normal = {n[0], n[1], n[2]};
        q.geometry.vup = {up[0], up[1], up[2]};
        if (!source.empty() || !detector.empty() || !u_step.empty() || !v_step.empty()) {
            if (source.empty() || detector.empty() || u_step.empty() || v_step.empty())
                throw std::invalid_argument(
                    "an explicit view needs --source, --detector-center, --u-step and --v-step");
            shell::drr_view view;
            const auto s = numbers<3>("--source", source),
                       d = numbers<3>("--detector-center", detector),
                       u = numbers<3>("--u-step", u_step), v = numbers<3>("--v-step", v_step);
            for (int a = 0; a < 3; ++a) {
                view.source[a] = s[a];
                view.center[a] = d[a];
                view.u[a] = u[a];
                view.v[a] = v[a];
            }
            view.resolution = q.geometry.resolution;
            view.center_px = q.geometry.center_px;
            q.explicit_view = view;
        }
        q.bounded = !threshold.has_value();
        q.criterion = threshold ? *threshold : max_deviation.value_or(0.0);
        q.criterion_given = drr_partitioner->count() + t->count() + drr_bound->count() > 0;

        const shell::rt::drr_summary s = shell::rt::run_drr(q, progress);
        if (json) {
            nlohmann::json out{{"files", s.files},
                               {"regions", s.regions},
                               {"voxels_per_region", s.voxels_per_region},
                               {"structure_bytes", s.structure_bytes},
                               {"bound_bytes", s.bound_bytes},
                               {"read_s", s.read_s},
                               {"plan_s", s.plan_s},
                               {"build_s", s.build_s},
                               {"trace_s", s.trace_s},
                               {"rays", s.rays},
                               {"rays_per_s", double(s.rays) / s.trace_s},
                               {"structure", s.structure},
                               {"layout", s.layout},
                               {"backend", q.backend},
                               {"device", s.device}};
            accuracy_json(out, s, s.note);
            std::cout << out.dump(2) << "\n";
        } else {
            const std::size_t views = s.files.size();
            char bound[64] = "";
            if (s.bound_bytes)
                std::snprintf(bound, sizeof bound, " + %.1f MB its bound's", s.bound_bytes / 1e6);
            std::printf("%s -> %s%s; %s%s%s over %zu %s (%.2f voxels/region, %.1f MB%s); read "
                        "%.2f s, plan %.2f s, build %.2f s, %s in %.3f s (%.3g rays/s) on %s%s\n",
                        plural(views, "view").c_str(), s.files.front().c_str(),
                        views > 1 ? (" ... " + s.files.back()).c_str() : "", s.structure.c_str(),
                        s.layout.empty() ? "" : " ", s.layout.c_str(), s.regions,
                        s.structure == "dda" ? "voxels" : "regions", s.voxels_per_region,
                        s.structure_bytes / 1e6, bound, s.read_s, s.plan_s, s.build_s,
                        plural(s.rays, "ray").c_str(), s.trace_s, double(s.rays) / s.trace_s,
                        q.backend.c_str(), s.device.empty() ? "" : (" (" + s.device + ")").c_str());
            print_accuracy(s, s.note, explain);
        }
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "shellrt: %s\n", e.what());
        return 1;
    }
}
