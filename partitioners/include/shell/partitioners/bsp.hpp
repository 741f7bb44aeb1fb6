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
#include "shell/parallel.hpp"
#include "shell/partitioners/criteria.hpp"
#include "shell/split_tree.hpp"

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

namespace shell::partitioners {

/// Sums of the values and of their squares over any box, in O(1): inclusive prefix sums over
/// (nx+1)(ny+1)(nz+1) corners, the two sums of a corner side by side (one cache line serves
/// both). Built in two passes over every core: each z-slice's 2-D prefix sums, then the running
/// sum across slices.
class summed_volume {
  public:
    struct sums {
        double values = 0.0;
        double squares = 0.0;
    };

    explicit summed_volume(const volume<float>& v)
        : n_(v.grid.dims), corners_(new sums[corners()]) { // every entry is written below
        const std::size_t slice = std::size_t(n_[0] + 1) * std::size_t(n_[1] + 1);
        std::fill(corners_.get(), corners_.get() + slice, sums{});
        parallel_for(
            std::size_t(n_[2]),
            [&](std::size_t z) {
                sums* t = corners_.get() + slice * (z + 1);
                std::fill(t, t + n_[0] + 1, sums{});
                for (int y = 0; y < n_[1]; ++y) {
                    sums* row = t + std::size_t(n_[0] + 1) * std::size_t(y + 1);
                    const sums* below = row - (n_[0] + 1);
                    const float* in = &v.at(0, y, int(z));
                    row[0] = sums{};
                    sums running;
                    for (int x = 0; x < n_[0]; ++x) {
                        running.values += double(in[x]);
                        running.squares += double(in[x]) * double(in[x]);
                        row[x + 1] = {running.values + below[x + 1].values,
                                      running.squares + below[x + 1].squares};
                    }
                }
            },
            1);
        parallel_for(
            std::size_t(n_[1] + 1),
            [&](std::size_t y) {
                for (int z = 1; z <= n_[2]; ++z) {
                    sums* row = corners_.get() + slice * std::size_t(z) + (n_[0] + 1) * y;
                    const sums* under = row - slice;
                    for (int x = 0; x <= n_[0]; ++x) {
                        row[x].values += under[x].values;
                        row[x].squares += under[x].squares;
                    }
                }
            },
            1);
    }

    /// Both sums over b.
    sums over(const box& b) const {
        const int x0 = b.lo[0], y0 = b.lo[1], z0 = b.lo[2];
        const int x1 = b.hi[0] + 1, y1 = b.hi[1] + 1, z1 = b.hi[2] + 1;
        sums out;
        auto add = [&](int x, int y, int z, double sign) {
            const sums& c = corners_[at(x, y, z)];
            out.values += sign * c.values;
            out.squares += sign * c.squares;
        };
        add(x1, y1, z1, 1.0);
        add(x0, y1, z1, -1.0);
        add(x1, y0, z1, -1.0);
        add(x1, y1, z0, -1.0);
        add(x0, y0, z1, 1.0);
        add(x0, y1, z0, 1.0);
        add(x1, y0, z0, 1.0);
        add(x0, y0, z0, -1.0);
        return out;
    }
    /// Both sums over the voxels of `cell`'s cross-section on `axis` whose coordinate there is
    /// below q, counted from the grid's start (0 <= q <= the grid's size): four lookups. The
    /// sums over the cell's part below a plane p are below(p) less below(cell.lo[axis]).
    sums below(const box& cell, int axis, int q) const {
        const int a = (axis + 1) % 3, b = (axis + 2) % 3;
        sums out;
        for (int corner = 0; corner < 4; ++corner) {
            index3 c;
            c[axis] = q;
            c[a] = (corner & 1) ? cell.hi[a] + 1 : cell.lo[a];
            c[b] = (corner & 2) ? cell.hi[b] + 1 : cell.lo[b];
            const double sign = (corner == 0 || corner == 3) ? 1.0 : -1.0;
            const sums& t = corners_[at(c[0], c[1], c[2])];
            out.values += sign * t.values;
            out.squares += sign * t.squares;
        }
        return out;
    }
    /// Sum of squared deviations from the mean of `count` voxels with these sums.
    static double squared_deviation(const sums& s, double count) {
        return s.squares - s.values * s.values / count;
    }
    double squared_deviation(const box& b) const {
        return squared_deviation(over(b), double(b.voxel_count()));
    }
    double mean(const box& b) const { return over(b).values / double(b.voxel_count()); }

  private:
    std::size_t corners() const {
        return std::size_t(n_[0] + 1) * std::size_t(n_[1] + 1) * std::size_t(n_[2] + 1);
    }
    std::size_t at(int x, int y, int z) const {
        return std::size_t(x) +
               std::size_t(n_[0] + 1) * (std::size_t(y) + std::size_t(n_[1] + 1) * z);
    }

    index3 n_;
    std::unique_ptr<sums[]> corners_;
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
                // Per plane, four lookups: the lower half's sums are the cross-section's below
                // the plane less below the cell, the upper half's the cell's less the lower's.
                const summed_volume::sums whole = sums.over(cell);
                const double voxels = double(cell.voxel_count());
                for (int axis = 0; axis < 3; ++axis) {
                    const summed_volume::sums start = sums.below(cell, axis, cell.lo[axis]);
                    const double per_plane = voxels / double(cell.extent()[axis]);
                    for (int p = cell.lo[axis] + 1; p <= cell.hi[axis]; ++p) {
                        const summed_volume::sums under = sums.below(cell, axis, p);
                        const summed_volume::sums l{under.values - start.values,
                                                    under.squares - start.squares};
                        const double n = per_plane * double(p - cell.lo[axis]);
                        const double cost =
                            summed_volume::squared_deviation(l, n) +
                            summed_volume::squared_deviation(
                                {whole.values - l.values, whole.squares - l.squares}, voxels - n);
                        if (cost < best_cost) best = {axis, p, {}, {}}, best_cost = cost;
                    }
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
