/// The Kd-tree partitioner, through CGAL::Kd_tree with a stock splitter.
///
/// Formulation (memory): CGAL sees one point per voxel centre as three floats (12 bytes, exact for
/// integer coordinates), fed from a generating iterator so no second copy exists, in a tree of
/// non-extended nodes with buckets of two points: about 2.3 GB for a 512x512x128 CT. CGAL builds
/// the whole hierarchy; this partitioner then walks it from the root and stops at the first cell
/// that meets the homogeneity criterion. A cut at value v keeps coordinates < v below, so on the
/// integer lattice it is the integer cut ceil(v). Below a bucket (two voxels at most) the cell is
/// halved, which is what any splitter would do there.
///
/// Both stock splitters keep every cell a box of voxels on a dense lattice: Sliding_midpoint's cut
/// lies strictly inside the points' extent (its bounding box is never a voxel wider than the points
/// on either side), and Median_of_max_spread cuts at a median of an extent of at least two slices.
/// A cut outside its cell would break that and is reported as a logic error, never used.
#pragma once

#include "shell/box.hpp"
#include "shell/grid.hpp"
#include "shell/partitioners/criteria.hpp"
#include "shell/split_tree.hpp"

#include <CGAL/Kd_tree.h>
#include <CGAL/Search_traits.h>
#include <CGAL/Splitters.h>

#include <boost/iterator/counting_iterator.hpp>
#include <boost/iterator/transform_iterator.hpp>

#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace shell::partitioners {

/// CGAL's stock splitters this partitioner offers.
enum class kd_splitter {
    sliding_midpoint,    ///< CGAL::Sliding_midpoint: the middle of the cell's longest side
    median_of_max_spread ///< CGAL::Median_of_max_spread: the median on the axis of widest spread
};

namespace detail {

struct voxel_point {
    float c[3];
};

struct voxel_point_coordinates {
    using result_type = const float*;
    const float* operator()(const voxel_point& p) const { return p.c; }
    const float* operator()(const voxel_point& p, int) const { return p.c + 3; }
};

using voxel_traits = CGAL::Search_traits<float, voxel_point, const float*, voxel_point_coordinates,
                                         CGAL::Dimension_tag<3>>;

/// The voxel centre of linear index i on a grid, as a CGAL point.
struct voxel_centre {
    index3 dims;
    voxel_point operator()(std::size_t i) const {
        const std::size_t nx = std::size_t(dims[0]), ny = std::size_t(dims[1]);
        return {{float(i % nx), float((i / nx) % ny), float(i / (nx * ny))}};
    }
};

} // namespace detail

template <homogeneity_criterion Criterion>
class kdtree {
  public:
    explicit kdtree(Criterion criterion, kd_splitter splitter = kd_splitter::sliding_midpoint)
        : criterion_(criterion), splitter_(splitter) {}

    std::string name() const {
        return splitter_ == kd_splitter::sliding_midpoint ? "kd-tree (sliding midpoint)"
                                                          : "kd-tree (median of max spread)";
    }

    std::vector<box> partition(const volume<float>& v) const { return partition_tree(v).boxes; }

    hierarchical_partition partition_tree(const volume<float>& v) const {
        require_finite(v); // a NaN would fail every criterion and every cost comparison
        if (splitter_ == kd_splitter::sliding_midpoint)
            return build<CGAL::Sliding_midpoint<detail::voxel_traits>>(v);
        return build<CGAL::Median_of_max_spread<detail::voxel_traits>>(v);
    }

  private:
    template <class Splitter>
    hierarchical_partition build(const volume<float>& v) const {
        using tree_type = CGAL::Kd_tree<detail::voxel_traits, Splitter, CGAL::Tag_false>;
        using node = typename tree_type::Node;
        using internal = typename tree_type::Internal_node;

        const auto first = boost::make_transform_iterator(boost::counting_iterator<std::size_t>(0),
                                                          detail::voxel_centre{v.grid.dims});
        const auto last = boost::make_transform_iterator(
            boost::counting_iterator<std::size_t>(v.grid.voxel_count()),
            detail::voxel_centre{v.grid.dims});
        tree_type tree(first, last, Splitter(2));
        tree.build();

        // Below CGAL's buckets (nullptr) a cell of two voxels at most is halved.
        return refine_top_down(
            v.grid, static_cast<const node*>(tree.root()),
            [&](const box& cell) {
                return cell.voxel_count() == 1 || criterion_.homogeneous(statistics(v, cell));
            },
            [&](const box& cell, const node* at) -> cell_cut<const node*> {
                if (!at || at->is_leaf()) {
                    const int axis = longest_axis(cell);
                    return {axis, cell.lo[axis] + cell.extent()[axis] / 2, nullptr, nullptr};
                }
                const auto* n = static_cast<const internal*>(at);
                const int axis = n->cutting_dimension();
                const int position = int(std::ceil(n->cutting_value()));
                if (position <= cell.lo[axis] || position > cell.hi[axis])
                    throw std::logic_error("CGAL cut " + std::to_string(n->cutting_value()) +
                                           " lies outside cell " + to_string(cell));
                return {axis, position, n->lower(), n->upper()};
            });
    }

    Criterion criterion_;
    kd_splitter splitter_;
};

} // namespace shell::partitioners
