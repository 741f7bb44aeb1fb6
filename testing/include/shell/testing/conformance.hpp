/// The conformance suite: one doctest template test over the product partitioner x attribute x
/// structure x backend, enumerated with Boost.Hana. Every combination must agree with the exact
/// oracle (within the partitioner's error bound) and with Shell on the same partition.
///
/// Run it on your own partitioner (include this header in one test source):
///
///     struct my_policy {
///         static constexpr const char* name = "my boxes";
///         static constexpr double epsilon = 0.0; // 0: lossless; infinity: no bound to check
///         static my_partitioner make() { return {}; }
///     };
///     TEST_CASE_TEMPLATE_APPLY(shell_conformance, shell::testing::conformance_suite<my_policy>);
#pragma once

#include "shell/baselines/dda.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/phantom.hpp"
#include "shell/split_tree.hpp"
#include "shell/testing/oracle_checks.hpp"

#include <boost/hana.hpp>
#include <doctest/doctest.h>

#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <optional>
#include <tuple>
#include <vector>

namespace shell::testing {

/// What the suite needs of a partitioner policy.
template <class P>
concept partitioner_policy = requires {
    { P::name } -> std::convertible_to<const char*>;
    { P::epsilon } -> std::convertible_to<double>;
    P::make();
}
&&partitioner<decltype(P::make())>;

namespace detail {
/// "shell" for the paper layout, "shell (NAME)" for another.
template <shell_layout L>
constexpr std::array<char, 32> shell_policy_name() {
    std::array<char, 32> out{};
    std::size_t k = 0;
    const auto put = [&](const char* text) {
        for (; *text; ++text) out[k++] = *text;
    };
    put("shell");
    if (L::id != SHELL_LAYOUT_PAPER) {
        put(" (");
        put(L::name);
        put(")");
    }
    return out;
}
} // namespace detail

/// Structure policies: each builds its structure over a scene's partition (nullopt where it
/// cannot serve it: the Kd-rope needs a split tree).
template <shell_layout L>
struct shell_layout_policy {
    static constexpr std::array<char, 32> name_text = detail::shell_policy_name<L>();
    static constexpr const char* name = name_text.data();
    template <attribute A>
    static std::optional<shell_structure<A, L>> build(const scene<A>& s) {
        if constexpr (std::is_same_v<L, paper_layout>)
            return s.structure;
        else
            return build_shell<A, L>(s.parts);
    }
};
using shell_policy = shell_layout_policy<paper_layout>;
struct kdrope_policy {
    static constexpr const char* name = "kd-rope";
    template <attribute A>
    static std::optional<kdrope_structure<A>> build(const scene<A>& s) {
        if (!s.tree) return std::nullopt;
        return build_kdrope(s.parts, *s.tree);
    }
};
struct dda_policy {
    static constexpr const char* name = "3d-dda";
    template <attribute A>
    static std::optional<dda_structure<A>> build(const scene<A>& s) {
        return build_dda<A>(s.piecewise);
    }
};

/// The volume each attribute is tried on: the noisy thorax (HU) for densities, its tissue
/// classes for labels. Odd, non-power-of-two sizes on purpose.
template <attribute A>
volume<float> suite_volume() {
    volume<float> v = thorax_phantom({37, 29, 23});
    if constexpr (std::is_same_v<A, label>) {
        const volume<float> clean = thorax_phantom({37, 29, 23}, {1.953, 1.953, 2.5}, 0.0);
        for (std::size_t i = 0; i < v.values.size(); ++i)
            v.values[i] =
                clean.values[i] < -500.0f ? 0.0f : (clean.values[i] < 100.0f ? 1.0f : 2.0f);
    }
    return v;
}

template <class Partitioner, class Attribute, class Structure, class Backend>
struct combination {
    using partitioner = Partitioner;
    using attribute = Attribute;
    using structure = Structure;
    using backend = Backend;
};

namespace detail {
namespace hana = boost::hana;

/// A label needs uniform regions: lossy partitioners are tried with densities only.
template <class P, class A>
constexpr bool meaningful = P::epsilon == 0.0 || !std::is_same_v<A, label>;

template <class Partitioners, class Attributes, class Structures, class Backends>
constexpr auto combinations() {
    const auto product = hana::cartesian_product(
        hana::make_tuple(Partitioners{}, Attributes{}, Structures{}, Backends{}));
    const auto kept = hana::filter(product, [](auto c) {
        using P = typename decltype(+hana::at_c<0>(c))::type;
        using A = typename decltype(+hana::at_c<1>(c))::type;
        return hana::bool_c<meaningful<P, A>>;
    });
    return hana::unpack(kept, [](auto... c) {
        return hana::type_c<std::tuple<combination<typename decltype(+hana::at_c<0>(c))::type,
                                                   typename decltype(+hana::at_c<1>(c))::type,
                                                   typename decltype(+hana::at_c<2>(c))::type,
                                                   typename decltype(+hana::at_c<3>(c))::type>...>>;
    });
}
} // namespace detail

/// The policies a suite runs over unless told otherwise.
using all_attributes = boost::hana::tuple<boost::hana::type<density>, boost::hana::type<label>>;
/// Shell in every layout (shell::layouts), the Kd-rope and the 3D-DDA.
template <class Layouts>
struct structures_over;
template <class... L>
struct structures_over<layout_list<L...>> {
    using type =
        boost::hana::tuple<boost::hana::type<shell_layout_policy<L>>...,
                           boost::hana::type<kdrope_policy>, boost::hana::type<dda_policy>>;
};
using all_structures = structures_over<layouts>::type;
using scalar_only = boost::hana::tuple<boost::hana::type<scalar_backend>>;

/// Every meaningful combination of the given policies, as the std::tuple doctest applies.
template <class Partitioners, class Attributes = all_attributes, class Structures = all_structures,
          class Backends = scalar_only>
using combinations_of =
    typename decltype(detail::combinations<Partitioners, Attributes, Structures, Backends>())::type;

/// The whole suite for some partitioner policies, over every attribute and structure, on the
/// scalar backend (shell/testing/opencl_backend.hpp adds the OpenCL one: see
/// tests/conformance_tests.cpp).
template <partitioner_policy... Partitioners>
using conformance_suite = combinations_of<boost::hana::tuple<boost::hana::type<Partitioners>...>>;

/// One combination: builds its scene, checks path integrals, region lists, walk counts and (for
/// labels) per-label chord lengths against the oracle, and path integrals against Shell's on the same partition.
template <class C>
void check_combination() {
    using P = typename C::partitioner;
    using A = typename C::attribute;
    using S = typename C::structure;
    using B = typename C::backend;
    static_assert(partitioner_policy<P>, "shell: a partitioner policy needs static name, epsilon "
                                         "and make() returning a model of shell::partitioner");
    INFO("partitioner ", std::string(P::name), ", structure ", std::string(S::name), ", backend ",
         std::string(B::name));
    const volume<float> v = suite_volume<A>();
    const auto p = P::make();
    scene<A> s = [&] {
        if constexpr (hierarchical_partitioner<decltype(p)>)
            return make_tree_scene<A>(v, p.partition_tree(v));
        else
            return make_scene<A>(v, p.partition(v));
    }();
    std::vector<ray> rays = random_rays(v.grid, 600, 7);
    for (const ray& r : inside_rays(v.grid, 300, 8)) rays.push_back(r);
    for (const ray& r : adversarial_rays(v.grid)) rays.push_back(r);

    const auto structure = S::build(s);
    if (!structure) {
        MESSAGE("skipped: ", std::string(S::name), " cannot serve partition ",
                std::string(P::name));
        return;
    }
    check_path_integrals<B>(s, *structure, rays, P::epsilon);
    check_region_lists<B>(s, *structure, rays);
    check_walk_counts(s, *structure, rays);
    if constexpr (std::is_same_v<A, label>) check_label_lengths<B>(s, *structure, rays);
    if constexpr (requires { B::as_walked(*structure, std::span<const ray>(rays)); })
        check_device_counts<B>(s, *structure, rays);

    // The same rays agree with Shell's on the same partition and backend, and with the scalar
    // reference on the same structure, within the backend's tolerance.
    const std::vector<float> mine = B::path_integrals(*structure, rays);
    const std::vector<float> shells = B::path_integrals(s.structure, rays);
    const std::vector<float> reference = reference_integrals<B>(*structure, rays);
    const oracle::raw_grid piecewise = raw(s.piecewise);
    std::size_t from_shell = 0, from_reference = 0;
    for (std::size_t i = 0; i < rays.size(); ++i) {
        const double allowed =
            B::tolerance * oracle::line_integral(piecewise, to_oracle(rays[i])).magnitude + 1e-6;
        from_shell += std::fabs(double(mine[i]) - shells[i]) > allowed;
        from_reference += std::fabs(double(mine[i]) - reference[i]) > allowed;
    }
    CHECK(from_shell == 0);
    CHECK(from_reference == 0);
}

TEST_CASE_TEMPLATE_DEFINE("conformance: every combination agrees with the oracle and with Shell", C,
                          shell_conformance) {
    check_combination<C>();
}

} // namespace shell::testing
