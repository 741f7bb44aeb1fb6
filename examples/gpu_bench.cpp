// The paper's evaluation on an OpenCL device (docs/benchmarks.md): Shell, Kd-rope and 3D-DDA over
// the same octree partitions, on the same rays, in one run. Ray sets RC-1..RC-4 at several counts
// and cone-beam DRRs; kernel time from profiling events (median of --repeat), build, upload and
// compile reported apart; every case checked against the scalar backend on a sample of rays, and
// every DRR's error against the exact 3D-DDA. Prints Markdown tables; --csv writes every row.
//
//   shell_gpu_bench --volume CT.mha [[--partitioner octree|bsp] [--threshold HU | --max-deviation HU]]...
//                   [--rays N ...]
//                   [--drr-size N] [--views N] [--repeat R] [--sample N] [--device D]
//                   [--csv FILE] [--work-group N] [--upsample K]
// --upsample K repeats every voxel K times in x and y (512x512x128 from the lung CT).
//
// The CT's HU become linear attenuation mu = 0.0195 (1 + HU/1000) per mm (>= 0). Each criterion
// (in HU, for the partitioner named last before it, octree by default) (--threshold: the paper's standard deviation; --max-deviation: a bound on
// every voxel's difference from its region's value) is applied to mu.
#include "upsample.hpp"

#include "shell/backends/opencl.hpp"
#include "shell/backends/scalar.hpp"
#include "shell/drr.hpp"
#include "shell/io/metaimage.hpp"
#include "shell/partitioners/bsp.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/phantom.hpp"
#include "shell/ray_sets.hpp"
#include "shell/shell.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <iostream>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

constexpr double mu_water = 0.0195; ///< per mm, about 70 keV
constexpr double pi = 3.14159265358979323846;

struct options {
    std::string volume;
    /// Octree criteria: a standard-deviation threshold or a max-deviation bound, in HU.
    struct criterion {
        std::string partitioner; ///< octree or bsp
        bool bounded;
        double hu;
        std::string label() const {
            char text[64];
            std::snprintf(text, sizeof text, "%s %s %g", partitioner.c_str(),
                          bounded ? "max-dev" : "std-dev", hu);
            return text;
        }
    };
    std::vector<criterion> criteria;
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

options parse(int argc, char** argv) {
    options o;
    std::string partitioner = "octree";
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto value = [&]() -> const char* {
            if (i + 1 >= argc) throw std::invalid_argument(a + " needs a value");
            return argv[++i];
        };
        // A number in [lo, hi], or a one-line error naming the option.
        auto number = [&](double lo, double hi) {
            const char* text = value();
            char* end = nullptr;
            const double v = std::strtod(text, &end);
            if (end == text || *end || !(v >= lo && v <= hi))
                throw std::invalid_argument(a + " needs a number in [" + std::to_string(lo) + ", " +
                                            std::to_string(hi) + "], not \"" + text + "\"");
            return v;
        };
        if (a == "--volume")
            o.volume = value();
        else if (a == "--partitioner") {
            partitioner = value();
            if (partitioner != "octree" && partitioner != "bsp")
                throw std::invalid_argument("--partitioner must be octree or bsp");
        } else if (a == "--threshold")
            o.criteria.push_back({partitioner, false, number(0.0, 1e4)});
        else if (a == "--max-deviation")
            o.criteria.push_back({partitioner, true, number(0.0, 1e4)});
        else if (a == "--rays")
            o.rays.push_back(std::size_t(number(1, 1 << 28)));
        else if (a == "--drr-size")
            o.drr_size = int(number(1, 8192));
        else if (a == "--views")
            o.views = int(number(0, 360));
        else if (a == "--repeat")
            o.repeat = int(number(1, 1000));
        else if (a == "--sample")
            o.sample = std::size_t(number(1, 1 << 24));
        else if (a == "--device")
            o.device = value();
        else if (a == "--csv")
            o.csv = value();
        else if (a == "--upsample")
            o.upsample = int(number(1, 4));
        else if (a == "--work-group")
            o.work_group = std::size_t(number(0, 1024));
        else
            throw std::invalid_argument("unknown argument " + a);
    }
    if (o.criteria.empty())
        o.criteria = {{"octree", false, 20.0}, {"octree", false, 60.0}, {"octree", false, 130.0}};
    if (o.rays.empty()) o.rays = {25600, 1000000, 16000000};
    return o;
}

double seconds_since(std::chrono::steady_clock::time_point start) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

/// One structure on the device with what the tables say about it.
struct candidate {
    std::string name;
    std::string criterion;
    double voxels_per_region = 1.0;
    std::size_t bytes = 0;
    double upload_s = 0.0;
    std::function<std::vector<float>(const shell::opencl::device_rays&)> trace;
    std::function<shell::walk_totals(const shell::opencl::device_rays&)> count;
    std::function<double()> kernel_seconds;
    std::function<std::vector<float>(std::span<const shell::ray>)> reference;
};

template <class Structure>
candidate make_candidate(shell::opencl::context& gpu, std::string name, std::string criterion,
                         double voxels_per_region, const Structure& s) {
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
    c.reference = [&s](std::span<const shell::ray> r) {
        return shell::scalar::path_integrals(s, r);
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
};

/// Median kernel seconds of `repeat` runs (after one warm-up run, whose results are returned).
double median_kernel(const candidate& c, const shell::opencl::device_rays& rays, int repeat,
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

double sample_check(const candidate& c, std::span<const shell::ray> rays,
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

/// The partition a criterion asks for, with its split tree.
shell::hierarchical_partition partition(const options::criterion& k,
                                        const shell::volume<float>& mu) {
    namespace p = shell::partitioners;
    const double bound = k.hu * mu_water / 1000.0;
    if (k.partitioner == "bsp")
        return k.bounded ? p::bsp(p::max_deviation(bound)).partition_tree(mu)
                         : p::bsp(p::std_dev_threshold(bound)).partition_tree(mu);
    return k.bounded ? p::octree(p::max_deviation(bound)).partition_tree(mu)
                     : p::octree(p::std_dev_threshold(bound)).partition_tree(mu);
}

shell::drr_geometry view(const shell::grid& g, int size, double degrees) {
    shell::drr_geometry d;
    d.resolution = {size, size};
    d.size_mm = {800.0, 800.0};
    const double a = degrees * pi / 180.0;
    d.normal = {std::sin(a), -std::cos(a), 0.0};
    for (int k = 0; k < 3; ++k) d.isocenter[k] = g.origin[k] + 0.5 * (g.dims[k] - 1) * g.spacing[k];
    return d;
}

} // namespace

int main(int argc, char** argv) try {
    const options opt = parse(argc, argv);
    if (opt.volume.empty()) throw std::invalid_argument("--volume CT.mha is required");
    shell::volume<float> mu =
        shell::examples::upsampled_xy(shell::io::read_metaimage(opt.volume), opt.upsample);
    for (float& v : mu.values) v = float(std::max(0.0, mu_water * (1.0 + v / 1000.0)));
    const shell::grid& g = mu.grid;

    shell::opencl::context gpu(opt.device, &std::cout);
    gpu.work_group_size = opt.work_group;
    std::printf("device: %s\nscene: %s, %dx%dx%d voxels, mu = %.4f (1 + HU/1000) /mm\n"
                "work-group size: %s\n\n",
                gpu.device().description().c_str(), opt.volume.c_str(), g.dims[0], g.dims[1],
                g.dims[2], mu_water,
                opt.work_group ? std::to_string(opt.work_group).c_str() : "driver's choice");

    // Every structure first, each built and uploaded once.
    std::printf("| structure | octree criterion (HU) | regions | voxels/region | MB | partition s "
                "| build s | upload s |\n|---|---|---:|---:|---:|---:|---:|---:|\n");
    std::vector<std::unique_ptr<candidate>> candidates;
    const shell::dda_structure<> dda = shell::build_dda(mu);
    std::vector<shell::shell_structure<>> shells;
    std::vector<shell::kdrope_structure<>> kdropes;
    shells.reserve(opt.criteria.size());
    kdropes.reserve(opt.criteria.size());
    for (const options::criterion& k : opt.criteria) {
        auto start = std::chrono::steady_clock::now();
        const auto hp = partition(k, mu);
        const auto parts = shell::make_partition<shell::density>(mu, hp.boxes);
        const double partition_s = seconds_since(start);
        start = std::chrono::steady_clock::now();
        shells.push_back(shell::build_shell(parts));
        const double shell_s = seconds_since(start);
        start = std::chrono::steady_clock::now();
        kdropes.push_back(shell::build_kdrope(parts, hp.tree));
        const double kd_s = seconds_since(start);
        const double vpr = parts.mean_voxels_per_region();
        candidates.push_back(std::make_unique<candidate>(
            make_candidate(gpu, "Shell", k.label(), vpr, shells.back())));
        std::printf("| Shell | %s | %zu | %.2f | %.1f | %.2f | %.2f | %.3f |\n", k.label().c_str(),
                    parts.regions(), vpr, shells.back().bytes() / 1e6, partition_s, shell_s,
                    candidates.back()->upload_s);
        candidates.push_back(std::make_unique<candidate>(
            make_candidate(gpu, "Kd-rope", k.label(), vpr, kdropes.back())));
        std::printf("| Kd-rope | %s | %zu | %.2f | %.1f | %.2f | %.2f | %.3f |\n",
                    k.label().c_str(), parts.regions(), vpr, kdropes.back().bytes() / 1e6,
                    partition_s, kd_s, candidates.back()->upload_s);
    }
    candidates.push_back(
        std::make_unique<candidate>(make_candidate(gpu, "3D-DDA", "voxels", 1.0, dda)));
    std::printf("| 3D-DDA | voxels | %zu | 1 | %.1f | | | %.3f |\n", g.voxel_count(),
                dda.bytes() / 1e6, candidates.back()->upload_s);
    std::printf("\nkernel compile: %.2f s\n\n", gpu.compile_seconds());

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
    for (int v = 0; v < opt.views; ++v) {
        const double degrees = 180.0 * v / std::max(1, opt.views);
        cases.push_back({"DRR " + std::to_string(int(degrees)) + " deg",
                         shell::drr_rays(view(g, opt.drr_size, degrees)), true});
    }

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
        for (std::size_t k = 0; k < block.size(); ++k) {
            row& r = block[k];
            r.vs_dda = dda_row.kernel_s / r.kernel_s;
            if (r.structure->name == "Shell") r.vs_kdrope = block[k + 1].kernel_s / r.kernel_s;
            if (!rc.drr) continue;
            // Error against the exact 3D-DDA over the pixels whose ray crosses the body (line
            // integral at least a tenth of the image's largest).
            const std::vector<float>& exact = images.back();
            const float peak = *std::max_element(exact.begin(), exact.end());
            double worst = 0.0, sum = 0.0;
            std::size_t counted = 0;
            for (std::size_t i = 0; i < exact.size(); ++i) {
                if (exact[i] < 0.1f * peak) continue;
                const double e = std::fabs(double(images[k][i]) - exact[i]) / exact[i];
                worst = std::max(worst, e);
                sum += e;
                ++counted;
            }
            r.drr_max = worst;
            r.drr_mean = counted ? sum / double(counted) : 0.0;
        }
        rows.insert(rows.end(), block.begin(), block.end());
        std::fprintf(stderr, "done: %s, %zu rays\n", rc.label.c_str(), rc.rays.size());
    }

    std::printf("| rays | count | structure | octree | vox/region | MB | regions/ray | rays/s | "
                "crossings/s | bytes/ray | kernel ms | vs Kd-rope | vs 3D-DDA | DRR err max | "
                "DRR err mean | check |\n");
    std::printf(
        "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    std::ofstream csv;
    if (!opt.csv.empty()) {
        csv.open(opt.csv);
        if (!csv) throw std::runtime_error("cannot write " + opt.csv);
        csv << "device,rays_label,rays,structure,criterion,voxels_per_region,bytes,"
               "regions_per_ray,rays_per_s,crossings_per_s,bytes_per_ray,kernel_s,vs_kdrope,"
               "vs_dda,drr_err_max,drr_err_mean,check\n";
    }
    for (const row& r : rows) {
        const candidate& c = *r.structure;
        const double rays_per_s = double(r.rays) / r.kernel_s;
        const double crossings = double(r.totals.regions) / r.kernel_s;
        auto ratio = [](double x) { return x > 0.0 ? std::to_string(x).substr(0, 5) + "x" : ""; };
        auto error = [](double x) {
            char text[32] = "";
            if (x >= 0.0) std::snprintf(text, sizeof text, "%.2e", x);
            return std::string(text);
        };
        std::printf(
            "| %s | %zu | %s | %s | %.2f | %.0f | %.1f | %.3g | %.3g | %.0f | %.3f | %s | %s "
            "| %s | %s | %.1e |\n",
            r.rays_label.c_str(), r.rays, c.name.c_str(), c.criterion.c_str(), c.voxels_per_region,
            c.bytes / 1e6, r.totals.regions_per_ray(), rays_per_s, crossings,
            r.totals.bytes_per_ray(), r.kernel_s * 1e3, ratio(r.vs_kdrope).c_str(),
            c.name == "3D-DDA" ? "" : ratio(r.vs_dda).c_str(), error(r.drr_max).c_str(),
            error(r.drr_mean).c_str(), r.check);
        if (csv)
            csv << '"' << gpu.device().name << "\"," << r.rays_label << ',' << r.rays << ','
                << c.name << ',' << c.criterion << ',' << c.voxels_per_region << ',' << c.bytes
                << ',' << r.totals.regions_per_ray() << ',' << rays_per_s << ',' << crossings << ','
                << r.totals.bytes_per_ray() << ',' << r.kernel_s << ',' << r.vs_kdrope << ','
                << r.vs_dda << ',' << r.drr_max << ',' << r.drr_mean << ',' << r.check << '\n';
    }
    const double worst_check =
        std::max_element(rows.begin(), rows.end(), [](const row& a, const row& b) {
            return a.check < b.check;
        })->check;
    std::printf("\nlargest difference from the scalar backend on the samples: %.2e\n", worst_check);
    if (worst_check > 1e-3) {
        std::fprintf(stderr, "shell_gpu_bench: device and scalar results disagree\n");
        return 2;
    }
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "shell_gpu_bench: %s\n", e.what());
    return 1;
}
