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

#include <algorithm>
#include <cmath>
#include <concepts>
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
    double mean(const box& b) const { return over(sum_, b) / double(b.voxel_count()); }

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
        // Rounding of a mean from the sums: float values, prefix sums of up to every voxel.
        float largest = 0.0f;
        for (const float x : v.values) largest = std::max(largest, std::abs(x));
        const double slack = double(largest) * (1e-6 + 4e-15 * double(v.values.size()));
        struct none {};
        return refine_top_down(
            v.grid, none{},
            [&](const box& cell) {
                return cell.voxel_count() == 1 || homogeneous(v, sums, cell, slack);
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
    /// The criterion's verdict on a cell. For a max-deviation bound, a scan against the mean from
    /// the sums (O(1)) rejects a cell at the first voxel clearly beyond the bound, which for a
    /// cell that is cut again is usually among the first; only a cell that passes it pays the
    /// exact statistics. The whole partition so reads about every voxel twice instead of once
    /// per level. `slack` covers the sums' rounding, so the verdict is the criterion's own.
    bool homogeneous(const volume<float>& v, const summed_volume& sums, const box& cell,
                     double slack) const {
        if constexpr (std::same_as<Criterion, max_deviation>) {
            const double mean = sums.mean(cell);
            const double lo = mean - criterion_.epsilon - slack,
                         hi = mean + criterion_.epsilon + slack;
            for (int z = cell.lo[2]; z <= cell.hi[2]; ++z)
                for (int y = cell.lo[1]; y <= cell.hi[1]; ++y) {
                    const float* row = &v.at(cell.lo[0], y, z);
                    for (int x = 0; x <= cell.hi[0] - cell.lo[0]; ++x)
                        if (!(double(row[x]) >= lo && double(row[x]) <= hi)) return false;
                }
        }
        return criterion_.homogeneous(statistics(v, cell));
    }

    Criterion criterion_;
};

} // namespace shell::partitioners
