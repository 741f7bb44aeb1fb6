// Per-label DRRs of a CT (shell/pipeline/label_drrs.hpp) against the oracle's voxel walk: a
// ray's channel c is the sum of density x length over the voxels of the c-th chosen label, on
// every backend and structure, for rays that graze faces, run along integer lines, pass edges
// and corners, start inside the grid, stop inside it or miss it.
#include "shell/oracle.hpp"
#include "shell/phantom.hpp"
#include "shell/pipeline/label_drrs.hpp"
#include "shell/testing/oracle_checks.hpp"
#include "shell/testing/scenes.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <map>
#include <vector>

namespace {

using namespace shell;

/// A noisy phantom's attenuation (positive, per mm) and its labels: 0 air, 3 soft tissue, 7 bone
/// of the noise-free phantom, and 9 a plate one voxel thick through part of the body.
struct segmented_ct {
    volume<float> density;
    volume<float> labels;
};

segmented_ct segmented() {
    const index3 dims{24, 20, 16};
    const vec3 spacing{1.953, 1.953, 2.5};
    segmented_ct out{thorax_phantom(dims, spacing), thorax_phantom(dims, spacing, 0.0)};
    for (float& x : out.density.values) x = std::max(0.0f, x + 1000.0f) * 2e-5f;
    for (float& x : out.labels.values) x = x < -500.0f ? 0.0f : (x < 100.0f ? 3.0f : 7.0f);
    for (int y = 4; y < 15; ++y)
        for (int x = 3; x < 18; ++x)
            out.labels.values[out.labels.grid.linear_index(x, y, 9)] = 9.0f;
    return out;
}

std::vector<ray> hostile_rays(const grid& g) {
    std::vector<ray> rays = testing::adversarial_rays(g);
    for (const ray& r : testing::random_rays(g, 300, 3)) rays.push_back(r);
    for (const ray& r : testing::inside_rays(g, 200, 5)) rays.push_back(r);
    return rays;
}

/// Per ray, the oracle's sum of density x length by label, and of |density| x length over all,
/// for the ray as the backend takes it (`Judge`: testing::scalar_backend walks the world ray,
/// testing::float_walks its float record in index space, so that a ray the walk sees on a
/// lattice plane is on it for the oracle too).
struct exact_channels {
    std::vector<std::map<std::uint32_t, double>> by_label;
    std::vector<double> magnitude;
};

template <class Judge>
exact_channels oracle_channels(const segmented_ct& ct, const std::vector<ray>& rays) {
    const oracle::raw_grid raw = Judge::oracle_grid(ct.density);
    exact_channels out;
    for (const ray& r : rays) {
        const testing::judged_ray j = Judge::judged(ct.density.grid, r);
        const auto& d = j.ray.direction;
        const double scale = j.scale * std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        std::map<std::uint32_t, double> sums;
        double magnitude = 0.0;
        for (const oracle::voxel_segment& s : oracle::voxel_walk(raw, j.ray)) {
            const index3 v{int(s.voxel[0]), int(s.voxel[1]), int(s.voxel[2])};
            const double part = double(ct.density.at(v)) * (s.t_exit - s.t_enter) * scale;
            sums[std::uint32_t(ct.labels.at(v))] += part;
            magnitude += std::fabs(part);
        }
        out.by_label.push_back(std::move(sums));
        out.magnitude.push_back(magnitude);
    }
    return out;
}

} // namespace

TEST_CASE("per-label DRRs equal the oracle's sums over each label's voxels on every backend") {
    const segmented_ct ct = segmented();
    const std::vector<ray> rays = hostile_rays(ct.density.grid);
    const exact_channels exact_double = oracle_channels<testing::scalar_backend>(ct, rays);
    const exact_channels exact_float = oracle_channels<testing::float_walks>(ct, rays);
    const pipeline::ray_set set = pipeline::ray_set::of_rays(rays);

    for (const std::vector<std::uint32_t>& chosen :
         {std::vector<std::uint32_t>{0, 3, 7, 9}, std::vector<std::uint32_t>{9, 3}}) {
        const volume<float> channels = label_channels(ct.labels, chosen);
        const std::uint32_t count = std::uint32_t(chosen.size());
        for (const backend_kind backend :
             {backend_kind::scalar, backend_kind::simd, backend_kind::opencl})
            for (const pipeline::structure_kind structure :
                 {pipeline::structure_kind::automatic, pipeline::structure_kind::shell,
                  pipeline::structure_kind::dda}) {
                pipeline::request q;
                q.structure = structure;
                const pipeline::label_drr_job job(channels, count, ct.density, {&set, 1},
                                                  rays.size(), q, q, backend_choice(backend));
                const std::vector<float> values = job.trace(set, "rays").values;
                const exact_channels& exact =
                    backend == backend_kind::scalar ? exact_double : exact_float;
                REQUIRE(values.size() == rays.size() * count);
                std::size_t failures = 0, nonzero = 0;
                for (std::size_t i = 0; i < rays.size(); ++i)
                    for (std::uint32_t c = 0; c < count; ++c) {
                        const auto at = exact.by_label[i].find(chosen[c]);
                        const double want = at == exact.by_label[i].end() ? 0.0 : at->second;
                        const double got = values[i * count + c];
                        nonzero += want != 0.0;
                        if (std::fabs(got - want) > 2e-5 * exact.magnitude[i] + 1e-7 &&
                            ++failures <= 3) {
                            INFO(std::string(name(backend)), " ", std::string(name(structure)),
                                 " ray ", i, " label ", chosen[c]);
                            CHECK(got == doctest::Approx(want));
                        }
                    }
                INFO(std::string(name(backend)), " ", std::string(name(structure)), ": ",
                     job.labels_walk());
                CHECK(failures == 0);
                CHECK(nonzero > rays.size() / 2); // many rays cross a chosen label's body
            }
    }
}

TEST_CASE("per-label DRRs refuse a label map on another grid, naming both") {
    const segmented_ct ct = segmented();
    volume<float> shifted = ct.labels;
    shifted.grid.origin[2] += 0.5 * shifted.grid.spacing[2];
    const std::vector<std::uint32_t> chosen{3};
    const std::vector<ray> rays = testing::random_rays(ct.density.grid, 10, 1);
    const pipeline::ray_set set = pipeline::ray_set::of_rays(rays);
    CHECK_THROWS_WITH(pipeline::label_drr_job(label_channels(shifted, chosen), 1, ct.density,
                                              {&set, 1}, rays.size(), {}, {},
                                              backend_choice(backend_kind::scalar)),
                      doctest::Contains("is not the volume's (24x20x16 voxels of "));
}
