/// The octree partitioner, through CGAL's Orthtree.
///
/// The grid is embedded in a cube of S = 2^k voxels (the smallest power of two covering every
/// axis); CGAL refines the cube breadth-first, splitting a node while its box, clipped to the
/// grid, holds more than one voxel and fails the homogeneity criterion. The non-empty clipped
/// leaves are the regions, so non-power-of-two grids get boxes that are not cubes at their far
/// faces. CGAL sees no voxels: the split predicate reads them from the volume.
#pragma once

#include "shell/box.hpp"
#include "shell/grid.hpp"
#include "shell/partitioners/criteria.hpp"

#include <CGAL/Octree.h>
#include <CGAL/Simple_cartesian.h>

#include <algorithm>
#include <optional>
#include <string>
#include <vector>

namespace shell::partitioners {

template <homogeneity_criterion Criterion>
class octree {
  public:
    explicit octree(Criterion criterion) : criterion_(criterion) {}

    std::string name() const { return "octree"; }

    std::vector<box> partition(const volume<float>& v) const {
        using kernel = CGAL::Simple_cartesian<double>;
        using points = std::vector<kernel::Point_3>;
        using tree = CGAL::Octree<kernel, points>;

        const index3 n = v.grid.dims;
        int side = 1;
        while (side < std::max({n[0], n[1], n[2]})) side *= 2;
        // Two points spanning [0, side]^3 with enlarge ratio 1 give CGAL exactly that cube.
        points corners{{0.0, 0.0, 0.0}, {double(side), double(side), double(side)}};
        tree octree(corners, CGAL::Identity_property_map<kernel::Point_3>(), 1.0);

        auto clipped = [&](const typename tree::Node& node) -> std::optional<box> {
            const int size = side >> node.depth();
            box b;
            for (int a = 0; a < 3; ++a) {
                b.lo[a] = int(node.global_coordinates()[a]) * size;
                b.hi[a] = std::min(b.lo[a] + size, n[a]) - 1;
            }
            if (b.empty()) return std::nullopt;
            return b;
        };
        octree.refine([&](const typename tree::Node& node) {
            const std::optional<box> b = clipped(node);
            return b && b->voxel_count() > 1 && !criterion_.homogeneous(statistics(v, *b));
        });

        std::vector<box> boxes;
        for (const typename tree::Node& leaf : octree.traverse(CGAL::Orthtrees::Leaves_traversal()))
            if (const std::optional<box> b = clipped(leaf)) boxes.push_back(*b);
        return boxes;
    }

  private:
    Criterion criterion_;
};

} // namespace shell::partitioners
