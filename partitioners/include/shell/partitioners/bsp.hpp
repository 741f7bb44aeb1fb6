/// The BSP partitioner: axis-aligned binary space partitioning by cost, the project's own code.
///
/// CGAL has no BSP, and a CGAL::Kd_tree custom splitter would cost a point per voxel for what is a
/// choice among integer planes, so this cuts boxes directly. A cell that fails the homogeneity
/// criterion is cut at the plane, on any axis, that most reduces the sum of squared deviations of
/// its two halves (the variance reduction); summed-volume tables of the values and their squares
/// make every candidate O(1). Ties go to the first axis and the lowest position. It needs markedly
/// fewer regions than midpoint or median cuts for the same criterion (docs/structure.md).
#pragma once

#include "shell/box.hpp"
#include "shell/grid.hpp"
#include "shell/partitioners/criteria.hpp"
#include "shell/split_tree.hpp"

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace shell::partitioners {

/// Sums of the values and of their squares over any box, in O(1): inclusive prefix sums over
/// (nx+1)(ny+1)(nz+1) corners.
class summed_volume {
  public:
    explicit summed_volume(const volume<float>& v)
        : n_(v.grid.dims), sum_(corners()), squares_(corners()) {
        for (int z = 0; z < n_[2]; ++z)
            for (int y = 0; y < n_[1]; ++y)
                for (int x = 0; x < n_[0]; ++x) {
                    const double value = v.at(x, y, z);
                    accumulate(sum_, x, y, z, value);
                    accumulate(squares_, x, y, z, value * value);
                }
    }

    /// Sum of squared deviations from the mean over b.
    double squared_deviation(const box& b) const {
        const double s = over(sum_, b);
        return over(squares_, b) - s * s / double(b.voxel_count());
    }

  private:
    std::size_t corners() const {
        return std::size_t(n_[0] + 1) * std::size_t(n_[1] + 1) * std::size_t(n_[2] + 1);
    }
    std::size_t at(int x, int y, int z) const {
        return std::size_t(x) +
               std::size_t(n_[0] + 1) * (std::size_t(y) + std::size_t(n_[1] + 1) * z);
    }
    void accumulate(std::vector<double>& t, int x, int y, int z, double value) {
        t[at(x + 1, y + 1, z + 1)] = value + t[at(x, y + 1, z + 1)] + t[at(x + 1, y, z + 1)] +
                                     t[at(x + 1, y + 1, z)] - t[at(x, y, z + 1)] -
                                     t[at(x, y + 1, z)] - t[at(x + 1, y, z)] + t[at(x, y, z)];
    }
    double over(const std::vector<double>& t, const box& b) const {
        const int x0 = b.lo[0], y0 = b.lo[1], z0 = b.lo[2];
        const int x1 = b.hi[0] + 1, y1 = b.hi[1] + 1, z1 = b.hi[2] + 1;
        return t[at(x1, y1, z1)] - t[at(x0, y1, z1)] - t[at(x1, y0, z1)] - t[at(x1, y1, z0)] +
               t[at(x0, y0, z1)] + t[at(x0, y1, z0)] + t[at(x1, y0, z0)] - t[at(x0, y0, z0)];
    }

    index3 n_;
    std::vector<double> sum_;
    std::vector<double> squares_;
};

template <homogeneity_criterion Criterion>
class bsp {
  public:
    explicit bsp(Criterion criterion) : criterion_(criterion) {}

    std::string name() const { return "bsp (variance reduction)"; }

    std::vector<box> partition(const volume<float>& v) const { return partition_tree(v).boxes; }

    hierarchical_partition partition_tree(const volume<float>& v) const {
        require_finite(v); // a NaN would fail every criterion and every cost comparison
        const summed_volume sums(v);
        struct none {};
        return refine_top_down(
            v.grid, none{},
            [&](const box& cell) {
                return cell.voxel_count() == 1 || criterion_.homogeneous(statistics(v, cell));
            },
            [&](const box& cell, none) {
                cell_cut<none> best{-1, 0, {}, {}};
                double best_cost = std::numeric_limits<double>::infinity();
                for (int axis = 0; axis < 3; ++axis)
                    for (int p = cell.lo[axis] + 1; p <= cell.hi[axis]; ++p) {
                        const auto [left, right] = split_box(cell, axis, p);
                        const double cost =
                            sums.squared_deviation(left) + sums.squared_deviation(right);
                        if (cost < best_cost) best = {axis, p, {}, {}}, best_cost = cost;
                    }
                return best;
            });
    }

  private:
    Criterion criterion_;
};

} // namespace shell::partitioners
