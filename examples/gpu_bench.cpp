// The paper's evaluation on an OpenCL device (shell/bench/evaluation.hpp, docs/benchmarks.md).
// Prints Markdown tables; --csv writes every row.
//
//   shell_gpu_bench --volume CT.mha [[--partitioner octree|bsp] [--threshold HU | --max-deviation HU]
//                   | --tolerance E]...
//                   [--rays N ...] [--drr-size N] [--views N] [--repeat R] [--sample N]
//                   [--device D] [--csv FILE] [--work-group N] [--upsample K]
//                   [--layout paper|faces|compressed|narrow ...] [--export DIR] [--labels]
// --upsample K repeats every voxel K times in x and y (512x512x128 from the lung CT); --layout
// (repeatable, default paper and narrow) picks Shell's unit layouts. --export DIR writes, instead
// of the evaluation, what scripts/gpu-peers.py needs to run the GPU peers on the same volume and
// views: the attenuation volume, each view's explicit geometry, its exact image (the 3D-DDA on
// the device) and our per-view times. --labels takes the volume for a label map and times, instead,
// its per-label chord lengths (every label present) on the views: Shell over its lossless BSP in
// the paper and narrow layouts against the 3D-DDA over its voxels; with --export DIR it also writes
// what scripts/gpu-label-peers.py needs to run nanodrr's per-class rendering on the same map and
// views: the channel volume, each view's geometry and exact lengths, and our per-view times.
#include "upsample.hpp"

#include "shell/bench/evaluation.hpp"
#include "shell/io/metaimage.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

using shell::bench::options;

struct command {
    options o;
    std::string export_dir;
    bool labels = false;
};

command parse(int argc, char** argv) {
    command parsed;
    options& o = parsed.o;
    // The narrow layout beside the paper's by default: its target is a speed relative to the
    // paper layout's on the same rays in the same run.
    o.layouts = {"paper", "narrow"};
    std::string partitioner = "octree";
    bool layouts_given = false;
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
        else if (a == "--tolerance")
            o.criteria.push_back({"tolerance", true, number(1e-6, 0.5)});
        else if (a == "--layout") {
            if (!layouts_given) o.layouts.clear();
            layouts_given = true;
            o.layouts.push_back(value());
        } else if (a == "--rays")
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
        else if (a == "--export")
            parsed.export_dir = value();
        else if (a == "--labels")
            parsed.labels = true;
        else
            throw std::invalid_argument("unknown argument " + a);
    }
    if (o.criteria.empty())
        o.criteria = {{"octree", false, 20.0}, {"octree", false, 60.0}, {"octree", false, 130.0}};
    if (o.rays.empty()) o.rays = {25600, 1000000, 16000000};
    return parsed;
}

template <class T>
void write_raw(const std::string& path, const std::vector<T>& values) {
    std::ofstream f(path, std::ios::binary);
    f.write(reinterpret_cast<const char*>(values.data()),
            std::streamsize(values.size() * sizeof(T)));
    if (!f) throw std::runtime_error("cannot write " + path);
}

std::string json_vec(const shell::vec3& v) {
    char text[96];
    std::snprintf(text, sizeof text, "[%.17g, %.17g, %.17g]", v[0], v[1], v[2]);
    return text;
}

double median(std::vector<double> x) {
    std::sort(x.begin(), x.end());
    return x[x.size() / 2];
}

/// A view's geometry as views.json's fields (scripts/gpu-peers.py and gpu-label-peers.py read
/// them), the detector's centre pixel resolved: a negative one means the middle.
std::string view_json(const shell::drr_view& w) {
    const double c0 = w.center_px[0] < 0.0 ? 0.5 * (w.resolution[0] - 1) : w.center_px[0];
    const double r0 = w.center_px[1] < 0.0 ? 0.5 * (w.resolution[1] - 1) : w.center_px[1];
    char centre[96];
    std::snprintf(centre, sizeof centre, "%g, %g", c0, r0);
    return "\"source\": " + json_vec(w.source) + ", \"center\": " + json_vec(w.center) +
           ", \"u\": " + json_vec(w.u) + ", \"v\": " + json_vec(w.v) + ", \"resolution\": [" +
           std::to_string(w.resolution[0]) + ", " + std::to_string(w.resolution[1]) +
           "], \"center_px\": [" + centre + "]";
}

/// The medians of one timed operation's kernel seconds and whole-call seconds.
struct timed {
    std::vector<double> kernel, total;
};

/// The medians as a views.json object, in full precision (a Shell kernel can take 0.09 ms).
std::string timed_json(const timed& t) {
    char text[96];
    std::snprintf(text, sizeof text, "{\"kernel_s\": %.9g, \"total_s\": %.9g}", median(t.kernel),
                  median(t.total));
    return text;
}

// Our default exact path on the device, per view: the 3D-DDA's kernel time (profiling events),
// and the whole call from the view's geometry to the image on the host (rays made and validated
// on the host, uploaded, traced, read back), each the median of `repeat` after a warm-up. The
// same for the ray gradients (shell/gradients.hpp: one walk gives the integrals and their
// derivatives with respect to every ray, from which a pose's follow by the chain rule) and for
// the adjoint (the back projection of one weight per pixel into the volume), with two checks on
// the device's results: the gradients' integrals against the image, and <A x, y> = <x, A^T y>.
void export_views(shell::volume<float> mu, const options& opt, const std::string& dir) {
    shell::to_attenuation(mu);
    const shell::grid& g = mu.grid;
    shell::opencl::context gpu(opt.device);
    gpu.set_work_group_size(opt.work_group);
    auto dda = gpu.upload(std::make_shared<const shell::dda_structure<>>(shell::build_dda(mu)));
    write_raw(dir + "/mu.raw", mu.values);
    std::ofstream json(dir + "/views.json");
    json << "{\"device\": \"" << gpu.device().name << "\",\n \"dims\": [" << g.dims[0] << ", "
         << g.dims[1] << ", " << g.dims[2] << "],\n \"spacing\": " << json_vec(g.spacing)
         << ",\n \"origin\": " << json_vec(g.origin) << ",\n \"mu\": \"mu.raw\",\n \"views\": [";
    const std::vector<shell::drr_view> views = shell::bench::drr_views(g, opt);
    for (std::size_t v = 0; v < views.size(); ++v) {
        std::vector<float> image, adjoint;
        std::vector<shell::ray_gradient> gradients;
        std::vector<double> kernel, total;
        timed gradient, back;
        const std::vector<shell::ray> rays = shell::drr_rays(views[v]);
        std::vector<float> weights(rays.size());
        for (std::size_t i = 0; i < weights.size(); ++i) weights[i] = 1.0f + float(i % 7) / 7.0f;
        for (int r = 0; r <= opt.repeat; ++r) {
            auto start = std::chrono::steady_clock::now();
            image = dda.path_integrals(gpu.upload(shell::drr_rays(views[v]), g));
            if (r > 0) {
                total.push_back(shell::bench::seconds_since(start));
                kernel.push_back(dda.last_timing().kernel_s);
            }
            start = std::chrono::steady_clock::now();
            gradients = dda.path_gradients(std::span<const shell::ray>(rays));
            if (r > 0) {
                gradient.total.push_back(shell::bench::seconds_since(start));
                gradient.kernel.push_back(dda.last_timing().kernel_s);
            }
            start = std::chrono::steady_clock::now();
            adjoint = dda.back_project(std::span<const shell::ray>(rays),
                                       std::span<const float>(weights));
            if (r > 0) {
                back.total.push_back(shell::bench::seconds_since(start));
                back.kernel.push_back(dda.last_timing().kernel_s);
            }
        }
        double worst = 0.0, left = 0.0, right = 0.0, magnitude = 0.0;
        for (std::size_t i = 0; i < rays.size(); ++i) {
            worst = std::max(worst, std::fabs(gradients[i].value - image[i]) /
                                        std::max(1.0, std::fabs(double(image[i]))));
            left += double(image[i]) * weights[i];
            magnitude += std::fabs(double(image[i]) * weights[i]);
        }
        for (std::size_t k = 0; k < adjoint.size(); ++k) right += double(mu.values[k]) * adjoint[k];
        const std::string exact = "exact-" + std::to_string(v) + ".raw";
        write_raw(dir + "/" + exact, image);
        json << (v ? "," : "") << "\n  {" << view_json(views[v]) << ", \"exact\": \"" << exact
             << "\", \"ours_kernel_s\": " << median(kernel)
             << ", \"ours_total_s\": " << median(total)
             << ", \"ours_gradient_kernel_s\": " << median(gradient.kernel)
             << ", \"ours_gradient_total_s\": " << median(gradient.total)
             << ", \"ours_adjoint_kernel_s\": " << median(back.kernel)
             << ", \"ours_adjoint_total_s\": " << median(back.total) << "}";
        std::printf("view %zu: 3D-DDA kernel %.3f ms, geometry to host image %.3f ms; gradients "
                    "kernel %.3f ms, call %.3f ms (integrals within %.1e of the image); adjoint "
                    "kernel %.3f ms, call %.3f ms (<Ax,y> - <x,A'y> = %.1e of |Ax||y|)\n",
                    v, median(kernel) * 1e3, median(total) * 1e3, median(gradient.kernel) * 1e3,
                    median(gradient.total) * 1e3, worst, median(back.kernel) * 1e3,
                    median(back.total) * 1e3, std::fabs(left - right) / magnitude);
    }
    json << "\n]}\n";
    if (!json) throw std::runtime_error("cannot write " + dir + "/views.json");
}

/// Per-label chord lengths on the device: each view's kernel time and whole-call time (median of
/// `repeat` after a warm-up) through the 3D-DDA and through Shell in two layouts over the same
/// labels, each structure's lengths against the DDA's (equal bit for bit by construction), and
/// the DDA's against the scalar backend's on a sample of rays. With `dir`, also writes there what
/// scripts/gpu-label-peers.py needs: the channel volume (each voxel's channel, float32, x
/// fastest), and views.json with each view's geometry, its exact lengths (the DDA's, float32,
/// ray-major: (H, W, channels)) and every structure's times. Returns whether everything agreed.
bool label_views(const shell::volume<float>& labels, const options& opt, const std::string& dir) {
    namespace p = shell::partitioners;
    using shell::label;
    const std::vector<std::uint32_t> chosen = shell::label_values(labels);
    const shell::volume<float> channels = shell::label_channels(labels, chosen);
    const auto count = std::uint32_t(chosen.size());
    const shell::grid& g = channels.grid;
    const auto start = std::chrono::steady_clock::now();
    const shell::hierarchical_partition hp = p::bsp(p::max_deviation(0.0)).partition_tree(channels);
    const shell::partition<label> parts = shell::make_partition<label>(channels, hp.boxes);
    const double build_s = shell::bench::seconds_since(start);
    shell::opencl::context gpu(opt.device);
    gpu.set_work_group_size(opt.work_group);
    const auto dda_structure =
        std::make_shared<const shell::dda_structure<label>>(shell::build_dda<label>(channels));
    auto dda = gpu.upload(dda_structure);
    auto paper = gpu.upload(shell::build_shell<label, shell::paper_layout>(parts));
    auto narrow = gpu.upload(shell::build_shell<label, shell::narrow_layout>(parts));
    std::printf("device: %s\nlabels: %zu (%s), %dx%dx%d voxels (%.1f MB as uint8); lossless BSP: "
                "%zu regions (%.1f voxels each) in %.2f s on the host\n\n",
                gpu.device().description().c_str(), chosen.size(),
                shell::listed_labels(chosen).c_str(), g.dims[0], g.dims[1], g.dims[2],
                double(g.voxel_count()) / 1e6, parts.regions(), parts.mean_voxels_per_region(),
                build_s);
    std::ofstream json;
    if (!dir.empty()) {
        write_raw(dir + "/channels.raw", channels.values);
        json.open(dir + "/views.json");
        json << "{\"device\": \"" << gpu.device().name << "\",\n \"dims\": [" << g.dims[0] << ", "
             << g.dims[1] << ", " << g.dims[2] << "],\n \"spacing\": " << json_vec(g.spacing)
             << ",\n \"origin\": " << json_vec(g.origin)
             << ",\n \"channels\": \"channels.raw\",\n \"labels\": ["
             << shell::listed_labels(chosen) << "],\n \"views\": [";
    }
    std::printf("| view | structure | MB | kernel ms | vs 3D-DDA | geometry to host lengths ms | "
                "lengths differing from the DDA's |\n|---|---|---:|---:|---:|---:|---:|\n");
    bool agreed = true;
    const std::vector<shell::drr_view> views = shell::bench::drr_views(g, opt);
    for (std::size_t v = 0; v < views.size(); ++v) {
        const std::vector<shell::ray> rays = shell::drr_rays(views[v]);
        // Every run is the whole call, as export_views times the DRR: rays made and validated on
        // the host, uploaded, traced and read back; the kernel's share from profiling events.
        auto timed_on = [&](auto& on, std::vector<float>& lengths) {
            timed t;
            for (int r = 0; r <= opt.repeat; ++r) {
                const auto call = std::chrono::steady_clock::now();
                lengths = on.label_lengths(gpu.upload(shell::drr_rays(views[v]), g), count);
                if (r > 0) {
                    t.total.push_back(shell::bench::seconds_since(call));
                    t.kernel.push_back(on.last_timing().kernel_s);
                }
            }
            return t;
        };
        std::vector<float> exact, lengths;
        const timed dda_t = timed_on(dda, exact);
        const double dda_s = median(dda_t.kernel);
        std::printf("| %zu | 3D-DDA | %.1f | %.3f | 1 | %.3f | |\n", v, dda.bytes() / 1e6,
                    dda_s * 1e3, median(dda_t.total) * 1e3);
        std::string times = "\"3D-DDA\": " + timed_json(dda_t);
        auto row = [&](const char* name, auto& on) {
            const timed t = timed_on(on, lengths);
            const double s = median(t.kernel);
            std::size_t differ = 0;
            for (std::size_t i = 0; i < exact.size(); ++i) differ += lengths[i] != exact[i];
            agreed = agreed && differ == 0;
            std::printf("| %zu | %s | %.1f | %.3f | %.2fx | %.3f | %zu of %zu |\n", v, name,
                        on.bytes() / 1e6, s * 1e3, dda_s / s, median(t.total) * 1e3, differ,
                        exact.size());
            times += std::string(", \"") + name + "\": " + timed_json(t);
        };
        row("Shell", paper);
        row("Shell narrow", narrow);
        if (json.is_open()) {
            const std::string file = "lengths-" + std::to_string(v) + ".raw";
            write_raw(dir + "/" + file, exact);
            json << (v ? "," : "") << "\n  {" << view_json(views[v]) << ", \"lengths\": \"" << file
                 << "\", \"ours\": {" << times << "}}";
        }
        // The device's DDA against the scalar backend's, on every 257th ray.
        std::vector<shell::ray> some;
        for (std::size_t i = 0; i < rays.size(); i += 257) some.push_back(rays[i]);
        const std::vector<float> scalar = shell::scalar::label_lengths(*dda_structure, some, count);
        double worst = 0.0;
        for (std::size_t k = 0; k < some.size(); ++k)
            for (std::uint32_t c = 0; c < count; ++c)
                worst = std::max(
                    worst, std::fabs(double(scalar[k * count + c]) - exact[k * 257 * count + c]) /
                               (1.0 + scalar[k * count + c]));
        agreed = agreed && worst < 1e-3;
        std::fflush(stdout);
        if (v + 1 == views.size())
            std::printf("\nlargest difference of the device's DDA from the scalar backend's on the "
                        "sampled rays: %.2e (relative to 1 mm + the length)\n",
                        worst);
    }
    if (json.is_open()) {
        json << "\n]}\n";
        if (!json) throw std::runtime_error("cannot write " + dir + "/views.json");
    }
    return agreed;
}

} // namespace

int main(int argc, char** argv) try {
    const command c = parse(argc, argv);
    const options& opt = c.o;
    if (opt.volume.empty()) throw std::invalid_argument("--volume CT.mha is required");
    auto volume =
        shell::examples::upsampled_xy(shell::io::read_metaimage(opt.volume), opt.upsample);
    if (c.labels) {
        if (label_views(shell::io::read_metaimage(opt.volume), opt, c.export_dir)) return 0;
        std::fprintf(stderr, "shell_gpu_bench: label lengths disagree\n");
        return 2;
    }
    if (!c.export_dir.empty()) {
        export_views(std::move(volume), opt, c.export_dir);
        return 0;
    }
    const shell::bench::evaluation e =
        shell::bench::evaluate(std::move(volume), opt.volume, opt, stdout);
    shell::bench::report(e, stdout, opt.csv);
    std::printf("\nlargest difference from the scalar backend on the samples: %.2e\n",
                e.worst_check());
    if (e.worst_check() > 1e-3) {
        std::fprintf(stderr, "shell_gpu_bench: device and scalar results disagree\n");
        return 2;
    }
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "shell_gpu_bench: %s\n", e.what());
    return 1;
}
