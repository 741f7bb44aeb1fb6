// shellrt: the command line of the Shell library for CT volumes and voxelised meshes.
//
//   shellrt info VOLUME [--json]
//   shellrt build VOLUME -o SCENE.shell [--partitioner ...] [--threshold T | --max-deviation E]
//   shellrt build --labels LABELS -o SCENE.shell [--label-values 1,2,5]
//                 [--layout paper|faces|compressed|narrow] [--max-memory SIZE] [--device D]
//   shellrt drr VOLUME|SCENE.shell -O PREFIX [geometry] [--structure ...] [--backend ...]
//   shellrt trace VOLUME|SCENE.shell --rays FILE -o OUT [--query integrals|regions]
//   shellrt backproject VOLUME --rays FILE --weights FILE -o OUT.mha
//   shellrt bench VOLUME [--threshold HU ...] [--max-deviation HU ...] [--rays N ...] [--json]
//   shellrt voxelize MESH... -o LABELS.mha [--resolution N]
//   shellrt render MESH -o IMAGE.png [camera] [--resolution N] [--structure ...] [--backend ...]
//
// Every failure is one line on stderr and exit status 1, or 2 for a malformed command line.
#include "backproject_command.hpp"
#include "drr_cli.hpp"
#include "drr_command.hpp"
#include "options.hpp"
#include "progress_line.hpp"
#include "render_command.hpp"
#include "summaries.hpp"
#include "trace_command.hpp"
#include "voxelize_command.hpp"

#include "shell/bench/evaluation.hpp"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <iostream>
#include <optional>
#include <string>

using namespace shellrt_cli;

int main(int argc, char** argv) {
    CLI::App app{
        "shellrt: radiological paths and DRRs through CT volumes with the Shell structure"};
    app.require_subcommand(1);
    app.set_version_flag("--version", "shellrt " SHELLRT_VERSION);
    bool json = false;

    std::string info_path;
    CLI::App* info = app.add_subcommand(
        "info", "dims, spacing, origin, flipped axes, value range; a scene's regions and layout");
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
    auto* build_volume = build->add_option("VOLUME", b.volume, "the CT");
    build
        ->add_option("--labels", b.labels,
                     "a label map instead of a CT: its lossless partition (BSP by default), "
                     "whose scene shellrt drr projects as masks")
        ->excludes(build_volume);
    build
        ->add_option("--label-values", b.label_values,
                     "with --labels: the labels the scene projects, e.g. 1,2,5 (default: every "
                     "label present)")
        ->delimiter(',');
    build->add_option("-o,--output", scene_path, "the scene file to write")->required();
    build->add_flag("--force", build_force, "overwrite an existing scene file");
    auto* build_partitioner =
        add_choice(build, "--partitioner", b.partitioner, "how the volume is cut into regions");
    auto* bt =
        build->add_option("--threshold", build_threshold, "std-dev split criterion, input units");
    build
        ->add_option("--max-deviation", build_max_deviation,
                     "bound on |voxel - region value|, input units (default 0: lossless)")
        ->excludes(bt);
    add_choice(build, "--hu-conversion", b.hu_conversion,
               "auto (linear for a volume in HU), none or linear (HU to mu first)");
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
    add_choice(trace, "--query", tr.query, "path integrals, or region lists");
    add_choice(trace, "--structure", tr.structure,
               "auto (the planner's choice), shell or dda (region lists: voxels)");
    trace
        ->add_option("--tolerance", tr.tolerance,
                     "for a CT: relative error every body ray may have")
        ->capture_default_str();
    add_tolerance_check(*trace, tr);
    bool trace_explain = false;
    trace->add_flag("--explain", trace_explain, "print the planner's estimates");
    add_choice(trace, "--backend", tr.backend, "where the rays are traced");
    trace->add_option("--device", tr.device, "OpenCL device: index or name");
    trace->add_flag("--force", tr.force, "overwrite an existing output");
    auto* tp =
        add_choice(trace, "--partitioner", tr.partitioner, "for a CT: how it is cut into regions");
    auto* tt = trace->add_option("--threshold", trace_threshold, "for a CT: std-dev criterion");
    auto* tm =
        trace->add_option("--max-deviation", trace_max_deviation, "for a CT: max-deviation bound")
            ->excludes(tt);
    add_choice(trace, "--hu-conversion", tr.hu_conversion, "for a CT: how its values convert");
    add_memory_options(trace, tr);
    trace->add_flag("--json", json, "print a JSON summary");

    shell::rt::backproject_request bp;
    CLI::App* backproject = app.add_subcommand(
        "backproject", "one weight per ray spread over a volume's voxels (trace's adjoint)");
    backproject->add_option("VOLUME", bp.volume, "the CT whose grid the result lies on")
        ->required();
    backproject->add_option("--rays", bp.rays, "ray file, as shellrt trace reads it")->required();
    backproject
        ->add_option("--weights", bp.weights,
                     "one per ray: .csv (the last column; trace's output serves) or float32")
        ->required();
    backproject->add_option("-o,--output", bp.output, "the volume to write (.mha)")->required();
    backproject->add_flag("--force", bp.force, "overwrite an existing output");
    backproject->add_flag("--json", json, "print a JSON summary");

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
    bench->add_option("--layout", bo.layouts, "Shell unit layouts: " + shell::layout_names())
        ->check(CLI::IsMember(layout_choices()))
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

    drr_cli drr_line;
    drr_line.add_to(app, json);

    shell::rt::voxelize_request vq;
    CLI::App* voxelize = app.add_subcommand(
        "voxelize", "closed meshes as a label map: mesh k's inside (voxel centres) label k + 1");
    voxelize->add_option("MESH", vq.meshes, "closed .off, .obj, .ply or .stl meshes")->required();
    voxelize->add_option("-o,--output", vq.output, "the label map to write (.mha)")->required();
    voxelize->add_flag("--force", vq.force, "overwrite an existing file");
    voxelize
        ->add_option("--resolution", vq.resolution,
                     "voxels along the longest side of the meshes' common box")
        ->transform(whole<int>())
        ->capture_default_str();
    voxelize->add_flag("--json", json, "print a JSON summary");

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
    add_choice(render, "--structure", rq.structure, "shell or kdrope: the walk over object lists");
    add_choice(render, "--backend", rq.backend, "where the rays are traced");
    render->add_option("--device", rq.device,
                       "OpenCL device(s): index or name, a comma-separated list, all, or "
                       "all:TEXT");
    render
        ->add_option("--max-memory", rq.max_memory,
                     "refuse, before reading the mesh, an image whose rays and hits would take "
                     "more (bytes, or with a unit: 512M, 4G)")
        ->transform(CLI::AsSizeValue(false))
        ->transform(byte_count());
    render->add_flag("--json", json, "print a JSON summary");

    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        if (e.get_exit_code() == 0) return app.exit(e); // --help is not an error
        std::fprintf(stderr, "shellrt: %s (shellrt --help lists the options)\n", e.what());
        return 2;
    }
    // Long work says what it is doing on a terminal, and nothing when stderr is not one.
    std::optional<shell::rt::progress_line> terminal;
    if (isatty(STDERR_FILENO)) terminal.emplace(stderr);
    const shell::rt::progress_report progress =
        terminal ? terminal->report() : shell::rt::progress_report{};
    try {
        if (*info) {
            shell::rt::detail::require_input(info_path);
            if (shell::rt::detail::is_scene(info_path)) {
                const shell::rt::scene_info i = shell::rt::read_scene_info(info_path);
                if (json) {
                    nlohmann::json out{{"format", "shell scene"},
                                       {"dims", i.grid.dims},
                                       {"spacing_mm", i.grid.spacing},
                                       {"origin_mm", i.grid.origin},
                                       {"layout", i.layout},
                                       {"regions", i.regions},
                                       {"voxels_per_region", i.voxels_per_region},
                                       {"structure_bytes", i.structure_bytes},
                                       {"file_bytes", i.file_bytes}};
                    if (i.holds_labels) {
                        out["labels"] = i.labels;
                    } else {
                        out["min"] = i.min;
                        out["max"] = i.max;
                        out["max_deviation"] = i.max_deviation;
                    }
                    std::cout << out.dump(2) << "\n";
                } else {
                    char values[160];
                    std::snprintf(values, sizeof values, "region values [%g, %g], %s",
                                  double(i.min), double(i.max),
                                  deviation_text(i.max_deviation).c_str());
                    std::printf(
                        "%s: shell %sscene, %d x %d x %d voxels, spacing %g x %g x %g mm, "
                        "origin (%g, %g, %g) mm, %s (%.2f voxels/region), "
                        "%s-layout Shell %.1f MB (file %.1f MB with the partition), %s\n",
                        info_path.c_str(), i.holds_labels ? "label " : "", i.grid.dims[0],
                        i.grid.dims[1], i.grid.dims[2], i.grid.spacing[0], i.grid.spacing[1],
                        i.grid.spacing[2], i.grid.origin[0], i.grid.origin[1], i.grid.origin[2],
                        plural(i.regions, "region").c_str(), i.voxels_per_region, i.layout.c_str(),
                        i.structure_bytes / 1e6, double(i.file_bytes) / 1e6,
                        i.holds_labels ? shell::rt::detail::channels_note(i.labels).c_str()
                                       : values);
                }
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
            // A label map's lossless BSP has the fewest regions of the partitioners.
            if (!b.labels.empty() && build_partitioner->count() == 0)
                b.partitioner = shell::pipeline::partitioner_kind::bsp;
            const shell::rt::build_summary s =
                shell::rt::run_build(b, scene_path, build_force, progress);
            const bool labelled = !s.labels.empty();
            if (json) {
                nlohmann::json out{{"scene", scene_path},
                                   {"layout", s.layout},
                                   {"regions", s.regions},
                                   {"voxels_per_region", s.voxels_per_region},
                                   {"structure_bytes", s.structure_bytes},
                                   {"volume_bytes", s.volume_bytes},
                                   {"file_bytes", s.file_bytes},
                                   {"max_deviation", s.max_deviation},
                                   {"build_s", s.build_s}};
                if (labelled) out["labels"] = s.labels;
                std::cout << out.dump(2) << "\n";
            } else {
                std::printf("%s: %zu regions, %.2f voxels/region, %s-layout Shell %.1f MB = %.1fx "
                            "the %s's %.1f MB (the file %.1f MB, with the partition), %s, "
                            "built in %.2f s\n",
                            scene_path.c_str(), s.regions, s.voxels_per_region, s.layout.c_str(),
                            s.structure_bytes / 1e6, double(s.structure_bytes) / s.volume_bytes,
                            labelled ? "label map" : "volume", s.volume_bytes / 1e6,
                            double(s.file_bytes) / 1e6,
                            (labelled ? s.note : deviation_text(s.max_deviation)).c_str(),
                            s.build_s);
            }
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
        if (*voxelize) {
            const shell::rt::voxelize_summary s = shell::rt::run_voxelize(vq);
            if (json) {
                std::cout << nlohmann::json{{"labels", vq.output},
                                            {"dims", s.g.dims},
                                            {"spacing_mm", s.g.spacing},
                                            {"origin_mm", s.g.origin},
                                            {"voxels_per_label", s.voxels},
                                            {"seconds", s.seconds}}
                                 .dump(2)
                          << "\n";
            } else {
                std::string counts;
                for (std::size_t k = 0; k < s.voxels.size(); ++k)
                    counts += (k ? ", " : "") + std::string("label ") + std::to_string(k + 1) +
                              ": " + std::to_string(s.voxels[k]);
                std::printf("%s: %d x %d x %d voxels of %g mm, voxels inside (%s), in %.2f s\n",
                            vq.output.c_str(), s.g.dims[0], s.g.dims[1], s.g.dims[2],
                            s.g.spacing[0], counts.c_str(), s.seconds);
            }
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
                            s.regions, s.lists, s.build_s, shell::name(rq.structure),
                            s.device.c_str(), primary, s.primary_rays, shadow, s.shadow_rays);
            return 0;
        }
        if (*backproject) {
            const shell::rt::backproject_summary s = shell::rt::run_backproject(bp);
            if (json) {
                const nlohmann::json out{{"output", bp.output},
                                         {"rays", s.rays},
                                         {"dims", {s.dims[0], s.dims[1], s.dims[2]}},
                                         {"read_s", s.read_s},
                                         {"back_project_s", s.trace_s}};
                std::cout << out.dump(2) << "\n";
            } else {
                std::printf("%s -> %s (%dx%dx%d); read %.2f s, back projection %.3f s\n",
                            plural(s.rays, "ray").c_str(), bp.output.c_str(), s.dims[0], s.dims[1],
                            s.dims[2], s.read_s, s.trace_s);
            }
            return 0;
        }
        if (*trace) {
            tr.bounded = !trace_threshold.has_value();
            tr.criterion = trace_threshold ? *trace_threshold : trace_max_deviation.value_or(0.0);
            tr.criterion_given = tp->count() + tt->count() + tm->count() > 0;
            const shell::rt::trace_summary s = shell::rt::run_trace(tr);
            if (json) {
                nlohmann::json out{{"output", tr.output},  {"rays", s.rays},
                                   {"regions", s.regions}, {"structure", shell::name(s.structure)},
                                   {"read_s", s.read_s},   {"plan_s", s.plan_s},
                                   {"build_s", s.build_s}, {"trace_s", s.trace_s}};
                accuracy_json(out, s, s.note);
                std::cout << out.dump(2) << "\n";
            } else {
                std::printf("%s -> %s (%s) through %s over %zu %s; read %.2f s, plan %.2f s, "
                            "build %.2f s, trace %.3f s on %s\n",
                            plural(s.rays, "ray").c_str(), tr.output.c_str(), shell::name(tr.query),
                            shell::name(s.structure), s.regions,
                            s.structure == shell::pipeline::structure_kind::dda ? "voxels"
                                                                                : "regions",
                            s.read_s, s.plan_s, s.build_s, s.trace_s, shell::name(tr.backend));
                print_accuracy(s, s.note, trace_explain);
            }
            return 0;
        }
        return drr_line.run(progress, json);
    } catch (const std::exception& e) {
        terminal.reset(); // ends a count line, so that the message starts a line of its own
        std::fprintf(stderr, "shellrt: %s\n", e.what());
        return 1;
    }
}
