// Mesh scenes and first hits: voxelised object lists, closest and any hits on Shell and the
// Kd-rope, against brute force over all triangles and CGAL's AABB_tree, on real meshes (CGAL's
// bunny and armadillo) and adversarial ones.
#include "shell/backends/opencl.hpp"
#include "shell/backends/scalar.hpp"
#include "shell/backends/simd.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/io/mesh.hpp"
#include "shell/mesh.hpp"
#include "shell/partitioners/mesh_voxels.hpp"
#include "shell/render.hpp"
#include "shell/shell.hpp"
#include "shell/testing/opencl_backend.hpp"
#include "support/scratch.hpp"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <random>
#include <string>
#include <vector>

using namespace shell;

namespace {

const std::string mesh_dir = SHELL_MESH_DIR;

/// Two hits agree: both miss, or both hit at the same t (float rounding of a world distance)
/// with the same triangle, or another triangle hit at that t (a shared edge or vertex, or a
/// triangle overlapping it).
bool same_hit(const hit& a, const hit& b, double scale) {
    if (a.found() != b.found()) return false;
    if (!a.found()) return true;
    return std::fabs(double(a.t) - double(b.t)) <= 1e-5 * scale;
}

struct traced_mesh {
    partitioners::voxelized_mesh vm;
    shell_structure<object_list> shell;
    kdrope_structure<object_list> kdrope;
};

traced_mesh trace_ready(const triangle_mesh& m, int resolution) {
    partitioners::voxelized_mesh vm = partitioners::voxelize_mesh(m, resolution);
    auto shell = build_shell(vm.parts);
    auto kd = build_kdrope(vm.parts, vm.tree);
    return {std::move(vm), std::move(shell), std::move(kd)};
}

/// Each walk's hits of the rays: Shell and the Kd-rope on the scalar backend and on the OpenCL
/// device of the test run.
std::vector<std::pair<std::string, std::vector<hit>>>
every_walk(const traced_mesh& t, std::span<const ray> rays, bool any) {
    const mesh_scene& scene = t.vm.scene;
    std::vector<std::pair<std::string, std::vector<hit>>> out;
    auto scalar_hits = [&](const auto& structure) {
        return any ? scalar::trace(structure, rays, any_hit(scene))
                   : scalar::trace(structure, rays, closest_hit(scene));
    };
    out.emplace_back("shell (scalar)", scalar_hits(t.shell));
    out.emplace_back("kd-rope (scalar)", scalar_hits(t.kdrope));
    // The simd backend walks first hits ray by ray over its float records.
    auto simd_hits = [&](const auto& structure) {
        return simd::resident<std::decay_t<decltype(structure)>>(structure).first_hits(rays, scene,
                                                                                       any);
    };
    out.emplace_back("shell (simd)", simd_hits(t.shell));
    out.emplace_back("kd-rope (simd)", simd_hits(t.kdrope));
    opencl::context& device = testing::opencl_backend::device();
    const opencl::device_mesh mesh = device.upload_mesh(scene);
    out.emplace_back("shell (opencl)", device.upload(t.shell).first_hits(rays, mesh, any));
    out.emplace_back("kd-rope (opencl)", device.upload(t.kdrope).first_hits(rays, mesh, any));
    return out;
}

/// Checks every walk's closest hits of the rays against brute force, and that its any hits find
/// a hit, within the ray's range, exactly where brute force does; returns brute force's hits.
std::vector<hit> check_every_walk(const traced_mesh& t, std::span<const ray> rays, double scale) {
    std::vector<hit> brute;
    for (const ray& r : rays) brute.push_back(brute_force_hit(t.vm.scene, r));
    for (const auto& [walk, closest] : every_walk(t, rays, false)) {
        CAPTURE(walk);
        for (std::size_t i = 0; i < rays.size(); ++i) CHECK(same_hit(closest[i], brute[i], scale));
    }
    for (const auto& [walk, any] : every_walk(t, rays, true)) {
        CAPTURE(walk);
        for (std::size_t i = 0; i < rays.size(); ++i) {
            CHECK(any[i].found() == brute[i].found());
            if (any[i].found()) {
                CHECK(any[i].t >= rays[i].t_min);
                CHECK(any[i].t <= rays[i].t_max);
            }
        }
    }
    return brute;
}

double diagonal(const triangle_mesh& m) {
    const auto b = mesh_bounds(m);
    return std::hypot(b[1][0] - b[0][0], b[1][1] - b[0][1], b[1][2] - b[0][2]);
}

/// A closed cube of 12 triangles whose corners lie on the grid's voxel corners, so that edges and
/// vertices sit on lattice planes, lines and points of the walk.
triangle_mesh lattice_cube(double lo, double hi) {
    triangle_mesh m;
    for (int i = 0; i < 8; ++i)
        m.points.push_back({i & 1 ? hi : lo, i & 2 ? hi : lo, i & 4 ? hi : lo});
    const std::uint32_t faces[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                                       {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    for (const auto& f : faces) {
        m.triangles.push_back({f[0], f[1], f[2]});
        m.triangles.push_back({f[0], f[2], f[3]});
    }
    return m;
}

} // namespace

TEST_CASE("mesh voxels list the triangles of exactly the faces their closed boxes touch") {
    const triangle_mesh cube = lattice_cube(-1.0, 1.0);
    const partitioners::voxelized_mesh vm = partitioners::voxelize_mesh(cube, 8);
    const grid& g = vm.scene.grid;
    // 8 voxels over the cube and a margin voxel on every side: the faces lie on the index-space
    // planes 1 and 9, and the voxels on both sides of a face touch it.
    REQUIRE(g.dims == index3{10, 10, 10});
    CHECK(vm.scene.lists.list(0).empty());
    const int face_axis[6] = {2, 2, 1, 1, 0, 0};
    const int face_plane[6] = {1, 9, 1, 9, 1, 9};
    std::size_t listed = 0;
    for (std::size_t r = 0; r < vm.parts.regions(); ++r)
        for_each_voxel(vm.parts.boxes[r], [&](const index3& v) {
            const auto list = vm.scene.lists.list(vm.parts.values[r]);
            bool touched[6], has[6] = {};
            for (int f = 0; f < 6; ++f) {
                const int at = v[face_axis[f]];
                touched[f] = at == face_plane[f] - 1 || at == face_plane[f];
            }
            for (std::uint32_t id : list) {
                CHECK(touched[id / 2]);
                has[id / 2] = true;
            }
            for (int f = 0; f < 6; ++f) CHECK(has[f] == touched[f]);
            listed += !list.empty();
        });
    CHECK(listed == 10 * 10 * 10 - 6 * 6 * 6);
}

TEST_CASE("closest hits on a lattice cube: rays through its edges and corners never miss") {
    const triangle_mesh cube = lattice_cube(-1.0, 1.0);
    const traced_mesh t = trace_ready(cube, 8);
    // Targets on the surface: every corner, points along every edge (on voxel corners and
    // between them) and on faces, all multiples of 1/16 (exact in float and in index space).
    std::vector<vec3> targets;
    for (const vec3& p : cube.points) targets.push_back(p);
    for (int axis = 0; axis < 3; ++axis)
        for (double a : {-1.0, 1.0})
            for (double b : {-1.0, 0.3125, 1.0})
                for (double s = -1.0; s <= 1.0; s += 0.0625) {
                    vec3 p;
                    p[axis] = s;
                    p[(axis + 1) % 3] = a;
                    p[(axis + 2) % 3] = b;
                    targets.push_back(p);
                }
    // Directions of eighths (axis-aligned, diagonal and skew) and origins p - 4 d, all exact, so
    // that each ray passes exactly through its target at t = 4. A ray is kept where it enters
    // the cube at the target: it goes against the outward normal of a face through the target
    // and along no other (it may slide along a face, d . n = 0).
    std::mt19937 rng(7);
    std::uniform_int_distribution<int> eighth(-8, 8);
    std::vector<ray> rays;
    for (const vec3& p : targets)
        for (int k = 0; k < 40; ++k) {
            vec3 d{double(eighth(rng)), double(eighth(rng)), double(eighth(rng))};
            if (k < 6) d = {0, 0, 0}, d[k / 2] = k % 2 ? 1.0 : -1.0;
            bool enters = false, leaves = false;
            for (int a = 0; a < 3; ++a) {
                if (std::fabs(p[a]) != 1.0) continue;
                const double along_normal = d[a] * p[a];
                enters = enters || along_normal < 0;
                leaves = leaves || along_normal > 0;
            }
            if (!enters || leaves) continue;
            ray r;
            for (int a = 0; a < 3; ++a) {
                r.direction[a] = float(d[a] / 8.0);
                r.origin[a] = float(p[a] - 4.0 * d[a] / 8.0);
            }
            rays.push_back(r);
        }
    REQUIRE(rays.size() > 2000);
    std::size_t misses = 0;
    for (std::size_t i = 0; i < rays.size(); ++i) {
        const hit brute = brute_force_hit(t.vm.scene, rays[i]);
        misses += !brute.found();
        CHECK(brute.t == doctest::Approx(4.0).epsilon(1e-6));
    }
    for (const auto& [walk, hits] : every_walk(t, rays, false)) {
        CAPTURE(walk);
        std::size_t walk_misses = 0;
        for (std::size_t i = 0; i < rays.size(); ++i) {
            CAPTURE(i);
            walk_misses += !hits[i].found();
            CHECK(hits[i].t == doctest::Approx(4.0).epsilon(1e-6));
        }
        CHECK(walk_misses == 0);
    }
    CHECK(misses == 0);
}

TEST_CASE("any hit agrees with the closest hit for every t range, rays inside and outside") {
    const triangle_mesh cube = lattice_cube(-1.0, 1.0);
    const traced_mesh t = trace_ready(cube, 6);
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> pos(-3.0, 3.0), dir(-1.0, 1.0), len(0.0, 4.0);
    std::vector<ray> rays(4000);
    for (ray& r : rays) {
        for (int a = 0; a < 3; ++a) {
            r.origin[a] = float(pos(rng));
            r.direction[a] = float(dir(rng));
        }
        r.t_min = float(len(rng) * 0.25);
        r.t_max = float(r.t_min + len(rng));
    }
    const std::vector<hit> brute = check_every_walk(t, rays, 10.0);
    std::size_t found = 0;
    for (const hit& h : brute) found += h.found();
    CHECK(found > 100); // both outcomes are exercised
    CHECK(found < rays.size() - 100);
}

TEST_CASE("the mailbox skips only triangles this ray has tested: a long ramp and posts that wrap") {
    // A ramp (two triangles, ids 0 and 17, in the plane z = 0.02 x) under a row of 36 small
    // upright posts (the other ids). A ray along x at y = 0.1, z = 0.15 runs through a row of
    // voxels that all list the ramp, the posts splitting them into regions, and passes every post;
    // it hits the ramp's second triangle only at x = 7.5, regions after it was first tested. Post 1
    // takes the ramp's mailbox slot (17 mod 16) first and 36 posts wrap the 16 slots, so a mailbox
    // that matched slots, or kept only hits inside the region tested, would lose the ramp.
    triangle_mesh m;
    m.points = {{0, -1, 0}, {10, -1, 0.2}, {10, 1, 0.2}, {0, 1, 0}};
    for (int k = 0; k < 36; ++k) {
        const double x = 0.3 + 0.25 * k;
        const auto first = std::uint32_t(m.points.size());
        m.points.insert(m.points.end(), {{x, 0.15, 0.05}, {x, 0.2, 0.05}, {x, 0.2, 0.24}});
        if (m.triangles.size() == 17) m.triangles.push_back({0, 1, 2});
        m.triangles.push_back({first, first + 1, first + 2});
        if (m.triangles.size() == 1) m.triangles.insert(m.triangles.begin(), {0, 2, 3});
    }
    REQUIRE(m.triangles.size() == 38);
    REQUIRE(m.triangles[17] == std::array<std::uint32_t, 3>{0, 1, 2});
    const traced_mesh t = trace_ready(m, 40);
    const grid& g = t.vm.scene.grid;
    ray along;
    along.origin = {-0.5f, 0.1f, 0.15f};
    along.direction = {1.0f, 0.0f, 0.0f};
    closest_hit q(t.vm.scene);
    walk(t.shell, along, q);
    const hit ramp = q.result(along);
    REQUIRE(ramp.found());
    CHECK(ramp.triangle == 17);
    CHECK(ramp.t == doctest::Approx(8.0));
    std::size_t listing_ramp = 0, entries = 0;
    const auto crossed = scalar::trace(t.shell, std::span(&along, 1),
                                       region_list<shell_structure<object_list>>{t.shell});
    for (const region_segment& s : crossed[0]) {
        if (s.t_enter > ramp.t) break;
        const auto list = t.vm.scene.lists.list(s.attribute);
        entries += list.size();
        listing_ramp += std::find(list.begin(), list.end(), 17u) != list.end();
    }
    CHECK(listing_ramp >= 3);
    CHECK(q.state.seen.tests < entries);
    // The ray itself on every backend and walk, rays along the voxel planes of y and z through
    // the posts and the ramp, and rays from every side.
    std::vector<ray> rays{along};
    for (int j = 0; j <= g.dims[1]; ++j)
        for (int k = 0; k <= g.dims[2]; ++k) {
            const vec3 w = g.index_to_world({0.0, double(j), double(k)});
            ray r = along;
            r.origin = {-0.5f, float(w[1]), float(w[2])};
            rays.push_back(r);
            r.origin[0] = 10.5f;
            r.direction = {-1.0f, 0.0f, 0.0f};
            rays.push_back(r);
        }
    std::mt19937 rng(18);
    std::uniform_real_distribution<double> pos(-0.5, 10.5), dir(-1.0, 1.0);
    for (int i = 0; i < 2000; ++i) {
        ray r;
        r.origin = {float(pos(rng)), float(pos(rng) * 0.2 - 1.0), float(pos(rng) * 0.05)};
        r.direction = {float(dir(rng)), float(dir(rng)), float(dir(rng) * 0.1)};
        rays.push_back(r);
    }
    const std::vector<hit> brute = check_every_walk(t, rays, diagonal(m));
    CHECK(brute[0].triangle == 17);
}

TEST_CASE("a ray missing the grid, one stopped before the surface, one starting on it") {
    const triangle_mesh cube = lattice_cube(-1.0, 1.0);
    const traced_mesh t = trace_ready(cube, 4);
    ray miss;
    miss.origin = {5.0f, 5.0f, 5.0f};
    miss.direction = {1.0f, 0.0f, 0.0f};
    ray short_of;
    short_of.origin = {-4.0f, 0.1f, 0.2f};
    short_of.direction = {1.0f, 0.0f, 0.0f};
    short_of.t_max = 2.5f;
    ray reaching = short_of;
    reaching.t_max = 3.0f; // the face x = -1 at t = 3: t_max is inclusive
    ray from_face;
    from_face.origin = {-1.0f, 0.3f, 0.4f};
    from_face.direction = {1.0f, 0.0f, 0.0f};
    const std::vector<ray> rays{miss, short_of, reaching, from_face};
    for (const auto& [walk, hits] : every_walk(t, rays, false)) {
        CAPTURE(walk);
        CHECK_FALSE(hits[0].found());
        CHECK_FALSE(hits[1].found());
        REQUIRE(hits[2].found());
        CHECK(hits[2].t == doctest::Approx(3.0));
        REQUIRE(hits[3].found());
        CHECK(hits[3].t == 0.0f);
    }
}

TEST_CASE("degenerate meshes: one triangle, a flat mesh, a sliver, and refusals") {
    triangle_mesh flat;
    flat.points = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}, {2, 2, 0}};
    flat.triangles = {{0, 1, 2}, {1, 3, 2}, {0, 3, 4}}; // the last one has zero area
    const traced_mesh t = trace_ready(flat, 5);
    CHECK(t.vm.scene.grid.dims[2] == 2);
    ray down;
    down.origin = {0.5f, 0.5f, 1.0f};
    down.direction = {0.0f, 0.0f, -1.0f};
    ray along_sliver = down;
    along_sliver.origin = {1.5f, 1.5f, 1.0f};
    const std::vector<ray> rays{down, along_sliver};
    const auto hits = scalar::trace(t.shell, rays, closest_hit(t.vm.scene));
    REQUIRE(hits[0].found());
    CHECK(hits[0].t == doctest::Approx(1.0));
    CHECK(hits[0].triangle < 2);
    CHECK_FALSE(hits[1].found());

    triangle_mesh none;
    CHECK_THROWS_WITH_AS(partitioners::voxelize_mesh(none, 8), "the mesh has no triangles",
                         std::invalid_argument);
    triangle_mesh bad_index = flat;
    bad_index.triangles.push_back({0, 1, 9});
    CHECK_THROWS_AS(partitioners::voxelize_mesh(bad_index, 8), std::invalid_argument);
    CHECK_THROWS_AS(partitioners::voxelize_mesh(flat, 0), std::invalid_argument);
    triangle_mesh point;
    point.points = {{1, 1, 1}};
    point.triangles = {{0, 0, 0}};
    CHECK_THROWS_WITH_AS(partitioners::voxelize_mesh(point, 8), "the mesh's points all coincide",
                         std::invalid_argument);
}

TEST_CASE("mesh files: CGAL's formats read, bad ones refused with the file's name") {
    const triangle_mesh bunny = io::read_mesh(mesh_dir + "/bunny00.off");
    CHECK(bunny.points.size() == 37706);
    CHECK(bunny.triangles.size() == 75408);
    const auto file = [](const std::string& name) {
        return test::scratch_file("shell-mesh-tests", name).string();
    };
    std::ofstream(file("quad.obj")) << "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n";
    std::ofstream(file("garbage.off")) << "OFF\n3 1 0\n0 0 0\n1 0\n";
    std::ofstream(file("out_of_range.off")) << "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n";
    std::ofstream(file("no_faces.off")) << "OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n";
    std::ofstream(file("mesh.txt")) << "nothing";
    // CGAL converts these corner entries from double to an index unchecked (undefined behaviour).
    std::ofstream(file("huge_index.off")) << "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 4.4e57\n";
    std::ofstream(file("negative_index.off")) << "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 -2 1\n";
    std::ofstream(file("huge_count.off")) << "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n-1e30 0 1 2\n";
    std::ofstream(file("split_counts.off")) << "OFF\n3 1\n0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    std::ofstream(file("dimensional.off")) << "nOFF\n3\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    CHECK(io::read_mesh(file("quad.obj")).triangles.size() == 2);
    // Comments, blank lines, counts after the keyword, negative coordinates and a face colour.
    std::ofstream(file("commented.off"))
        << "# a triangle\nOFF 3 1 0 # counts\n\n-1 0 0\n  # between\n1 0 0\n0 -1 0\n"
        << "3 0 1 2 255 0 0 # red\n";
    CHECK(io::read_mesh(file("commented.off")).triangles.size() == 1);
    for (const char* name : {"garbage.off", "out_of_range.off", "no_faces.off", "mesh.txt",
                             "missing.off", "huge_index.off", "negative_index.off",
                             "huge_count.off", "split_counts.off", "dimensional.off"}) {
        CAPTURE(name);
        try {
            io::read_mesh(file(name));
            FAIL("read");
        } catch (const io::io_error& e) {
            CHECK(std::string(e.what()).find(name) != std::string::npos);
        }
    }
}

namespace {

/// Every pixel of a size x size image of the mesh, seen from `from`, on every walk: the first hit
/// equals CGAL's AABB_tree first intersection, and on every 7th pixel brute force.
void check_against_cgal(const std::string& file, int resolution, int size, const vec3& from) {
    const triangle_mesh bunny = io::read_mesh(mesh_dir + "/" + file);
    const traced_mesh t = trace_ready(bunny, resolution);
    const camera cam = framing(mesh_bounds(bunny), from, {0, 1, 0}, size, size);
    const std::vector<ray> rays = primary_rays(cam);
    const auto walks = every_walk(t, rays, false);

    using K = CGAL::Exact_predicates_inexact_constructions_kernel;
    std::vector<K::Triangle_3> triangles;
    for (const auto& tri : bunny.triangles) {
        auto p = [&](std::uint32_t i) {
            return K::Point_3(bunny.points[i][0], bunny.points[i][1], bunny.points[i][2]);
        };
        triangles.emplace_back(p(tri[0]), p(tri[1]), p(tri[2]));
    }
    using primitive = CGAL::AABB_triangle_primitive<K, std::vector<K::Triangle_3>::iterator>;
    CGAL::AABB_tree<CGAL::AABB_traits<K, primitive>> tree(triangles.begin(), triangles.end());
    const double scale = diagonal(bunny);
    std::size_t hits = 0, same_triangle = 0;
    for (std::size_t i = 0; i < rays.size(); ++i) {
        const ray& r = rays[i];
        const K::Ray_3 query({r.origin[0], r.origin[1], r.origin[2]},
                             K::Vector_3(r.direction[0], r.direction[1], r.direction[2]));
        const auto first = tree.first_intersection(query);
        hit cgal;
        if (first) {
            K::Point_3 p;
            if (const auto* point = boost::get<K::Point_3>(&first->first))
                p = *point;
            else // the ray lies in the triangle's plane: it enters at the segment's near end
                p = boost::get<K::Segment_3>(first->first).source();
            cgal.triangle = std::uint32_t(first->second - triangles.begin());
            cgal.t = float(std::sqrt(CGAL::squared_distance(query.source(), p)));
        }
        CAPTURE(i);
        for (const auto& [walk, found] : walks) {
            CAPTURE(walk);
            CHECK(same_hit(found[i], cgal, scale));
            same_triangle += found[i].triangle == cgal.triangle;
        }
        hits += cgal.found();
        if (i % 7 == 0) {
            CHECK(same_hit(walks[0].second[i], brute_force_hit(t.vm.scene, r), scale));
        }
    }
    // Where the triangles differ the two hit within rounding of a shared edge or vertex.
    CHECK(double(same_triangle) >= 0.999 * double(walks.size() * rays.size()));
    CHECK(hits > rays.size() / 10); // the mesh fills a good part of the image
}

} // namespace

TEST_CASE("bunny: every pixel's first hit equals brute force and CGAL's AABB_tree") {
    check_against_cgal("bunny00.off", 64, 96, {0.3, 0.2, 1.0});
}

TEST_CASE("armadillo, from behind and finer: every pixel's first hit equals CGAL's AABB_tree") {
    check_against_cgal("armadillo.off", 100, 80, {-0.2, 0.4, -1.0});
}
