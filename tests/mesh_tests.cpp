// Mesh scenes and first hits: voxelised object lists, closest and any hits on Shell and the
// Kd-rope, against brute force over all triangles and CGAL's AABB_tree, on real meshes (CGAL's
// bunny and armadillo) and adversarial ones.
#include "shell/backends/opencl.hpp"
#include "shell/backends/scalar.hpp"
#include "shell/backends/simd.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/io/mesh.hpp"
#include "shell/labels.hpp"
#include "shell/mesh.hpp"
#include "shell/partitioners/mesh_labels.hpp"
#include "shell/partitioners/mesh_voxels.hpp"
#include "shell/render.hpp"
#include "shell/shell.hpp"
#include "shell/testing/opencl_backend.hpp"
#include "support/scratch.hpp"

#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/polygon_soup_to_polygon_mesh.h>
#include <CGAL/Side_of_triangle_mesh.h>
#include <CGAL/Surface_mesh.h>

#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <map>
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

namespace {

using exact_kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using world_surface = CGAL::Surface_mesh<exact_kernel::Point_3>;

/// The mesh's triangles over `points` (one per mesh point) as CGAL's surface.
world_surface surface_of(const triangle_mesh& m, const std::vector<exact_kernel::Point_3>& points) {
    std::vector<std::array<std::size_t, 3>> faces;
    for (const auto& t : m.triangles) faces.push_back({t[0], t[1], t[2]});
    world_surface s;
    CGAL::Polygon_mesh_processing::polygon_soup_to_polygon_mesh(points, faces, s);
    return s;
}

/// The mesh as CGAL's surface in world units, for its own exact queries.
world_surface world_solid(const triangle_mesh& m) {
    std::vector<exact_kernel::Point_3> points;
    for (const vec3& p : m.points) points.emplace_back(p[0], p[1], p[2]);
    return surface_of(m, points);
}

/// A ray's exact chord through the solid (world units) and how many separate stretches it has.
struct exact_chord {
    double length = 0.0;
    int stretches = 0;
};

/// Exact chords through a closed mesh: CGAL's segment-triangle intersections cut the ray, CGAL's
/// point-in-mesh test at each piece's middle says which pieces are inside.
class exact_chords {
  public:
    explicit exact_chords(const triangle_mesh& m)
        : solid_(world_solid(m)), tree_(faces(solid_).first, faces(solid_).second, solid_),
          side_(tree_) {}

    exact_chord operator()(const ray& r) const {
        const exact_kernel::Point_3 a(r.origin[0], r.origin[1], r.origin[2]);
        const double far = r.t_max;
        const exact_kernel::Point_3 b(r.origin[0] + far * r.direction[0],
                                      r.origin[1] + far * r.direction[1],
                                      r.origin[2] + far * r.direction[2]);
        const exact_kernel::Segment_3 segment(a, b);
        std::vector<double> cuts{double(r.t_min), far};
        std::vector<tree::Intersection_and_primitive_id<exact_kernel::Segment_3>::Type> hits;
        tree_.all_intersections(segment, std::back_inserter(hits));
        const double length2 = CGAL::to_double(segment.squared_length());
        for (const auto& h : hits)
            if (const auto* p = boost::get<exact_kernel::Point_3>(&h.first))
                cuts.push_back(far *
                               std::sqrt(CGAL::to_double(CGAL::squared_distance(a, *p)) / length2));
        std::sort(cuts.begin(), cuts.end());
        const double scale = std::sqrt(double(r.direction[0]) * r.direction[0] +
                                       double(r.direction[1]) * r.direction[1] +
                                       double(r.direction[2]) * r.direction[2]);
        exact_chord out;
        bool was_inside = false;
        for (std::size_t i = 0; i + 1 < cuts.size(); ++i) {
            if (!(cuts[i + 1] > cuts[i])) continue;
            const double mid = 0.5 * (cuts[i] + cuts[i + 1]);
            const bool in = side_(exact_kernel::Point_3(r.origin[0] + mid * r.direction[0],
                                                        r.origin[1] + mid * r.direction[1],
                                                        r.origin[2] + mid * r.direction[2])) ==
                            CGAL::ON_BOUNDED_SIDE;
            if (in) out.length += (cuts[i + 1] - cuts[i]) * scale;
            out.stretches += in && !was_inside;
            was_inside = in;
        }
        return out;
    }

  private:
    using primitive = CGAL::AABB_face_graph_triangle_primitive<world_surface>;
    using tree = CGAL::AABB_tree<CGAL::AABB_traits<exact_kernel, primitive>>;
    world_surface solid_;
    tree tree_;
    CGAL::Side_of_triangle_mesh<world_surface, exact_kernel> side_;
};

/// An icosphere: the icosahedron's faces split `levels` times, the points pushed onto the sphere.
triangle_mesh icosphere(const vec3& centre, double radius, int levels) {
    const double p = (1.0 + std::sqrt(5.0)) / 2.0;
    std::vector<vec3> v{{-1, p, 0},  {1, p, 0},  {-1, -p, 0}, {1, -p, 0}, {0, -1, p},  {0, 1, p},
                        {0, -1, -p}, {0, 1, -p}, {p, 0, -1},  {p, 0, 1},  {-p, 0, -1}, {-p, 0, 1}};
    std::vector<std::array<std::uint32_t, 3>> f{
        {0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
        {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
        {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
    for (int l = 0; l < levels; ++l) {
        std::map<std::pair<std::uint32_t, std::uint32_t>, std::uint32_t> middle;
        auto mid = [&](std::uint32_t a, std::uint32_t b) {
            const auto key = std::minmax(a, b);
            auto [at, added] = middle.try_emplace(key, std::uint32_t(v.size()));
            if (added)
                v.push_back(
                    {(v[a][0] + v[b][0]) / 2, (v[a][1] + v[b][1]) / 2, (v[a][2] + v[b][2]) / 2});
            return at->second;
        };
        std::vector<std::array<std::uint32_t, 3>> next;
        for (const auto& t : f) {
            const std::uint32_t a = mid(t[0], t[1]), b = mid(t[1], t[2]), c = mid(t[2], t[0]);
            next.insert(next.end(), {{t[0], a, c}, {t[1], b, a}, {t[2], c, b}, {a, b, c}});
        }
        f = std::move(next);
    }
    triangle_mesh m;
    for (const vec3& q : v) {
        const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
        m.points.push_back({centre[0] + radius * q[0] / n, centre[1] + radius * q[1] / n,
                            centre[2] + radius * q[2] / n});
    }
    m.triangles = std::move(f);
    return m;
}

/// The mesh's label map on grid g: 1 inside, 0 outside.
volume<float> mesh_labels(const triangle_mesh& m, const grid& g) {
    const std::vector<std::uint8_t> in = partitioners::inside_voxels(m, g);
    volume<float> out(g, 0.0f);
    std::copy(in.begin(), in.end(), out.values.begin());
    return out;
}

/// Per ray, its chord length through the label map's label 1 (the mesh), by the label DDA.
std::vector<float> mask_lengths(const volume<float>& labels, std::span<const ray> rays) {
    const std::vector<std::uint32_t> one{1};
    return scalar::label_lengths(build_dda<label>(label_channels(labels, one)), rays, 1);
}

} // namespace

TEST_CASE("a closed mesh as labels: each voxel is CGAL's inside test of its centre") {
    // The voxels no triangle touches are classified a connected set at a time: against CGAL's
    // test of every voxel centre on its own, on a sphere, the bunny and a cube off the lattice.
    std::vector<std::pair<std::string, triangle_mesh>> meshes{
        {"icosphere", icosphere({1.0, -2.0, 0.5}, 7.3, 3)},
        {"bunny", io::read_mesh(mesh_dir + "/bunny00.off")},
        {"cube", lattice_cube(-1.3, 2.45)}};
    for (const auto& [name, m] : meshes) {
        CAPTURE(name);
        const grid g = mesh_grid(m, 36);
        const std::vector<std::uint8_t> in = partitioners::inside_voxels(m, g);
        // CGAL's own test, in index space on the float points the voxeliser sees.
        std::vector<exact_kernel::Point_3> points;
        for (const vec3& p : m.points) {
            const vec3 q = g.world_to_index(p);
            points.emplace_back(double(float(q[0])), double(float(q[1])), double(float(q[2])));
        }
        const world_surface index_solid = surface_of(m, points);
        const CGAL::Side_of_triangle_mesh<world_surface, exact_kernel> side(index_solid);
        std::size_t inside = 0, differ = 0;
        for (int z = 0; z < g.dims[2]; ++z)
            for (int y = 0; y < g.dims[1]; ++y)
                for (int x = 0; x < g.dims[0]; ++x) {
                    const bool expected = side(exact_kernel::Point_3(x + 0.5, y + 0.5, z + 0.5)) !=
                                          CGAL::ON_UNBOUNDED_SIDE;
                    differ += expected != bool(in[g.linear_index(x, y, z)]);
                    inside += expected;
                }
        CHECK(differ == 0);
        CHECK(inside > g.voxel_count() / 20);
    }
    // The cube's inside is known in closed form: voxel centres within [-1.3, 2.45] on each axis.
    const triangle_mesh cube = lattice_cube(-1.3, 2.45);
    const grid g = mesh_grid(cube, 36);
    const std::vector<std::uint8_t> in = partitioners::inside_voxels(cube, g);
    std::size_t wrong = 0;
    for (int z = 0; z < g.dims[2]; ++z)
        for (int y = 0; y < g.dims[1]; ++y)
            for (int x = 0; x < g.dims[0]; ++x) {
                const vec3 c = g.index_to_world({x + 0.5, y + 0.5, z + 0.5});
                bool expected = true;
                for (int a = 0; a < 3; ++a) expected = expected && c[a] >= -1.3 && c[a] <= 2.45;
                wrong += expected != bool(in[g.linear_index(x, y, z)]);
            }
    CHECK(wrong == 0);

    // What has no inside is refused.
    triangle_mesh open = cube;
    open.triangles.pop_back();
    CHECK_THROWS_WITH(partitioners::inside_voxels(open, g), doctest::Contains("not closed"));
}

TEST_CASE("a closed mesh's projected masks: within a voxel per stretch of CGAL's exact chords") {
    // Along lattice lines through voxel centres the mask counts the centres inside: each of the
    // ray's stretches through the mesh (CGAL's exact chord) holds its length / h centres, give
    // or take one. Oblique rays: the error shrinks with the voxel size.
    const triangle_mesh bunny = io::read_mesh(mesh_dir + "/bunny00.off");
    const exact_chords chord_of(bunny);
    const grid g = mesh_grid(bunny, 48);
    const volume<float> labels = mesh_labels(bunny, g);
    const double h = g.spacing[0];
    std::vector<ray> lines;
    for (int a = 0; a < 3; ++a) {
        const int b = (a + 1) % 3, c = (a + 2) % 3;
        for (int i = 0; i < g.dims[b]; i += 3)
            for (int j = 0; j < g.dims[c]; j += 3) {
                vec3 from{}, to{};
                from[a] = -1.0;
                to[a] = g.dims[a] + 1.0;
                from[b] = to[b] = i + 0.5;
                from[c] = to[c] = j + 0.5;
                const vec3 o = g.index_to_world(from), e = g.index_to_world(to);
                ray r;
                for (int k = 0; k < 3; ++k) {
                    r.origin[k] = float(o[k]);
                    r.direction[k] = float(e[k] - o[k]);
                }
                r.t_min = 0.0f;
                r.t_max = 1.0f;
                lines.push_back(r);
            }
    }
    const std::vector<float> along = mask_lengths(labels, lines);
    std::size_t crossing = 0, beyond = 0;
    for (std::size_t i = 0; i < lines.size(); ++i) {
        const exact_chord e = chord_of(lines[i]);
        crossing += e.stretches > 0;
        if (std::fabs(along[i] - e.length) > h * e.stretches + 1e-4 * (1.0 + e.length) &&
            ++beyond <= 5)
            MESSAGE("line ", i, ": mask ", along[i], " mm, CGAL's chord ", e.length, " mm in ",
                    e.stretches, " stretches, voxel ", h, " mm");
    }
    CHECK(beyond == 0);
    CHECK(crossing > lines.size() / 4);

    // Oblique rays: the mean error per stretch, in voxels, at two resolutions.
    std::mt19937 rng(3);
    std::normal_distribution<double> normal;
    const auto b = mesh_bounds(bunny);
    const vec3 mid{(b[0][0] + b[1][0]) / 2, (b[0][1] + b[1][1]) / 2, (b[0][2] + b[1][2]) / 2};
    const double radius = diagonal(bunny);
    std::vector<ray> rays;
    std::uniform_real_distribution<double> u(-0.35, 0.35);
    for (int i = 0; i < 400; ++i) {
        vec3 d{normal(rng), normal(rng), normal(rng)};
        const double n = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        ray r;
        for (int k = 0; k < 3; ++k) {
            const double target = mid[k] + u(rng) * radius;
            r.origin[k] = float(target - radius * d[k] / n);
            r.direction[k] = float(2.0 * radius * d[k] / n);
        }
        r.t_min = 0.0f;
        r.t_max = 1.0f;
        rays.push_back(r);
    }
    std::vector<exact_chord> exact;
    for (const ray& r : rays) exact.push_back(chord_of(r));
    double errors[2];
    for (int level = 0; level < 2; ++level) {
        const grid fine = mesh_grid(bunny, level == 0 ? 24 : 48);
        const std::vector<float> masks = mask_lengths(mesh_labels(bunny, fine), rays);
        double sum = 0.0;
        std::size_t stretches = 0;
        for (std::size_t i = 0; i < rays.size(); ++i) {
            sum += std::fabs(masks[i] - exact[i].length);
            stretches += std::size_t(exact[i].stretches);
        }
        errors[level] = sum / double(stretches) / fine.spacing[0];
        MESSAGE("resolution ", level == 0 ? 24 : 48, ": mean |mask - CGAL's chord| per stretch ",
                errors[level], " voxels over ", stretches, " stretches");
        CHECK(stretches > 150);
        CHECK(errors[level] < 1.0);
    }
}
