// First hits on real meshes (docs/benchmarks.md): primary rays of a WxW image and one shadow ray
// per hit, through the voxelised object lists, by Shell (paper and compressed unit layouts) and
// the Kd-rope over the same regions on the scalar and SIMD backends and on an OpenCL device, and
// by Embree 3 on the same CPU where it was found at build time. Every peer traces the same rays in the same run; each is checked against Shell
// on the scalar backend. Prints what Shell's walks do per ray (regions, empty ones, list entries,
// distinct triangles, triangle tests) and a Markdown table; --csv also writes its rows.
//
//   shell_mesh_bench MESH... [--size W] [--resolution N] [--repeat R] [--device D] [--no-opencl]
//                    [--no-scalar] [--csv FILE]
#include "shell/backends/opencl.hpp"
#include "shell/backends/scalar.hpp"
#include "shell/backends/simd.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/io/mesh.hpp"
#include "shell/mesh.hpp"
#include "shell/partitioners/mesh_voxels.hpp"
#include "shell/render.hpp"
#include "shell/shell.hpp"
#ifdef SHELL_HAVE_EMBREE
#include "shell/bench/embree_peer.hpp"
#endif

#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace {

using namespace shell;

struct options {
    std::vector<std::string> meshes;
    int size = 1024;
    int resolution = 128;
    int repeat = 3;
    std::string device;
    bool opencl = true;
    bool scalar = true;
    std::string csv;
};

options parse(int argc, char** argv) {
    options o;
    CLI::App app{"First hits on meshes: Shell vs Kd-rope (scalar, OpenCL) vs Embree 3"};
    app.add_option("MESH", o.meshes, "meshes (OFF, OBJ, PLY, STL)")->required();
    app.add_option("--size", o.size, "image pixels a side")->check(CLI::Range(1, 8192));
    app.add_option("--resolution", o.resolution, "voxels along the longest side")
        ->check(CLI::Range(1, 1000));
    app.add_option("--repeat", o.repeat, "timed runs (best of)")->check(CLI::Range(1, 100));
    app.add_option("--device", o.device, "OpenCL device: index or name");
    app.add_flag("!--no-opencl", o.opencl, "skip the OpenCL device");
    app.add_flag("!--no-scalar", o.scalar, "skip the CPU peers");
    app.add_option("--csv", o.csv, "also write the rows as CSV");
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        std::exit(app.exit(e) == 0 ? 0 : 2); // --help is not an error
    }
    return o;
}

/// The best of `repeat` runs of f, in seconds; f returns its own time (a device's kernel time)
/// or a negative number to be timed on the wall clock.
double best_of(int repeat, const std::function<double()>& f) {
    double best = INFINITY;
    for (int k = 0; k < repeat; ++k) {
        const auto start = std::chrono::steady_clock::now();
        double s = f();
        if (s < 0)
            s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        best = std::min(best, s);
    }
    return best;
}

struct row {
    std::string mesh, peer, where;
    std::size_t primary_rays = 0, shadow_rays = 0;
    double primary_s = 0, shadow_s = 0;
    double agree_primary = 1, agree_shadow = 1;
};

/// Fraction of rays whose hits agree with the reference: both miss, or both hit within
/// 1e-5 of the scene's size in t (closest) / both hit (any).
double agreement(const std::vector<hit>& a, const std::vector<hit>& reference, double scale,
                 bool any) {
    std::size_t same = 0;
    for (std::size_t i = 0; i < a.size(); ++i) {
        if (a[i].found() != reference[i].found()) continue;
        same += any || !a[i].found() || std::fabs(double(a[i].t) - reference[i].t) <= 1e-5 * scale;
    }
    return a.empty() ? 1.0 : double(same) / double(a.size());
}

/// Where a first-hit walk spends its work, summed over a ray set: regions visited, those with an
/// empty list, list entries met, distinct triangles among them, and triangle tests made (the
/// entries the mailbox did not skip).
struct hit_work {
    std::uint64_t rays = 0, regions = 0, empty = 0, entries = 0, unique = 0, tests = 0;

    void print(const char* what) const {
        const double n = double(std::max<std::uint64_t>(rays, 1));
        std::printf("  %s rays: %.1f regions (%.1f empty), %.1f list entries, %.1f distinct "
                    "triangles, %.1f triangle tests per ray\n",
                    what, regions / n, empty / n, entries / n, unique / n, tests / n);
    }
};

/// A first-hit query that also records its hit_work.
template <bool Any>
struct counted_hit_query {
    first_hit_query<Any> query;
    hit_work work{1};
    std::vector<std::uint32_t> met;

    explicit counted_hit_query(const mesh_scene& scene) : query(scene) {}
    void begin(const shell_index_ray& ir, const ray& r) { query.begin(ir, r); }
    bool visit(const region_visit& v) {
        const auto list = query.scene->lists.list(v.attribute);
        ++work.regions;
        work.empty += list.empty();
        work.entries += list.size();
        met.insert(met.end(), list.begin(), list.end());
        return query.visit(v);
    }
    hit_work result(const ray&) const {
        hit_work w = work;
        std::vector<std::uint32_t> distinct = met;
        std::sort(distinct.begin(), distinct.end());
        w.unique = std::size_t(std::unique(distinct.begin(), distinct.end()) - distinct.begin());
        w.tests = query.state.seen.tests;
        return w;
    }
};

template <bool Any, class Structure>
hit_work count_hit_work(const Structure& s, const mesh_scene& scene, std::span<const ray> rays) {
    hit_work total;
    for (const hit_work& w : scalar::trace(s, rays, counted_hit_query<Any>(scene))) {
        total.rays += w.rays;
        total.regions += w.regions;
        total.empty += w.empty;
        total.entries += w.entries;
        total.unique += w.unique;
        total.tests += w.tests;
    }
    return total;
}

void bench_mesh(const options& o, const std::string& path, std::vector<row>& rows) {
    const triangle_mesh m = io::read_mesh(path);
    const std::string name = std::filesystem::path(path).filename().string();
    const auto bounds = mesh_bounds(m);
    const double scale = std::hypot(bounds[1][0] - bounds[0][0], bounds[1][1] - bounds[0][1],
                                    bounds[1][2] - bounds[0][2]);
    const auto build_start = std::chrono::steady_clock::now();
    const partitioners::voxelized_mesh vm = partitioners::voxelize_mesh(m, o.resolution);
    const auto shell_s = build_shell(vm.parts);
    const auto compressed_s = build_shell<object_list, compressed_layout>(vm.parts);
    const auto kdrope_s = build_kdrope(vm.parts, vm.tree);
    const double build =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - build_start).count();
    std::printf("%s: %zu triangles, grid %dx%dx%d, %zu regions, %zu object lists (%zu entries), "
                "Shell %.1f MB (compressed %.1f MB), Kd-rope %.1f MB, built in %.2f s\n",
                name.c_str(), m.triangles.size(), vm.scene.grid.dims[0], vm.scene.grid.dims[1],
                vm.scene.grid.dims[2], vm.parts.regions(), vm.scene.lists.count(),
                vm.scene.lists.items.size(), shell_s.bytes() / 1e6, compressed_s.bytes() / 1e6,
                (kdrope_s.nodes.size() * sizeof(kdrope_node) +
                 kdrope_s.leaves.size() * sizeof(kdrope_leaf)) /
                    1e6,
                build);

    const camera cam = framing(bounds, {0.3, 0.2, 1.0}, {0, 1, 0}, o.size, o.size);
    const std::vector<ray> primary = primary_rays(cam);
    const vec3 light{0.5, 1.0, 0.8};
    // The reference: Shell on the scalar backend; its hits make the shadow rays every peer traces.
    const std::vector<hit> reference = scalar::trace(shell_s, primary, closest_hit(vm.scene));
    const std::vector<ray> shadow = shadow_rays(primary, reference, light, 1e-4 * scale);
    const std::vector<hit> reference_shadow = scalar::trace(shell_s, shadow, any_hit(vm.scene));
    std::printf("%s: %zu primary rays, %zu shadow rays\n", name.c_str(), primary.size(),
                shadow.size());
    count_hit_work<false>(shell_s, vm.scene, primary).print("primary");
    count_hit_work<true>(shell_s, vm.scene, shadow).print("shadow");

    const std::string cpu_threads = std::to_string(shell::hardware_threads()) + " CPU threads";
    auto add = [&](const std::string& peer, const std::string& where, auto&& closest, auto&& any) {
        row r{name, peer, where, primary.size(), shadow.size()};
        std::vector<hit> hits, shadow_hits;
        r.primary_s = best_of(o.repeat, [&] { return closest(hits); });
        r.shadow_s = best_of(o.repeat, [&] { return any(shadow_hits); });
        r.agree_primary = agreement(hits, reference, scale, false);
        r.agree_shadow = agreement(shadow_hits, reference_shadow, scale, true);
        rows.push_back(r);
        std::printf("  %-16s %-40s %8.2f Mrays/s primary %8.2f Mrays/s shadow\n", peer.c_str(),
                    where.c_str(), primary.size() / r.primary_s / 1e6,
                    shadow.size() / r.shadow_s / 1e6);
    };
    auto scalar_peer = [&](const std::string& peer, const auto& structure) {
        add(
            peer, "scalar backend, " + cpu_threads,
            [&](std::vector<hit>& h) {
                h = scalar::trace(structure, primary, closest_hit(vm.scene));
                return -1.0;
            },
            [&](std::vector<hit>& h) {
                h = scalar::trace(structure, shadow, any_hit(vm.scene));
                return -1.0;
            });
    };
    // The SIMD backend walks first hits ray by ray, in double, over its float records.
    auto simd_peer = [&](const std::string& peer, const auto& structure) {
        using structure_t = std::decay_t<decltype(structure)>;
        // A view of the bench's structure, not a copy: the deleter frees nothing.
        const simd::resident<structure_t> cpu(
            std::shared_ptr<const structure_t>(&structure, [](const structure_t*) {}));
        add(
            peer, "simd backend, " + cpu_threads,
            [&](std::vector<hit>& h) {
                h = cpu.first_hits(primary, vm.scene, false);
                return -1.0;
            },
            [&](std::vector<hit>& h) {
                h = cpu.first_hits(shadow, vm.scene, true);
                return -1.0;
            });
    };
    if (o.scalar) {
        scalar_peer("Shell", shell_s);
        scalar_peer("Shell compressed", compressed_s);
        scalar_peer("Kd-rope", kdrope_s);
        simd_peer("Shell", shell_s);
        simd_peer("Shell compressed", compressed_s);
        simd_peer("Kd-rope", kdrope_s);
#ifdef SHELL_HAVE_EMBREE
        const bench::embree_scene embree(m);
        add(
            "Embree", embree.version() + ", " + cpu_threads,
            [&](std::vector<hit>& h) {
                h = embree.closest(primary);
                return -1.0;
            },
            [&](std::vector<hit>& h) {
                h = embree.any(shadow);
                return -1.0;
            });
#endif
    }
    if (o.opencl) {
        opencl::context c(o.device);
        const opencl::device_mesh mesh = c.upload_mesh(vm.scene);
        const opencl::device_rays p = c.upload(primary, vm.scene.grid);
        const opencl::device_rays s = c.upload(shadow, vm.scene.grid);
        auto device_peer = [&](const std::string& peer, const auto& structure) {
            auto resident = c.upload(structure);
            add(
                peer, c.device().name,
                [&](std::vector<hit>& h) {
                    h = resident.first_hits(p, mesh, false);
                    return resident.last_timing().kernel_s;
                },
                [&](std::vector<hit>& h) {
                    h = resident.first_hits(s, mesh, true);
                    return resident.last_timing().kernel_s;
                });
        };
        device_peer("Shell", shell_s);
        device_peer("Shell compressed", compressed_s);
        device_peer("Kd-rope", kdrope_s);
    }
}

} // namespace

int main(int argc, char** argv) {
    try {
        const options o = parse(argc, argv);
        std::vector<row> rows;
        for (const std::string& mesh : o.meshes) bench_mesh(o, mesh, rows);
        std::printf("\n%dx%d image, object lists on a grid of %d voxels along the longest side; "
                    "best of %d; OpenCL times are kernel times, CPU times wall clock\n\n",
                    o.size, o.size, o.resolution, o.repeat);
        std::printf("| mesh | peer | where | primary Mrays/s | shadow Mrays/s | primary vs "
                    "Kd-rope | agree (primary, shadow) |\n|---|---|---|---:|---:|---:|---|\n");
        for (const row& r : rows) {
            double kd = 0.0;
            for (const row& k : rows)
                if (k.mesh == r.mesh && k.where == r.where && k.peer == "Kd-rope") kd = k.primary_s;
            char ratio[32] = "";
            if (kd > 0) std::snprintf(ratio, sizeof ratio, "%.2fx", kd / r.primary_s);
            std::printf("| %s | %s | %s | %.2f | %.2f | %s | %.4f, %.4f |\n", r.mesh.c_str(),
                        r.peer.c_str(), r.where.c_str(), r.primary_rays / r.primary_s / 1e6,
                        r.shadow_rays / r.shadow_s / 1e6, ratio, r.agree_primary, r.agree_shadow);
        }
        if (!o.csv.empty()) {
            std::ofstream csv(o.csv);
            csv << "mesh,peer,where,primary_rays,shadow_rays,primary_s,shadow_s,agree_primary,"
                   "agree_shadow\n";
            for (const row& r : rows)
                csv << r.mesh << "," << r.peer << ",\"" << r.where << "\"," << r.primary_rays << ","
                    << r.shadow_rays << "," << r.primary_s << "," << r.shadow_s << ","
                    << r.agree_primary << "," << r.agree_shadow << "\n";
        }
        for (const row& r : rows)
            if (r.agree_primary < 0.999 || r.agree_shadow < 0.999)
                throw std::runtime_error(r.peer + " on " + r.where +
                                         " disagrees with Shell (scalar) on " + r.mesh);
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "shell_mesh_bench: %s\n", e.what());
        return 1;
    }
}
