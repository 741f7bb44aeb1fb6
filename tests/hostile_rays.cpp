// shell_hostile_rays: N hostile rays through every structure on every backend, each judged against
// the exact oracle; prints a table and exits 1 on any mismatch beyond float error.
//
//   shell_hostile_rays [--rays N] [--backend scalar|simd|opencl|all] [--device D]
//
// The rays, in batches of 100,000 over a 48x40x32 thorax phantom partitioned by an octree (std-dev
// 20 HU), mix random rays from outside, rays starting inside, the adversarial set (axis-aligned on
// integer lines, through edges and corners, grazing faces, missing, ending inside), rays from
// region corners along lattice directions, zero-length intervals, denormal and tiny direction
// components, far origins and invalid rays (NaN, infinities, zero directions, t_min > t_max), which
// every backend must refuse. The judgement is tests/fuzz/judge.hpp's, the fuzz harnesses' own.
#include "fuzz/judge.hpp"

#include "shell/backends/choice.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/phantom.hpp"
#include "shell/pipeline/simd_dispatch.hpp"

#include <chrono>
#include <cstdio>
#include <limits>
#include <memory>
#include <optional>
#include <random>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

using namespace shell;

namespace {

/// One batch of hostile rays (valid or not), seeded.
std::vector<ray> hostile_batch(const testing::scene<density>& s, std::size_t count,
                               std::uint32_t seed) {
    const grid& g = s.parts.grid;
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    const float inf = std::numeric_limits<float>::infinity();
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const vec3 lattice[] = {{1, 0, 0}, {0, -1, 0},  {0, 0, 1}, {1, 1, 0},  {-1, 0, 1},
                            {1, 1, 1}, {1, -1, -1}, {2, 1, 0}, {1, 2, -2}, {3, -2, 1}};
    const std::vector<ray> adversarial = testing::adversarial_rays(g);
    const std::vector<ray> random = testing::random_rays(g, count / 4, seed);
    const std::vector<ray> inside = testing::inside_rays(g, count / 8, seed + 1);
    std::vector<ray> rays(random);
    rays.insert(rays.end(), inside.begin(), inside.end());
    while (rays.size() < count) {
        const box& b = s.parts.boxes[rng() % s.parts.boxes.size()];
        vec3 corner;
        for (int a = 0; a < 3; ++a) corner[a] = (rng() % 2) ? b.lo[a] : b.hi[a] + 1;
        const vec3& d = lattice[rng() % std::size(lattice)];
        switch (rng() % 8) {
        case 0: // from a region corner along a lattice direction (ties on every plane it meets)
            rays.push_back(testing::index_ray(g, corner, d));
            break;
        case 1: { // zero-length interval inside, or t_min > t_max (invalid)
            const float t = float(unit(rng) * 3);
            rays.push_back(testing::index_ray(g, corner, d, t, rng() % 2 ? t : t - 1.0f));
            break;
        }
        case 2: { // denormal or tiny components beside a lattice direction
            ray r = testing::index_ray(g, corner, d);
            const float tiny[] = {std::numeric_limits<float>::denorm_min(), 1e-30f, -1e-20f, 1e-9f};
            r.direction[rng() % 3] = tiny[rng() % 4];
            rays.push_back(r);
            break;
        }
        case 3: { // a far origin, aimed at a corner
            vec3 o;
            const double far = 1e3 * (1 + rng() % 100);
            for (int a = 0; a < 3; ++a) o[a] = corner[a] + far * d[a];
            rays.push_back(testing::index_ray(g, o, {-d[0], -d[1], -d[2]}));
            break;
        }
        case 4: { // invalid: NaN or infinite component, zero direction, NaN bound
            ray r = testing::index_ray(g, corner, d);
            const int which = int(rng() % 4);
            if (which == 0) r.origin[rng() % 3] = nan;
            if (which == 1) r.direction[rng() % 3] = inf;
            if (which == 2) r.direction = {0.0f, 0.0f, 0.0f};
            if (which == 3) r.t_max = nan;
            rays.push_back(r);
            break;
        }
        default:
            rays.push_back(adversarial[rng() % adversarial.size()]);
        }
    }
    rays.resize(count);
    return rays;
}

struct tally {
    std::size_t traced = 0, refused_invalid = 0, refused_precision = 0, mismatches = 0;
    double seconds = 0.0;
};

/// Judges one structure on one backend: valid rays traced in one batch, each invalid one refused.
/// The ray as a float walk (the OpenCL backend, the simd backend) holds it: its float record.
fuzz::detail::held_ray held_by_device(const grid& g, const ray& r) {
    const shell_ray_record d = float_record(g, r);
    return {{d.origin[0], d.origin[1], d.origin[2]},
            {d.direction[0], d.direction[1], d.direction[2]}};
}

template <class Trace, class Held>
void judge_batch(const testing::scene<density>& s, std::span<const ray> rays, Trace&& trace,
                 Held&& held, tally& t) {
    static const double top = fuzz::detail::max_value(s);
    std::vector<ray> valid;
    for (const ray& r : rays) {
        if (!ray_problem(r)) {
            valid.push_back(r);
            continue;
        }
        const ray pair[] = {rays.front(), r};
        try {
            trace(std::span<const ray>(pair).subspan(ray_problem(pair[0]) ? 1 : 0));
            ++t.mismatches;
            std::fprintf(stderr, "an invalid ray was traced\n");
        } catch (const invalid_ray&) {
            ++t.refused_invalid;
        }
    }
    // A valid ray the backend cannot hold at float precision is refused by name; count it, take
    // it out and trace the rest.
    std::vector<ray> served = valid;
    std::vector<float> got;
    const auto start = std::chrono::steady_clock::now();
    for (;;) {
        try {
            got = trace(std::span<const ray>(served));
            break;
        } catch (const invalid_ray& e) {
            std::size_t bad = 0;
            const std::string why = e.what();
            if (std::sscanf(e.what(), "ray %zu", &bad) != 1 || bad >= served.size() ||
                (why.find("precision") == std::string::npos &&
                 why.find("range") == std::string::npos))
                throw;
            served.erase(served.begin() + std::ptrdiff_t(bad));
            ++t.refused_precision;
        }
    }
    t.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    t.traced += served.size();
    std::vector<std::string> problems(served.size());
    parallel_for(served.size(), [&](std::size_t i) {
        if (auto p = fuzz::detail::integral_problem(s, top, served[i],
                                                    held(s.parts.grid, served[i]), got[i]))
            problems[i] = *p;
    });
    for (const std::string& p : problems)
        if (!p.empty()) {
            if (t.mismatches++ < 5) std::fprintf(stderr, "%s\n", p.c_str());
        }
}

} // namespace

int main(int argc, char** argv) {
    std::size_t total = 1'000'000;
    std::string backend = "all", device;
    for (int i = 1; i + 1 < argc; i += 2) {
        const std::string flag = argv[i];
        if (flag == "--rays")
            total = std::stoull(argv[i + 1]);
        else if (flag == "--backend")
            backend = argv[i + 1];
        else if (flag == "--device")
            device = argv[i + 1];
        else {
            std::fprintf(stderr, "usage: shell_hostile_rays [--rays N] [--backend "
                                 "scalar|simd|opencl|all] [--device D]\n");
            return 2;
        }
    }
    const volume<float> v = thorax_phantom({48, 40, 32});
    const auto hp = partitioners::octree(partitioners::std_dev_threshold(20.0)).partition_tree(v);
    const testing::scene<density> s = [&] {
        testing::scene<density> lossless = testing::make_tree_scene<density>(v, hp);
        return testing::make_tree_scene<density>(lossless.piecewise, hp);
    }();
    const auto faces = build_shell<density, faces_layout>(s.parts);
    const auto compressed = build_shell<density, compressed_layout>(s.parts);
    const auto narrow = build_shell<density, narrow_layout>(s.parts);
    const auto kdrope = build_kdrope(s.parts, *s.tree);
    const auto dda = build_dda<density>(s.piecewise);

    std::vector<backend_kind> kinds{backend_kind::scalar, backend_kind::simd, backend_kind::opencl};
    if (backend != "all") {
        try {
            kinds = {parse_backend(backend)};
        } catch (const std::invalid_argument& e) {
            std::fprintf(stderr, "shell_hostile_rays: %s\n", e.what());
            return 2;
        }
    }
    const char* names[] = {"shell",          "shell (faces)", "shell (compressed)",
                           "shell (narrow)", "kd-rope",       "3d-dda"};
    std::vector<std::pair<std::string, tally>> rows;
    auto run = [&](const std::string& where, auto&& trace_with) {
        tally t[6];
        for (std::size_t done = 0; done < total; done += 100'000) {
            const std::vector<ray> rays =
                hostile_batch(s, std::min<std::size_t>(100'000, total - done), std::uint32_t(done));
            trace_with(rays, t);
        }
        for (int k = 0; k < 6; ++k) rows.push_back({where + " " + names[k], t[k]});
    };
    // Every structure placed on one backend, each traced through shell::backend.
    std::string devices;
    for (const backend_kind kind : kinds) {
        // The simd backend on the widest instruction set this CPU has, as shellrt places it.
        const backend_choice chosen(kind, device, nullptr, shell::pipeline::widest_packet_walks());
        if (chosen.devices()) devices += "; OpenCL: " + chosen.description();
        if (kind == backend_kind::simd) devices += "; " + chosen.description();
        auto place = [&](const auto& st) {
            return chosen.place(std::make_shared<const std::decay_t<decltype(st)>>(st));
        };
        auto paper = place(s.structure);
        auto faces_on = place(faces);
        auto compressed_on = place(compressed);
        auto narrow_on = place(narrow);
        auto kdrope_on = place(kdrope);
        auto dda_on = place(dda);
        // The float walks (a device, the simd backend) hold a ray as its float record.
        const bool in_float = kind != backend_kind::scalar;
        const auto held = in_float ? held_by_device : fuzz::detail::held_by_walk;
        const char* where =
            kind == backend_kind::simd ? "simd" : (chosen.devices() ? "opencl" : "scalar");
        run(where, [&](const std::vector<ray>& rays, tally* t) {
            int k = 0;
            auto judge = [&](auto& on) {
                judge_batch(
                    s, rays, [&](auto r) { return on.path_integrals(r); }, held, t[k++]);
            };
            judge(paper);
            judge(faces_on);
            judge(compressed_on);
            judge(narrow_on);
            judge(kdrope_on);
            judge(dda_on);
        });
    }
    std::printf("%zu hostile rays per structure, 48x40x32 phantom, %zu regions%s\n", total,
                s.parts.regions(), devices.c_str());
    std::printf("%-28s %10s %10s %10s %10s\n", "backend structure", "traced", "invalid",
                "precision", "mismatches");
    std::size_t mismatches = 0;
    for (const auto& [name, t] : rows) {
        std::printf("%-28s %10zu %10zu %10zu %10zu\n", name.c_str(), t.traced, t.refused_invalid,
                    t.refused_precision, t.mismatches);
        mismatches += t.mismatches;
    }
    return mismatches == 0 ? 0 : 1;
}
