/// What shellrt drr and trace print of a run: the planner's choice and what a lossy result
/// proved and measured, as a text line or in a JSON summary; and shellrt info's JSON.
#pragma once

#include "shell/io/volume.hpp"
#include "shell/pipeline/job.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <string>

namespace shellrt_cli {

/// The planner's choice and what a lossy result proved and measured, as drr and trace print them.
void print_accuracy(const shell::pipeline::report& a, const std::string& note, bool explain) {
    if (!note.empty()) std::printf("note: %s\n", note.c_str());
    if (!a.plan.empty()) std::printf("planner: %s\n", a.plan.c_str());
    if (explain)
        for (const std::string& line : a.explain) std::printf("  %s\n", line.c_str());
    if (!a.partition.empty() && a.structure != shell::pipeline::structure_kind::dda)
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
    if (std::isnan(a.max_deviation))
        std::printf("no bound stated: the scene file does not record how far its regions' values "
                    "lie from the volume's voxels (saved before scene file version 3; shellrt "
                    "build saves it)\n");
    if (!a.measured) return;
    std::printf("measured on %zu random body rays (seed %llu, apart from the calibration's): worst "
                "%.3g%%, mean %.3g%% off the exact DDA\n",
                a.error.body_rays, static_cast<unsigned long long>(a.seed), 100.0 * a.error.worst,
                100.0 * a.error.mean());
    if (a.tolerance > 0.0 && !a.bounded)
        std::printf("tolerance %g%%, sampled check: %s\n", 100.0 * a.tolerance,
                    shell::planner::sampled_claim(a.error, a.tolerance).c_str());
}

/// What a scene's largest deviation means, for build and info.
std::string deviation_text(double max_deviation) {
    if (std::isnan(max_deviation)) return "its deviation from the volume not recorded";
    if (max_deviation == 0.0) return "lossless";
    char text[96];
    std::snprintf(text, sizeof text, "every voxel within %.3g of its region's value",
                  max_deviation);
    return text;
}

void accuracy_json(nlohmann::json& out, const shell::pipeline::report& a, const std::string& note) {
    out["tolerance"] = a.tolerance;
    out["plan"] = a.plan;
    out["explain"] = a.explain;
    out["partition"] = a.partition;
    out["note"] = note;
    out["tolerance_check"] = shell::name(a.check);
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

} // namespace shellrt_cli
