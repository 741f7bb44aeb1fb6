/// The paper's evaluation on an OpenCL device (docs/benchmarks.md), shared by shell_gpu_bench and
/// `shellrt bench`: Shell in each asked-for unit layout, Kd-rope and 3D-DDA over the same
/// partitions, on the same rays, in one run. Ray sets RC-1..RC-4 at several counts and cone-beam DRRs; kernel time from profiling
/// events (median of `repeat`), build, upload and compile reported apart; every case checked
/// against the scalar backend on a sample of rays, and every DRR's error against the exact 3D-DDA.
///
/// The CT's HU become linear attenuation mu = 0.0195 (1 + HU/1000) per mm (>= 0). Each criterion
/// (in HU: a standard-deviation threshold, the paper's, or a max-deviation bound on every voxel's
/// difference from its region's value) is applied to mu.
#pragma once

#include "shell/accuracy.hpp"
#include "shell/backends/opencl.hpp"
#include "shell/backends/scalar.hpp"
#include "shell/drr.hpp"
#include "shell/hounsfield.hpp"
#include "shell/partitioners/bsp.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/planner/drr_planner.hpp"
#include "shell/ray_sets.hpp"
#include "shell/shell.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <fstream>
#include <functional>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include <unistd.h>

namespace shell::bench {

constexpr double pi = 3.14159265358979323846;

struct options {
    std::string volume;
    /// Partition criteria: a standard-deviation threshold or a max-deviation bound in HU, or
    /// (partitioner "tolerance") a relative tolerance on the DRR views' body rays, calibrated on
    /// their exact samples by the planner (shell/planner/drr_planner.hpp).
    struct criterion {
        std::string partitioner; ///< octree, bsp or tolerance
        bool bounded;
        double hu; ///< the tolerance, for partitioner "tolerance"
        std::string label() const {
            char text[64];
            if (partitioner == "tolerance")
                std::snprintf(text, sizeof text, "tolerance %g", hu);
            else
                std::snprintf(text, sizeof text, "%s %s %g", partitioner.c_str(),
                              bounded ? "max-dev" : "std-dev", hu);
            return text;
        }
    };
    std::vector<criterion> criteria;
    /// Shell unit layouts: paper, faces, compressed, narrow (shell/shell_layout.hpp).
    std::vector<std::string> layouts{"paper"};
    std::vector<std::size_t> rays;
    int drr_size = 1024;
    int views = 4;
    int repeat = 5;
    std::size_t sample = 4096;
    std::string device;
    std::string csv;
    std::size_t work_group = 0;
    int upsample = 1;
};

/// printf to `out`, or nothing when it is null.
#if defined(__GNUC__)
__attribute__((format(printf, 2, 3)))
#endif
inline void
say(std::FILE* out, const char* format, ...) {
    if (!out) return;
    va_list args;
    va_start(args, format);
    std::vfprintf(out, format, args);
    va_end(args);
}

inline double seconds_since(std::chrono::steady_clock::time_point start) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

/// One structure on the device with what the tables say about it.
struct candidate {
    std::string name;
    std::string criterion;
    std::string layout; ///< Shell's unit layout; empty for the baselines
    double voxels_per_region = 1.0;
    std::size_t bytes = 0;
    double upload_s = 0.0;
    std::function<std::vector<float>(const shell::opencl::device_rays&)> trace;
    std::function<shell::walk_totals(const shell::opencl::device_rays&)> count;
    std::function<double()> kernel_seconds;
    std::function<std::vector<float>(std::span<const shell::ray>)> reference;
};

/// A structure uploaded to the device, shared by its resident copy and its scalar reference.
template <class Structure>
candidate make_candidate(shell::opencl::context& gpu, std::string name, std::string criterion,
                         double voxels_per_region, std::shared_ptr<const Structure> s) {
    auto resident = std::make_shared<shell::opencl::resident<Structure>>(gpu.upload(s));
    candidate c;
    c.name = std::move(name);
    c.criterion = std::move(criterion);
    c.voxels_per_region = voxels_per_region;
    c.bytes = resident->bytes();
    c.upload_s = resident->upload_seconds();
    c.trace = [resident](const shell::opencl::device_rays& r) {
        return resident->path_integrals(r);
    };
    c.count = [resident](const shell::opencl::device_rays& r) { return resident->count_walks(r); };
    c.kernel_seconds = [resident] { return resident->last_timing().kernel_s; };
    c.reference = [s](std::span<const shell::ray> r) {
        return shell::scalar::path_integrals(*s, r);
    };
    return c;
}

struct row {
    std::string rays_label;
    std::size_t rays = 0;
    const candidate* structure = nullptr;
    double kernel_s = 0.0;
    shell::walk_totals totals;
    double check = 0.0;    ///< max |device - scalar| / max(1, |scalar|) on the sample
    double drr_max = -1.0; ///< DRR only: max relative error against the 3D-DDA
    double drr_mean = -1.0;
    double vs_kdrope = 0.0;
    double vs_dda = 0.0;
    double vs_paper = 0.0; ///< Shell in another layout: the paper layout's kernel time / this one's
};

/// Median kernel seconds of `repeat` runs (after one warm-up run, whose results are returned).
inline double median_kernel(const candidate& c, const shell::opencl::device_rays& rays, int repeat,
                            std::vector<float>& results) {
    results = c.trace(rays);
    std::vector<double> times;
    for (int r = 0; r < repeat; ++r) {
        c.trace(rays);
        times.push_back(c.kernel_seconds());
    }
    std::sort(times.begin(), times.end());
    return times[times.size() / 2];
}

inline double sample_check(const candidate& c, std::span<const shell::ray> rays,
                           const std::vector<float>& device, std::size_t sample) {
    const std::size_t stride =
        std::max<std::size_t>(1, rays.size() / std::max<std::size_t>(1, sample));
    std::vector<shell::ray> picked;
    for (std::size_t i = 0; i < rays.size(); i += stride) picked.push_back(rays[i]);
    const std::vector<float> reference = c.reference(picked);
    double worst = 0.0;
    for (std::size_t k = 0; k < picked.size(); ++k)
        worst = std::max(worst, std::fabs(double(device[k * stride]) - reference[k]) /
                                    std::max(1.0, std::fabs(double(reference[k]))));
    return worst;
}

/// A cone-beam view about the volume's centre (the default isocenter); the detector is 1.6 times
/// the volume's largest extent (800 mm for the 500 mm lung CT), enough for the whole volume at
/// magnification 1.5.
inline shell::drr_geometry view(const shell::grid& g, int size, double degrees) {
    shell::drr_geometry d;
    d.resolution = {size, size};
    double extent = 0.0;
    for (int k = 0; k < 3; ++k) extent = std::max(extent, g.dims[k] * g.spacing[k]);
    d.size_mm = {1.6 * extent, 1.6 * extent};
    const double a = degrees * pi / 180.0;
    d.normal = {std::sin(a), -std::cos(a), 0.0};
    return d;
}

/// The DRR views of an evaluation: `views` over half a turn.
inline std::vector<shell::drr_view> drr_views(const shell::grid& g, const options& opt) {
    std::vector<shell::drr_view> out;
    for (int v = 0; v < opt.views; ++v)
        out.push_back(shell::view_of(view(g, opt.drr_size, 180.0 * v / std::max(1, opt.views)), g));
    return out;
}

/// The partition a criterion asks for, with its split tree; a tolerance's is calibrated for its
/// certified check (shell/planner/certify.hpp), whose share of unproved calibration rays goes to
/// `unproved`.
inline shell::hierarchical_partition partition(const options::criterion& k,
                                               const shell::volume<float>& mu, const options& opt,
                                               double& unproved) {
    namespace p = shell::partitioners;
    if (k.partitioner == "tolerance") {
        if (opt.views < 1)
            throw std::invalid_argument("a tolerance is calibrated on DRR views: --views >= 1");
        const shell::dda_structure<> dda = shell::build_dda(mu);
        const auto samples = planner::sample_views(dda, drr_views(mu.grid, opt), 16384);
        planner::request q;
        q.tolerance = k.hu;
        planner::calibrated_partition c =
            planner::calibrate(mu, samples, q, planner::starting_deviation(mu, k.hu, q.check));
        unproved = c.unproved;
        return std::move(c.regions);
    }
    const double bound = shell::attenuation_difference(k.hu);
    if (k.partitioner == "bsp")
        return k.bounded ? p::bsp(p::max_deviation(bound)).partition_tree(mu)
                         : p::bsp(p::std_dev_threshold(bound)).partition_tree(mu);
    return k.bounded ? p::octree(p::max_deviation(bound)).partition_tree(mu)
                     : p::octree(p::std_dev_threshold(bound)).partition_tree(mu);
}

/// Everything one evaluation measured.
struct evaluation {
    std::string device_name;
    std::string device_description;
    std::vector<std::unique_ptr<candidate>> candidates;
    std::vector<row> rows;

    /// The largest difference from the scalar backend on the samples.
    double worst_check() const {
        double worst = 0.0;
        for (const row& r : rows) worst = std::max(worst, r.check);
        return worst;
    }
};

/// Runs the evaluation on a CT in HU (`scene` names it in the tables), printing the device, the
/// build table and progress to `out` (null: silent).
inline evaluation evaluate(shell::volume<float> mu, const std::string& scene, const options& opt,
                           std::FILE* out) {
    for (const std::string& layout : opt.layouts)
        shell::with_layout(layout, [](auto) {}); // refuses an unknown one before any work
    shell::to_attenuation(mu);
    const shell::grid& g = mu.grid;

    shell::opencl::context gpu(opt.device);
    gpu.set_work_group_size(opt.work_group);
    say(out,
        "device: %s\nscene: %s, %dx%dx%d voxels, mu = %.4f (1 + HU/1000) /mm\n"
        "work-group size: %s\nbuild options: %s\n\n",
        gpu.device().description().c_str(), scene.c_str(), g.dims[0], g.dims[1], g.dims[2],
        mu_water, opt.work_group ? std::to_string(opt.work_group).c_str() : "driver's choice",
        gpu.build_options().c_str());

    // Every structure first, each built and uploaded once.
    say(out, "| structure | criterion (HU) | regions | voxels/region | MB | partition s | build s "
             "| upload s |\n|---|---|---:|---:|---:|---:|---:|---:|\n");
    std::vector<std::unique_ptr<candidate>> candidates;
    for (const options::criterion& k : opt.criteria) {
        auto start = std::chrono::steady_clock::now();
        double unproved = 0.0;
        const auto hp = partition(k, mu, opt, unproved);
        const auto parts = shell::make_partition<shell::density>(mu, hp.boxes);
        const double partition_s = seconds_since(start);
        const double vpr = parts.mean_voxels_per_region();
        auto add = [&](std::string name, std::string layout, auto build) {
            const auto built_at = std::chrono::steady_clock::now();
            auto s = std::make_shared<const decltype(build())>(build());
            const double build_s = seconds_since(built_at);
            candidates.push_back(
                std::make_unique<candidate>(make_candidate(gpu, name, k.label(), vpr, s)));
            candidates.back()->layout = std::move(layout);
            say(out, "| %s | %s | %zu | %.2f | %.1f | %.2f | %.2f | %.3f |\n", name.c_str(),
                k.label().c_str(), parts.regions(), vpr, s->bytes() / 1e6, partition_s, build_s,
                candidates.back()->upload_s);
        };
        for (const std::string& layout : opt.layouts)
            shell::with_layout(layout, [&](auto tag) {
                using L = typename decltype(tag)::type;
                // The paper layout's rows are "Shell", as the paper names its structure.
                const std::string name = std::string("Shell") +
                                         (layout == shell::paper_layout::name ? "" : " " + layout);
                add(name, layout, [&] { return shell::build_shell<shell::density, L>(parts); });
            });
        add("Kd-rope", "", [&] { return shell::build_kdrope(parts, hp.tree); });
        // A certified tolerance walks its bound beside the image: the paper-layout Shell over the
        // regions' deviations, timed on the same rays.
        if (k.partitioner == "tolerance") {
            add("Shell bound", "", [&] {
                return shell::build_shell(
                    planner::revalued(parts, planner::region_deviations(mu, parts)));
            });
            say(out, "| (calibration: %.2f%% of the body rays' bounds unproved, retraced) |\n",
                100.0 * unproved);
        }
    }
    const auto dda = std::make_shared<const shell::dda_structure<>>(shell::build_dda(mu));
    candidates.push_back(
        std::make_unique<candidate>(make_candidate(gpu, "3D-DDA", "voxels", 1.0, dda)));
    say(out, "| 3D-DDA | voxels | %zu | 1 | %.1f | | | %.3f |\n", g.voxel_count(),
        dda->bytes() / 1e6, candidates.back()->upload_s);
    say(out, "\nkernel compile: %.2f s\n\n", gpu.compile_seconds());

    // Every ray case, uploaded once, through every structure.
    struct ray_case {
        std::string label;
        std::vector<shell::ray> rays;
        bool drr;
    };
    std::vector<ray_case> cases;
    for (const shell::ray_set set :
         {shell::ray_set::rc1, shell::ray_set::rc2, shell::ray_set::rc3, shell::ray_set::rc4})
        for (const std::size_t count : opt.rays)
            cases.push_back({shell::name(set), shell::make_ray_set(set, g, count), false});
    const std::vector<shell::drr_view> views = drr_views(g, opt);
    for (int v = 0; v < opt.views; ++v)
        cases.push_back({"DRR " + std::to_string(int(180.0 * v / std::max(1, opt.views))) + " deg",
                         shell::drr_rays(views[std::size_t(v)]), true});

    std::vector<row> rows;
    for (const ray_case& rc : cases) {
        const shell::opencl::device_rays on_device = gpu.upload(rc.rays, g);
        std::vector<row> block;
        std::vector<std::vector<float>> images;
        for (const auto& c : candidates) {
            std::vector<float> results;
            row r;
            r.rays_label = rc.label;
            r.rays = rc.rays.size();
            r.structure = c.get();
            r.kernel_s = median_kernel(*c, on_device, opt.repeat, results);
            r.totals = c->count(on_device);
            r.check = sample_check(*c, rc.rays, results, opt.sample);
            block.push_back(r);
            if (rc.drr) images.push_back(std::move(results));
        }
        const row& dda_row = block.back(); // the 3D-DDA comes last
        // The Kd-rope and the paper layout of a row's criterion, if measured.
        auto kernel_of = [&](const row& r, auto is_peer) {
            for (const row& other : block)
                if (other.structure->criterion == r.structure->criterion &&
                    is_peer(*other.structure))
                    return other.kernel_s;
            return 0.0;
        };
        for (std::size_t k = 0; k < block.size(); ++k) {
            row& r = block[k];
            r.vs_dda = dda_row.kernel_s / r.kernel_s;
            if (!r.structure->layout.empty()) {
                r.vs_kdrope = kernel_of(r, [](const candidate& c) { return c.name == "Kd-rope"; }) /
                              r.kernel_s;
                if (r.structure->layout != shell::paper_layout::name)
                    r.vs_paper = kernel_of(r,
                                           [](const candidate& c) {
                                               return c.layout == shell::paper_layout::name;
                                           }) /
                                 r.kernel_s;
            }
            // A bound is no image: its error against the DDA means nothing.
            if (!rc.drr || r.structure->name == "Shell bound") continue;
            // Error against the exact 3D-DDA over the body rays (shell/accuracy.hpp).
            const ray_error e = relative_error(images[k], images.back());
            r.drr_max = e.worst;
            r.drr_mean = e.mean();
        }
        rows.insert(rows.end(), block.begin(), block.end());
        if (out && isatty(STDERR_FILENO))
            std::fprintf(stderr, "done: %s, %zu rays\n", rc.label.c_str(), rc.rays.size());
    }

    evaluation out_result;
    out_result.device_name = gpu.device().name;
    out_result.device_description = gpu.device().description();
    out_result.candidates = std::move(candidates);
    out_result.rows = std::move(rows);
    return out_result;
}

/// The table of every row to `out`, and every row as CSV to `csv_path` if it is not empty.
inline void report(const evaluation& e, std::FILE* out, const std::string& csv_path) {
    say(out, "| rays | count | structure | criterion | vox/region | MB | regions/ray | rays/s | "
             "crossings/s | bytes/ray | kernel ms | vs Kd-rope | vs paper | vs 3D-DDA | "
             "DRR err max | DRR err mean | check |\n");
    say(out, "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
             "\n");
    std::ofstream csv;
    if (!csv_path.empty()) {
        csv.open(csv_path);
        if (!csv) throw std::runtime_error("cannot write " + csv_path);
        csv << "device,rays_label,rays,structure,criterion,voxels_per_region,bytes,"
               "regions_per_ray,rays_per_s,crossings_per_s,bytes_per_ray,kernel_s,vs_kdrope,"
               "vs_paper,vs_dda,drr_err_max,drr_err_mean,check\n";
    }
    for (const row& r : e.rows) {
        const candidate& c = *r.structure;
        const double rays_per_s = double(r.rays) / r.kernel_s;
        const double crossings = double(r.totals.regions) / r.kernel_s;
        auto ratio = [](double x) { return x > 0.0 ? std::to_string(x).substr(0, 5) + "x" : ""; };
        auto error = [](double x) {
            char text[32] = "";
            if (x >= 0.0) std::snprintf(text, sizeof text, "%.2e", x);
            return std::string(text);
        };
        say(out,
            "| %s | %zu | %s | %s | %.2f | %.0f | %.1f | %.3g | %.3g | %.0f | %.3f | %s | %s | %s "
            "| %s | %s | %.1e |\n",
            r.rays_label.c_str(), r.rays, c.name.c_str(), c.criterion.c_str(), c.voxels_per_region,
            c.bytes / 1e6, r.totals.regions_per_ray(), rays_per_s, crossings,
            r.totals.bytes_per_ray(), r.kernel_s * 1e3, ratio(r.vs_kdrope).c_str(),
            ratio(r.vs_paper).c_str(), c.name == "3D-DDA" ? "" : ratio(r.vs_dda).c_str(),
            error(r.drr_max).c_str(), error(r.drr_mean).c_str(), r.check);
        if (csv)
            csv << '"' << e.device_name << "\"," << r.rays_label << ',' << r.rays << ',' << c.name
                << ',' << c.criterion << ',' << c.voxels_per_region << ',' << c.bytes << ','
                << r.totals.regions_per_ray() << ',' << rays_per_s << ',' << crossings << ','
                << r.totals.bytes_per_ray() << ',' << r.kernel_s << ',' << r.vs_kdrope << ','
                << r.vs_paper << ',' << r.vs_dda << ',' << r.drr_max << ',' << r.drr_mean << ','
                << r.check << '\n';
    }
}

} // namespace shell::bench
