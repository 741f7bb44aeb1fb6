// A fifth unit layout, added the way the library asks one to be added: its walk functions under
// its own name (shell_FUNCTION_twin, which SHELL_LAYOUT_WALK and an OpenCL program look up by
// that name), a policy beside the others', and nothing else. The builder, the scalar walk, the
// simd packets, the lists derived from a layout list and the conformance suite all take it
// without another file changing. (A built-in layout also joins shell::layouts, whose derived
// lists are shown here with a five-layout list; its C functions then ride into the OpenCL
// programs with shell_step.h.)
#include "shell/backends/scalar.hpp"
#include "shell/backends/simd.hpp"
#include "shell/partitioners/octree.hpp"
#include "shell/testing/conformance.hpp"
#include "shell/testing/simd_backend.hpp"

#include <doctest/doctest.h>

#include <limits>
#include <string>
#include <tuple>
#include <type_traits>
#include <vector>

namespace {

using namespace shell;

// The twin layout's walk functions: the paper layout's SRs, under the twin's name.
SHELL_FN shell_box shell_unit_box_twin(shell_unit u) {
    return shell_unit_box_paper(u);
}
SHELL_FN shell_u32 shell_unit_flags_twin(shell_unit u) {
    return shell_unit_flags_paper(u);
}
SHELL_FN shell_u32 shell_face_unit_twin(shell_box b, shell_u32 flags, shell_i32 face, shell_i32 rx,
                                        shell_i32 ry, shell_i32 rz) {
    return shell_face_unit_paper(b, flags, face, rx, ry, rz);
}
SHELL_FN shell_unit shell_read_unit_twin(const shell_unit* units, shell_u32 index) {
    return shell_read_unit_paper(units, index);
}
SHELL_FN int shell_one_face_twin(void) {
    return shell_one_face_paper();
}
SHELL_INT_LANES_TEMPLATE
SHELL_FN void shell_unit_corners_twin(shell_u32 lo, shell_u32 hi, shell_i32* c) {
    shell_unit_corners_paper(lo, hi, c);
}
SHELL_U32_LANES_TEMPLATE
SHELL_FN shell_u32 shell_flags_twin(shell_u32 lo, shell_u32 hi) {
    return shell_flags_paper(lo, hi);
}
SHELL_INT_LANES_TEMPLATE
SHELL_FN shell_u32 shell_exit_offset_twin(shell_u32 flags, const shell_i32* c, const shell_i32* v) {
    return shell_exit_offset_paper(flags, c, v);
}

/// The fifth layout's policy: its own id (what a scene file would record) and name.
struct twin_layout : sized_by_extent<twin_layout> {
    static constexpr int id = 4;
    static constexpr const char* name = "twin";
    static constexpr index3 max_dims = paper_layout::max_dims;
    static std::uint64_t region_units(const index3& d) { return paper_layout::region_units(d); }
    static std::array<std::uint32_t, 2> pack(const box& b, std::uint32_t flags) {
        return paper_layout::pack(b, flags);
    }
    /// Its SRs hold faces, edges and corners, as the paper's: the builder writes every unit the
    /// policy lists (with layout_base's faces only, its edge units would stay unwritten and its
    /// packets would break their step bound on the conformance suite's edge rays).
    template <class Visit>
    static void for_each_unit(const box& b, std::uint32_t flags, Visit&& visit) {
        paper_layout::for_each_unit(b, flags, visit);
    }
    SHELL_LAYOUT_WALK(twin)
};
static_assert(shell_layout<twin_layout>);

using five_layouts =
    layout_list<paper_layout, faces_layout, compressed_layout, narrow_layout, twin_layout>;

/// Packet walks on the test's own instruction set for any structure, the twin's included (the
/// library's table holds those of shell::layouts).
struct any_structure_walks {
    struct table {
        template <class Structure>
        simd::packet_walk<Structure> of() const {
            return simd::packet_walk_on<Structure, xsimd::default_arch>();
        }
    };
    static table walks() { return {}; }
};
using simd_any = testing::simd_backend_on<any_structure_walks>;

struct lossless {
    static constexpr const char* name = "octree, max deviation 0";
    static constexpr double epsilon = 0.0;
    static auto make() { return partitioners::octree(partitioners::max_deviation(0.0)); }
};
struct bounded {
    static constexpr const char* name = "octree, max deviation 40";
    static constexpr double epsilon = 40.0;
    static auto make() { return partitioners::octree(partitioners::max_deviation(40.0)); }
};

} // namespace

TEST_CASE("a fifth layout: every list derived from a layout list takes it") {
    CHECK(layout_names<five_layouts>() == "paper, faces, compressed, narrow or twin");
    CHECK(with_layout<five_layouts>("twin", [](auto l) { return decltype(l)::type::id; }) == 4);
    CHECK_THROWS_WITH_AS(with_layout<five_layouts>("twins", [](auto) {}),
                         "unknown layout twins (paper, faces, compressed, narrow or twin)",
                         std::invalid_argument);
    using packets = simd::packet_structures_of<std::tuple, five_layouts>::type;
    CHECK(std::tuple_size_v<packets> == 12);
    CHECK(std::is_same_v<std::tuple_element_t<6, packets>, shell_structure<density, twin_layout>>);
    using suite = testing::structures_over<five_layouts>::type;
    CHECK(decltype(boost::hana::size(suite{}))::value == 7);
    CHECK(std::string(testing::shell_layout_policy<twin_layout>::name) == "shell (twin)");
}

TEST_CASE("a fifth layout walks as the paper's on every CPU backend, and conforms") {
    const volume<float> v = testing::suite_volume<density>();
    const testing::scene<> s = testing::make_scene<density>(
        v, partitioners::octree(partitioners::max_deviation(40.0)).partition(v));
    const auto twin = build_shell<density, twin_layout>(s.parts);
    const auto paper = build_shell<density, paper_layout>(s.parts);
    CHECK(twin.units.size() == paper.units.size());
    std::vector<ray> rays = testing::random_rays(v.grid, 400, 3);
    for (const ray& r : testing::inside_rays(v.grid, 100, 4)) rays.push_back(r);
    CHECK(scalar::path_integrals(twin, rays) == scalar::path_integrals(paper, rays));
    const simd::resident<shell_structure<density, twin_layout>> twin_packets(
        twin, simd::packet_walk_on<shell_structure<density, twin_layout>, xsimd::default_arch>());
    CHECK(twin_packets.lanes() == xsimd::batch<float>::size);
    CHECK(twin_packets.path_integrals(rays) == simd::resident(paper).path_integrals(rays));

    using testing::combination;
    using policy = testing::shell_layout_policy<twin_layout>;
    testing::check_combination<combination<lossless, density, policy, testing::scalar_backend>>();
    testing::check_combination<combination<bounded, density, policy, testing::scalar_backend>>();
    testing::check_combination<combination<lossless, label, policy, testing::scalar_backend>>();
    testing::check_combination<combination<lossless, density, policy, simd_any>>();
    testing::check_combination<combination<bounded, density, policy, simd_any>>();
}
