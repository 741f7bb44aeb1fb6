// The paper's evaluation on an OpenCL device (shell/bench/evaluation.hpp, docs/benchmarks.md).
// Prints Markdown tables; --csv writes every row.
//
//   shell_gpu_bench --volume CT.mha [[--partitioner octree|bsp] [--threshold HU | --max-deviation HU]
//                   | --tolerance E]...
//                   [--rays N ...] [--drr-size N] [--views N] [--repeat R] [--sample N]
//                   [--device D] [--csv FILE] [--work-group N] [--upsample K]
//                   [--layout paper|faces|compressed|narrow ...]
// --upsample K repeats every voxel K times in x and y (512x512x128 from the lung CT); --layout
// (repeatable, default paper and narrow) picks Shell's unit layouts.
#include "upsample.hpp"

#include "shell/bench/evaluation.hpp"
#include "shell/io/metaimage.hpp"

#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>

namespace {

using shell::bench::options;

options parse(int argc, char** argv) {
    options o;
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
        else
            throw std::invalid_argument("unknown argument " + a);
    }
    if (o.criteria.empty())
        o.criteria = {{"octree", false, 20.0}, {"octree", false, 60.0}, {"octree", false, 130.0}};
    if (o.rays.empty()) o.rays = {25600, 1000000, 16000000};
    return o;
}

} // namespace

int main(int argc, char** argv) try {
    const options opt = parse(argc, argv);
    if (opt.volume.empty()) throw std::invalid_argument("--volume CT.mha is required");
    const shell::bench::evaluation e = shell::bench::evaluate(
        shell::examples::upsampled_xy(shell::io::read_metaimage(opt.volume), opt.upsample),
        opt.volume, opt, stdout);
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
