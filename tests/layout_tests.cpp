// The paper layout: closed-form addressing, the content of every unit, the entry table, limits.
#include "shell/testing/oracle_checks.hpp"
#include "shell/testing/scenes.hpp"
#include "support/custom_partitions.hpp"

#include "shell/partitioners/octree.hpp"
#include "shell/partitioners/voxels.hpp"
#include "shell/phantom.hpp"

#include <doctest/doctest.h>

#include <cstring>
#include <span>
#include <vector>

using namespace shell;

namespace {

/// Every voxel of the layer just outside a box of extent d, relative to lo.
std::vector<index3> shell_voxels(const index3& d) {
    std::vector<index3> out;
    for (int z = -1; z <= d[2]; ++z)
        for (int y = -1; y <= d[1]; ++y)
            for (int x = -1; x <= d[0]; ++x)
                if (x < 0 || y < 0 || z < 0 || x >= d[0] || y >= d[1] || z >= d[2])
                    out.push_back({x, y, z});
    return out;
}

std::uint32_t offset(const index3& r, const index3& d) {
    return shell_unit_offset(r[0], r[1], r[2], std::uint32_t(d[0]), std::uint32_t(d[1]),
                             std::uint32_t(d[2]));
}

} // namespace

TEST_CASE("shell region size is (Dx+2)(Dy+2)(Dz+2) - DxDyDz") {
    for (int x = 1; x <= 9; ++x)
        for (int y = 1; y <= 9; ++y)
            for (int z = 1; z <= 9; ++z) {
                const std::uint64_t expected =
                    std::uint64_t(x + 2) * (y + 2) * (z + 2) - std::uint64_t(x) * y * z;
                CHECK(shell_region_units(x, y, z) == expected);
                CHECK(paper_layout::region_units({x, y, z}) == expected);
            }
    CHECK(shell_region_units(2, 2, 2) == 56); // the paper's 896 bytes for a 2^3 region
}

TEST_CASE("unit offsets are a bijection onto the shell region, in faces-edges-corners order") {
    const std::vector<index3> extents{{1, 1, 1}, {2, 2, 2}, {1, 3, 2},    {5, 1, 4},
                                      {3, 4, 5}, {7, 2, 1}, {16, 16, 16}, {1, 1, 9}};
    for (const index3& d : extents) {
        CAPTURE(d);
        const std::uint32_t size = shell_region_units(d[0], d[1], d[2]);
        const std::uint32_t faces = 2 * (d[1] * d[2] + d[0] * d[2] + d[0] * d[1]);
        const std::uint32_t edges = 4 * (d[0] + d[1] + d[2]);
        std::vector<int> hits(size, 0);
        for (const index3& r : shell_voxels(d)) {
            const std::uint32_t o = offset(r, d);
            REQUIRE(o < size);
            ++hits[o];
            int outside = 0;
            for (int a = 0; a < 3; ++a) outside += (r[a] < 0 || r[a] >= d[a]);
            if (outside == 1) CHECK(o < faces);
            if (outside == 2) CHECK((o >= faces && o < faces + edges));
            if (outside == 3) CHECK(o >= faces + edges);
        }
        for (int h : hits) CHECK(h == 1);
    }
}

TEST_CASE("face units follow the documented order: x-, x+, y-, y+, z-, z+, lower axis fastest") {
    const index3 d{3, 4, 5};
    CHECK(offset({-1, 0, 0}, d) == 0);
    CHECK(offset({-1, 1, 0}, d) == 1);
    CHECK(offset({-1, 0, 1}, d) == 4);
    CHECK(offset({3, 0, 0}, d) == 20);
    CHECK(offset({0, -1, 0}, d) == 40);
    CHECK(offset({1, -1, 0}, d) == 41);
    CHECK(offset({0, -1, 1}, d) == 43);
    CHECK(offset({0, 4, 0}, d) == 55);
    CHECK(offset({0, 0, -1}, d) == 70);
    CHECK(offset({0, 1, -1}, d) == 73);
    CHECK(offset({0, 0, 5}, d) == 82);
    CHECK(offset({0, -1, -1}, d) == 94);           // first edge along x
    CHECK(offset({0, 4, -1}, d) == 97);            // the y+ z- edge along x
    CHECK(offset({-1, 0, -1}, d) == 94 + 12);      // first edge along y
    CHECK(offset({-1, -1, 0}, d) == 94 + 12 + 16); // first edge along z
    CHECK(offset({-1, -1, -1}, d) == 94 + 48);     // first corner
    CHECK(offset({3, 4, 5}, d) == 94 + 48 + 7);    // last corner
}

TEST_CASE("boxes pack into 10/11/11 bits and unpack unchanged") {
    const std::vector<box> boxes{{{0, 0, 0}, {0, 0, 0}},
                                 {{1023, 2047, 2047}, {1023, 2047, 2047}},
                                 {{5, 600, 2000}, {1000, 2046, 2047}}};
    for (const box& b : boxes) {
        const shell_box u = shell_unpack_box(shell_pack_voxel(b.lo[0], b.lo[1], b.lo[2]),
                                             shell_pack_voxel(b.hi[0], b.hi[1], b.hi[2]));
        CHECK(u.lo_x == b.lo[0]);
        CHECK(u.lo_y == b.lo[1]);
        CHECK(u.lo_z == b.lo[2]);
        CHECK(u.hi_x == b.hi[0]);
        CHECK(u.hi_y == b.hi[1]);
        CHECK(u.hi_z == b.hi[2]);
    }
}

namespace {

/// Every unit of every SR and of the entry table names the region that contains its voxel, or is
/// the out-of-scene sentinel; checked against a region map the test paints itself.
void check_units_name_their_regions(const testing::scene<>& s) {
    const auto& st = s.structure;
    const grid& g = st.grid;
    std::size_t wrong = 0;
    auto check_unit = [&](const shell_unit& u, const index3& v) {
        if (!g.contains(v)) {
            wrong += u.base != SHELL_OUTSIDE;
            return;
        }
        const std::uint32_t id = s.region_of_voxel[g.linear_index(v[0], v[1], v[2])];
        const box& b = s.parts.boxes[id];
        const shell_box ub = shell_unpack_box(u.lo, u.hi);
        wrong += !(ub.lo_x == b.lo[0] && ub.lo_y == b.lo[1] && ub.lo_z == b.lo[2] &&
                   ub.hi_x == b.hi[0] && ub.hi_y == b.hi[1] && ub.hi_z == b.hi[2] &&
                   u.base == st.bases[id] && u.attribute == density::encode(s.parts.values[id]) &&
                   b.contains(v));
    };
    std::uint64_t expected_units = paper_layout::entry_units(g.dims);
    for (std::size_t id = 0; id < st.boxes.size(); ++id) {
        const box& b = st.boxes[id];
        const index3 d = b.extent();
        CHECK(st.bases[id] == expected_units);
        expected_units += paper_layout::region_units(d);
        for (const index3& r : shell_voxels(d))
            check_unit(st.units[st.bases[id] + offset(r, d)],
                       {b.lo[0] + r[0], b.lo[1] + r[1], b.lo[2] + r[2]});
    }
    CHECK(st.units.size() == expected_units);
    for (int face = 0; face < 6; ++face) {
        const int axis = face / 2;
        box layer{{0, 0, 0}, {g.dims[0] - 1, g.dims[1] - 1, g.dims[2] - 1}};
        layer.lo[axis] = layer.hi[axis] = face % 2 ? g.dims[axis] - 1 : 0;
        for_each_voxel(layer, [&](const index3& v) {
            const std::uint32_t o =
                shell_entry_offset(face, v[0], v[1], v[2], g.dims[0], g.dims[1], g.dims[2]);
            REQUIRE(o < paper_layout::entry_units(g.dims));
            check_unit(st.units[o], v);
        });
    }
    CHECK(wrong == 0);
}

} // namespace

TEST_CASE("every shell unit names the region containing its voxel") {
    const volume<float> ct = thorax_phantom({23, 17, 11});
    SUBCASE("octree") {
        check_units_name_their_regions(testing::make_scene(
            ct, partitioners::octree(partitioners::max_deviation(40.0)).partition(ct)));
    }
    SUBCASE("guillotine") {
        check_units_name_their_regions(
            testing::make_scene(ct, test::guillotine_boxes(ct.grid, 30, 7)));
    }
    SUBCASE("pinwheel") {
        check_units_name_their_regions(testing::make_scene(ct, test::pinwheel_boxes(ct.grid)));
    }
    SUBCASE("one region") {
        check_units_name_their_regions(testing::make_scene(ct, {{{0, 0, 0}, {22, 16, 10}}}));
    }
    SUBCASE("1x1x1 grid") {
        const volume<float> one(grid{{1, 1, 1}, {1, 1, 1}, {0, 0, 0}}, 3.0f);
        check_units_name_their_regions(testing::make_scene(one, {{{0, 0, 0}, {0, 0, 0}}}));
    }
}

TEST_CASE("grids beyond the packing limit are refused with the limit in the message") {
    for (const index3 dims : {index3{1025, 1, 1}, index3{1, 2049, 1}, index3{1, 1, 2049}}) {
        const grid g{dims, {1, 1, 1}, {0, 0, 0}};
        partition<density> p{g, {{{0, 0, 0}, {dims[0] - 1, dims[1] - 1, dims[2] - 1}}}, {1.0f}};
        CHECK_THROWS_WITH_AS(build_shell(p), doctest::Contains("packing limit 1024x2048x2048"),
                             layout_error);
    }
    const grid largest{{1024, 1, 1}, {1, 1, 1}, {0, 0, 0}};
    partition<density> p{largest, {{{0, 0, 0}, {1023, 0, 0}}}, {1.0f}};
    CHECK(build_shell(p).regions() == 1);
}

TEST_CASE("a structure beyond 32-bit offsets is refused before anything is allocated") {
    // 2048 one-voxel slabs of 1024x2048: 8.6e9 units, 137 GB; the region map alone would be 17 GB.
    const grid g{{1024, 2048, 2048}, {1, 1, 1}, {0, 0, 0}};
    partition<density> p{g, {}, {}};
    for (int z = 0; z < 2048; ++z) p.boxes.push_back({{0, 0, z}, {1023, 2047, z}});
    p.values.assign(p.boxes.size(), 0.0f);
    CHECK_THROWS_WITH_AS(build_shell(p), doctest::Contains("32-bit offsets"), layout_error);
    CHECK_THROWS_WITH_AS((build_shell<density, faces_layout>(p)),
                         doctest::Contains("faces layout would need"), layout_error);
}

// ---- The faces and compressed layouts ----------------------------------------------------------

namespace {

/// The unit that names region id in a layout, spelled out here: packed corners (9/10/10 bits and
/// the face flags in the top three bits for the compressed layout), SR base, attribute.
shell_unit expected_unit(const testing::scene<>& s, std::span<const std::uint32_t> bases,
                         std::span<const std::uint32_t> flags, bool compressed, std::uint32_t id) {
    const box& b = s.parts.boxes[id];
    auto pack = [&](const index3& v, std::uint32_t high) {
        if (!compressed) return std::uint32_t(v[0] | v[1] << 10 | v[2] << 21);
        return std::uint32_t(v[0] | v[1] << 9 | v[2] << 19) | high << 29;
    };
    const std::uint32_t f = compressed ? flags[id] : 0;
    return {pack(b.lo, f & 7u), pack(b.hi, f >> 3), bases[id], density::encode(s.parts.values[id])};
}

bool same(const shell_unit& a, const shell_unit& b) {
    return a.lo == b.lo && a.hi == b.hi && a.base == b.base && a.attribute == b.attribute;
}

/// Builds the faces or compressed structure of a scene and compares every unit with the SRs the
/// test lays out itself from the documented order: per face x-, x+, y-, y+, z-, z+ the layer's
/// voxels with the lower axis fastest; for the compressed layout one unit where the whole layer is
/// one region or lies outside the grid.
template <class Layout>
void check_face_layout(const testing::scene<>& s) {
    constexpr bool compressed = std::is_same_v<Layout, compressed_layout>;
    const grid& g = s.parts.grid;
    const auto st = build_shell<density, Layout>(s.parts);
    const std::size_t regions = s.parts.boxes.size();
    auto region_at = [&](const index3& v) {
        return s.region_of_voxel[g.linear_index(v[0], v[1], v[2])];
    };

    // Flags and SR sizes first: a unit names its region's flags and base.
    std::vector<std::uint32_t> flags(regions, 0), bases(regions, 0);
    std::vector<std::vector<box>> layers(regions);
    std::uint64_t next =
        2 * (std::uint64_t(g.dims[1]) * g.dims[2] + std::uint64_t(g.dims[0]) * g.dims[2] +
             std::uint64_t(g.dims[0]) * g.dims[1]);
    std::vector<std::uint64_t> sizes(regions, 0);
    for (std::uint32_t id = 0; id < regions; ++id) {
        const box& b = s.parts.boxes[id];
        for (int face = 0; face < 6; ++face) {
            const int axis = face / 2;
            box layer = b;
            layer.lo[axis] = layer.hi[axis] = face % 2 ? b.hi[axis] + 1 : b.lo[axis] - 1;
            layers[id].push_back(layer);
            const std::uint64_t area =
                std::uint64_t(layer.extent()[0]) * layer.extent()[1] * layer.extent()[2];
            if (!compressed) {
                sizes[id] += area;
                continue;
            }
            // A layer outside the grid is one "region" too: the outside.
            auto beyond = [&](const index3& v) { return g.contains(v) ? region_at(v) : no_region; };
            bool one = true;
            for_each_voxel(layer,
                           [&](const index3& v) { one = one && beyond(v) == beyond(layer.lo); });
            if (one) flags[id] |= 1u << face;
            sizes[id] += one ? 1 : area;
        }
        bases[id] = std::uint32_t(next);
        next += sizes[id];
    }
    REQUIRE(st.units.size() == next);
    CHECK(std::equal(bases.begin(), bases.end(), st.bases.begin(), st.bases.end()));

    std::size_t wrong = 0;
    for (std::uint32_t id = 0; id < regions; ++id) {
        std::vector<shell_unit> sr;
        for (int face = 0; face < 6; ++face) {
            const box& layer = layers[id][std::size_t(face)];
            if (compressed && (flags[id] >> face & 1u)) {
                sr.push_back(g.contains(layer.lo)
                                 ? expected_unit(s, bases, flags, compressed, region_at(layer.lo))
                                 : shell_unit{0, 0, SHELL_OUTSIDE, 0});
                continue;
            }
            for_each_voxel(layer, [&](const index3& v) {
                sr.push_back(g.contains(v)
                                 ? expected_unit(s, bases, flags, compressed, region_at(v))
                                 : shell_unit{0, 0, SHELL_OUTSIDE, 0});
            });
        }
        REQUIRE(sr.size() == sizes[id]);
        for (std::size_t k = 0; k < sr.size(); ++k) wrong += !same(sr[k], st.units[bases[id] + k]);
    }
    // The entry table, in the same packing.
    for (int face = 0; face < 6; ++face) {
        const int axis = face / 2;
        box layer = grid_box(g);
        layer.lo[axis] = layer.hi[axis] = face % 2 ? g.dims[axis] - 1 : 0;
        for_each_voxel(layer, [&](const index3& v) {
            wrong += !same(st.units[shell_entry_offset(face, v[0], v[1], v[2], g.dims[0], g.dims[1],
                                                       g.dims[2])],
                           expected_unit(s, bases, flags, compressed, region_at(v)));
        });
    }
    CHECK(wrong == 0);
}

/// Unit voxels, so that the adversarial rays' edge and corner crossings are exact ties.
std::vector<testing::scene<>> layout_scenes() {
    const volume<float> ct = thorax_phantom({23, 17, 11}, {1.0, 1.0, 1.0});
    std::vector<testing::scene<>> out;
    out.push_back(testing::make_scene(
        ct, partitioners::octree(partitioners::max_deviation(40.0)).partition(ct)));
    out.push_back(testing::make_scene(ct, test::guillotine_boxes(ct.grid, 30, 7)));
    out.push_back(testing::make_scene(ct, test::pinwheel_boxes(ct.grid)));
    out.push_back(testing::make_scene(ct, {{{0, 0, 0}, {22, 16, 10}}}));
    out.push_back(testing::make_scene(ct, partitioners::voxels{}.partition(ct)));
    const volume<float> one(grid{{1, 1, 1}, {1, 1, 1}, {0, 0, 0}}, 3.0f);
    out.push_back(testing::make_scene(one, {{{0, 0, 0}, {0, 0, 0}}}));
    return out;
}

/// Region ids and intervals of a walk.
struct walked_regions {
    std::vector<std::uint32_t> ids;
    std::vector<double> t;
    walk_stats stats;
};

template <class Structure>
walked_regions walk_regions(const Structure& st, const ray& r) {
    testing::visit_recorder q;
    walked_regions out;
    out.stats = walk(st, r, q);
    for (const region_visit& v : q.visits) {
        out.ids.push_back(st.region_of_base(v.base));
        out.t.push_back(v.t_enter);
        out.t.push_back(v.t_exit);
    }
    return out;
}

} // namespace

TEST_CASE("faces and compressed layouts: every unit is where the documented order puts it") {
    for (const testing::scene<>& s : layout_scenes()) {
        CAPTURE(s.parts.boxes.size());
        check_face_layout<faces_layout>(s);
        check_face_layout<compressed_layout>(s);
    }
}

TEST_CASE("every layout visits the same regions over the same intervals as the paper layout") {
    for (const testing::scene<>& s : layout_scenes()) {
        const grid& g = s.parts.grid;
        CAPTURE(s.parts.boxes.size());
        const auto faces = build_shell<density, faces_layout>(s.parts);
        const auto compressed = build_shell<density, compressed_layout>(s.parts);
        const auto narrow = build_shell<density, narrow_layout>(s.parts);
        std::vector<ray> rays = testing::adversarial_rays(g);
        for (const ray& r : testing::random_rays(g, 300, 3)) rays.push_back(r);
        for (const ray& r : testing::inside_rays(g, 200, 4)) rays.push_back(r);
        std::size_t differ = 0, passes = 0;
        for (const ray& r : rays) {
            const walked_regions paper = walk_regions(s.structure, r);
            for (const walked_regions& other :
                 {walk_regions(faces, r), walk_regions(compressed, r), walk_regions(narrow, r)}) {
                differ += other.ids != paper.ids || other.t != paper.t;
                passes += other.stats.passes;
                CHECK(other.stats.passes <= 2 * paper.stats.regions);
            }
            CHECK(paper.stats.passes == 0);
        }
        CHECK(differ == 0);
        if (s.parts.boxes.size() > 1) CHECK(passes > 0); // the diagonals cross edges and corners
    }
}

TEST_CASE("the compressed layout saves what it claims on a real partition") {
    const volume<float> ct = thorax_phantom({64, 48, 40});
    const partition<density> parts = make_partition<density>(
        ct, partitioners::octree(partitioners::std_dev_threshold(30.0)).partition(ct));
    const auto paper = plan_shell<paper_layout>(parts);
    const auto faces = plan_shell<faces_layout>(parts);
    const auto compressed = plan_shell<compressed_layout>(parts);
    CHECK(faces.units < paper.units);
    CHECK(compressed.units < faces.units);
    CHECK(build_shell<density, compressed_layout>(parts).units.size() == compressed.units);
    // The narrow layout: the compressed cells at 4 bytes, and a 16-byte record per region.
    const auto narrow = plan_shell<narrow_layout>(parts);
    CHECK(narrow.cells == compressed.cells);
    CHECK(narrow.units == (compressed.cells + 3) / 4 + parts.boxes.size() + 1);
    CHECK(narrow.bytes() < compressed.bytes());
    CHECK(build_shell<density, narrow_layout>(parts).units.size() == narrow.units);
    MESSAGE("units per region: paper ", double(paper.units) / double(parts.boxes.size()),
            ", faces ", double(faces.units) / double(parts.boxes.size()), ", compressed ",
            double(compressed.units) / double(parts.boxes.size()), "; narrow bytes per region ",
            double(narrow.bytes()) / double(parts.boxes.size()));
}

TEST_CASE("a compressed face planned from its corners is the one planned voxel by voxel") {
    const volume<float> ct = thorax_phantom({64, 48, 40});
    const partition<density> parts = make_partition<density>(
        ct, partitioners::octree(partitioners::std_dev_threshold(30.0)).partition(ct));
    const auto plan = plan_shell<compressed_layout>(parts);
    const auto voxel_by_voxel = region_lookup(parts.grid, plan.map);
    std::size_t differ = 0, one_region = 0, many = 0;
    for (std::size_t id = 0; id < parts.boxes.size(); ++id) {
        const region_plan r = compressed_layout::plan(parts.grid, parts.boxes[id], voxel_by_voxel);
        differ += r.units != plan.regions[id].units || r.flags != plan.regions[id].flags;
        for (int face = 0; face < 6; ++face) ((r.flags >> face) & 1u ? one_region : many) += 1;
    }
    CHECK(differ == 0);
    CHECK(one_region > 0);
    CHECK(many > 0);
}

TEST_CASE("the narrow layout: each word names the record that equals the compressed unit there") {
    for (const testing::scene<>& s : layout_scenes()) {
        CAPTURE(s.parts.boxes.size());
        const auto compressed = build_shell<density, compressed_layout>(s.parts);
        const auto narrow = build_shell<density, narrow_layout>(s.parts);
        const std::size_t regions = s.parts.boxes.size();
        // The same SR positions, counted in words; the records after them, the OSU first.
        CHECK(std::equal(narrow.bases.begin(), narrow.bases.end(), compressed.bases.begin(),
                         compressed.bases.end()));
        const std::size_t cells = compressed.units.size();
        const std::size_t table = (cells + 3) / 4;
        REQUIRE(narrow.units.size() == table + 1 + regions);
        CHECK(same(narrow.units[table], shell_unit{0, 0, SHELL_OUTSIDE, 0}));
        std::size_t wrong = 0;
        for (std::size_t c = 0; c < cells; ++c) {
            std::uint32_t word;
            std::memcpy(&word, reinterpret_cast<const char*>(narrow.units.data()) + 4 * c, 4);
            wrong += word < table || word > table + regions;
            wrong += !same(narrow_layout::read_unit(narrow.units.data(), std::uint32_t(c)),
                           compressed.units[c]);
        }
        CHECK(wrong == 0);
        // The planner's view of it, with no structure built.
        CHECK(plan_shell<narrow_layout>(s.parts).bytes() == narrow.bytes());
    }
}

TEST_CASE("the compressed layout refuses grids beyond its 9/10/10-bit packing") {
    for (const index3 dims : {index3{513, 1, 1}, index3{1, 1025, 1}, index3{1, 1, 1025}}) {
        const grid g{dims, {1, 1, 1}, {0, 0, 0}};
        partition<density> p{g, {{{0, 0, 0}, {dims[0] - 1, dims[1] - 1, dims[2] - 1}}}, {1.0f}};
        CHECK_THROWS_WITH_AS((build_shell<density, compressed_layout>(p)),
                             doctest::Contains("compressed layout's packing limit 512x1024x1024"),
                             layout_error);
        CHECK_THROWS_WITH_AS((build_shell<density, narrow_layout>(p)),
                             doctest::Contains("narrow layout's packing limit 512x1024x1024"),
                             layout_error);
        CHECK(build_shell<density, faces_layout>(p).regions() == 1);
    }
    const grid largest{{512, 1024, 1}, {1, 1, 1}, {0, 0, 0}};
    partition<density> p{largest, {{{0, 0, 0}, {511, 1023, 0}}}, {1.0f}};
    const auto s = build_shell<density, compressed_layout>(p);
    // Every face on the boundary: one out-of-scene unit each.
    CHECK(s.units.size() == paper_layout::entry_units(largest.dims) + 6);
    const shell_box b = compressed_layout::unit_box(s.units[0]);
    CHECK((b.hi_x == 511 && b.hi_y == 1023 && b.hi_z == 0));
}
