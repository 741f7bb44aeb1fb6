/// `shellrt drr`'s command line: its options (plastimatch's names and meanings where it has
/// them), read into a drr_request, the request run, and the summary printed. Kept apart from
/// main.cpp, which holds the other commands.
#pragma once

#include "drr_command.hpp"
#include "options.hpp"
#include "summaries.hpp"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <array>
#include <cstdio>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

namespace shellrt_cli {

struct drr_cli {
    shell::rt::drr_request q;
    std::string resolution = "512 512", size = "400 400", center, isocenter, normal = "0 -1 0",
                vup = "0 0 1", source, detector, u_step, v_step;
    std::optional<double> threshold, max_deviation;
    std::optional<std::string> autoscale_range;
    bool autoscale = false;
    std::vector<std::string> window;
    bool explain = false;
    CLI::App* drr = nullptr;
    CLI::Option *drr_partitioner = nullptr, *t = nullptr, *drr_bound = nullptr;

    /// The drr subcommand and its options, on `app`; --json sets `json`.
    void add_to(CLI::App& app, bool& json) {
        drr = app.add_subcommand("drr", "cone-beam DRRs, one image per view");
        auto* drr_input =
            drr->add_option("INPUT", q.volume, "the CT, or a scene saved by shellrt build");
        drr->add_option("-I,--input", q.volume, "the input, as plastimatch names it")
            ->excludes(drr_input);
        drr->add_option("--labels", q.labels,
                        "a label map (segmentation, integer voxels). Alone: each view writes, "
                        "per label, the chord length in mm of every ray through it (projected "
                        "masks); with INPUT, a CT on the same grid: per label, the line integral "
                        "through its voxels (per-label DRRs); exact, as PREFIX0000-labelL.EXT");
        drr->add_option("--label-values", q.label_values,
                        "with --labels: the labels to project, e.g. 1,2,5 (default: every label "
                        "present)")
            ->delimiter(',');
        drr->add_option("-O,--output-prefix", q.prefix,
                        "outputs are PREFIX0000.EXT, PREFIX0001.EXT, ...")
            ->required();
        add_choice(drr, "-t,--format", q.format,
                   "mha (MetaImage with the pixel spacing), raw (float32, row 0 first), png "
                   "(windowed, --window), or plastimatch's pfm (float) and pgm (16-bit, rounded)");
        drr->add_flag("--projection-matrices", q.projection_matrices,
                      "beside each image, its camera as plastimatch's projection-matrix text file "
                      "PREFIX0000.txt");
        drr->add_flag("-G,--geometry-only", q.geometry_only,
                      "write the projection-matrix files alone, trace nothing (plastimatch's -G)");
        drr->add_flag("--force", q.force, "overwrite existing outputs");
        drr->add_option("--sad", q.geometry.sad, "source to isocenter, mm")->capture_default_str();
        drr->add_option("--sid", q.geometry.sid, "source to detector, mm")->capture_default_str();
        drr->add_option("-n,--normal", normal, "isocenter -> source direction \"x y z\"")
            ->capture_default_str();
        drr->add_option("--vup", vup, "detector up \"x y z\"")->capture_default_str();
        drr->add_option("-r,--resolution", resolution, "detector pixels \"W H\"")
            ->capture_default_str();
        drr->add_option("-z,--size", size, "detector size \"Wmm Hmm\"")->capture_default_str();
        drr->add_option("-c,--center", center,
                        "image centre in pixels \"c r\" (default: the middle)");
        drr->add_option("-o,--isocenter", isocenter,
                        "isocenter \"x y z\" mm (default: the volume's centre)");
        drr->add_option("-a,--angles", q.angles, "number of views, rotating the normal about vup")
            ->transform(whole<int>(1))
            ->capture_default_str();
        drr->add_option("--start-angle,-y,--gantry-angle", q.start_angle,
                        "first view's angle, degrees (plastimatch's -y)")
            ->capture_default_str();
        drr->add_option("-N,--angle-step", q.angle_step,
                        "degrees between views (default 360 / angles)");
        drr->add_option("--source", source, "explicit view: source \"x y z\" mm");
        drr->add_option("--detector-center", detector,
                        "explicit view: detector centre \"x y z\" mm");
        drr->add_option("--u-step", u_step, "explicit view: world step to the next pixel in a row");
        drr->add_option("--v-step", v_step, "explicit view: world step to the next row");
        add_choice(drr, "--hu-conversion", q.hu_conversion,
                   "auto: linear for a volume in HU (signed, minimum about -1000), else none; "
                   "none: pixels are the line integral in value x mm; linear: HU to "
                   "mu = mu_water (1 + HU/1000) >= 0");
        drr->add_option("--mu-water", q.mu_water, "per mm, for --hu-conversion linear")
            ->capture_default_str();
        drr->add_flag("-e,--exponential", q.exponential, "write exp(-integral) instead");
        drr->add_option(
               "-s,--intensity-scale", q.intensity_scale,
               "multiply the line integrals by this before -e (plastimatch's -s; 0.1 gives "
               "its per-cm values)")
            ->capture_default_str();
        drr->add_flag(
            "--autoscale", autoscale,
            "raw, mha: each image's values rescaled linearly from its own range to 0..255 "
            "(or --autoscale-range), as plastimatch does");
        drr->add_option("--autoscale-range", autoscale_range,
                        "with --autoscale: the range, \"LO HI\"");
        // plastimatch's -P, -i and -A, in its words, mapped onto ours.
        drr->add_option_function<std::string>(
               "-P",
               [this](const std::string& how) {
                   q.hu_conversion = how == "none" ? shell::pipeline::hu_conversion::none
                                                   : shell::pipeline::hu_conversion::linear;
               },
               "plastimatch's HU conversion: preprocess or inline (HU to mu: --hu-conversion "
               "linear), none")
            ->check(CLI::IsMember({"preprocess", "inline", "none"}));
        drr->add_option_function<std::string>(
               "-i,--algorithm",
               [](const std::string& how) {
                   if (how == "uniform")
                       throw CLI::ValidationError(
                           "-i", "uniform is plastimatch's sampled algorithm; shellrt traces "
                                 "exactly (-i exact, the default) or within --tolerance");
               },
               "plastimatch's algorithm: exact (what shellrt does)")
            ->check(CLI::IsMember({"exact", "uniform"}));
        drr->add_option_function<std::string>(
               "-A,--threading",
               [this](const std::string& how) {
                   if (how == "cuda")
                       throw CLI::ValidationError("-A", "cuda: shellrt has no CUDA backend; -A "
                                                        "opencl runs on an NVIDIA GPU through its "
                                                        "OpenCL driver");
                   q.backend =
                       how == "cpu" ? shell::backend_kind::simd : shell::backend_kind::opencl;
               },
               "plastimatch's threading: cpu (--backend simd) or opencl")
            ->check(CLI::IsMember({"cpu", "cuda", "opencl"}));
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
        drr_partitioner =
            add_choice(drr, "--partitioner", q.partitioner, "how the volume is cut into regions");
        t = drr->add_option("--threshold", threshold, "std-dev split criterion, input units");
        drr_bound =
            drr->add_option("--max-deviation", max_deviation,
                            "bound on |voxel - region value|, input units (default 0: lossless)")
                ->excludes(t);
        add_choice(drr, "--structure", q.structure,
                   "auto (the fastest that keeps the tolerance, by the planner), shell, kdrope "
                   "or dda");
        drr->add_flag("--explain", explain, "print the planner's estimates");
        add_choice(drr, "--backend", q.backend, "where the rays are traced");
        drr->add_option("--device", q.device,
                        "OpenCL device(s): index or name, a comma-separated list, all, or all:TEXT "
                        "(every device whose name holds TEXT); default $SHELL_OPENCL_DEVICES, "
                        "$SHELL_OPENCL_DEVICE, else the first GPU");
        add_memory_options(drr, q);
        drr->add_flag("--json", json, "print a JSON summary");
    }

    /// The parsed command run, its summary printed; throws what the request refuses.
    int run(const shell::rt::progress_report& progress, bool json) {
        if (q.volume.empty() && q.labels.empty())
            throw std::invalid_argument("drr needs an input: INPUT, -I INPUT or --labels LABELS");
        if (autoscale || autoscale_range) {
            q.autoscale = std::array<double, 2>{0.0, 255.0};
            if (autoscale_range) {
                const auto lh = numbers<2>("--autoscale-range", *autoscale_range);
                q.autoscale = std::array<double, 2>{lh[0], lh[1]};
            }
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
        if (q.geometry_only) {
            if (json)
                std::cout << nlohmann::json{{"camera_files", s.camera_files}}.dump(2) << "\n";
            else
                std::printf(
                    "%s -> %s%s: geometry only\n", plural(s.camera_files.size(), "view").c_str(),
                    s.camera_files.front().c_str(),
                    s.camera_files.size() > 1 ? (" ... " + s.camera_files.back()).c_str() : "");
            return 0;
        }
        if (json) {
            nlohmann::json out{{"files", s.files},
                               {"camera_files", s.camera_files},
                               {"labels", s.labels},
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
                               {"structure", shell::name(s.structure)},
                               {"layout", s.layout},
                               {"backend", shell::name(q.backend)},
                               {"device", s.device}};
            accuracy_json(out, s, s.note);
            std::cout << out.dump(2) << "\n";
        } else {
            const std::size_t views = s.files.size() / std::max<std::size_t>(1, s.labels.size());
            char bound[64] = "";
            if (s.bound_bytes)
                std::snprintf(bound, sizeof bound, " + %.1f MB its bound's", s.bound_bytes / 1e6);
            std::printf(
                "%s -> %s%s; %s%s%s over %zu %s (%.2f voxels/region, %.1f MB%s); read "
                "%.2f s, plan %.2f s, build %.2f s, %s in %.3f s (%.3g rays/s) on %s%s\n",
                plural(views, "view").c_str(), s.files.front().c_str(),
                s.files.size() > 1 ? (" ... " + s.files.back()).c_str() : "",
                shell::name(s.structure), s.layout.empty() ? "" : " ", s.layout.c_str(), s.regions,
                s.structure == shell::pipeline::structure_kind::dda ? "voxels" : "regions",
                s.voxels_per_region, s.structure_bytes / 1e6, bound, s.read_s, s.plan_s, s.build_s,
                plural(s.rays, "ray").c_str(), s.trace_s, double(s.rays) / s.trace_s,
                shell::name(q.backend), s.device.empty() ? "" : (" (" + s.device + ")").c_str());
            print_accuracy(s, s.note, explain);
        }
        return 0;
    }
};

} // namespace shellrt_cli
