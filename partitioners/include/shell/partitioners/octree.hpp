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
#include "shell/split_tree.hpp"

#include <CGAL/Octree.h>
#include <CGAL/Simple_cartesian.h>

#include <algorithm>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace shell::partitioners {

template <homogeneity_criterion Criterion>
class octree {
  public:
    explicit octree(Criterion criterion) : criterion_(criterion) {}

    std::string name() const { return "octree"; }

    std::vector<box> partition(const volume<float>& v) const { return partition_tree(v).boxes; }

    /// The regions and the binary split tree: every octree node becomes three binary levels
    /// (x, y, z); a level whose far half lies outside the grid is skipped.
    hierarchical_partition partition_tree(const volume<float>& v) const {
        using kernel = CGAL::Simple_cartesian<double>;
        using points = std::vector<kernel::Point_3>;
        using tree = CGAL::Octree<kernel, points>;
        using node = typename tree::Node;

        const index3 n = v.grid.dims;
        int side = 1;
        while (side < std::max({n[0], n[1], n[2]})) side *= 2;
        // Two points spanning [0, side]^3 with enlarge ratio 1 give CGAL exactly that cube.
        points corners{{0.0, 0.0, 0.0}, {double(side), double(side), double(side)}};
        tree octree(corners, CGAL::Identity_property_map<kernel::Point_3>(), 1.0);

        auto clipped = [&](const node& c) -> std::optional<box> {
            const int size = side >> c.depth();
            box b;
            for (int a = 0; a < 3; ++a) {
                b.lo[a] = int(c.global_coordinates()[a]) * size;
                b.hi[a] = std::min(b.lo[a] + size, n[a]) - 1;
            }
            if (b.empty()) return std::nullopt;
            return b;
        };
        octree.refine([&](const node& c) {
            const std::optional<box> b = clipped(c);
            return b && b->voxel_count() > 1 && !criterion_.homogeneous(statistics(v, *b));
        });

        hierarchical_partition out;
        // Pushes a subtree's nodes, parent before children (so the root lands at index 0), and
        // returns the subtree root's index.
        struct emitter {
            hierarchical_partition& out;
            const decltype(clipped)& clip;
            int side;

            std::uint32_t push(split_node n) {
                out.tree.nodes.push_back(n);
                return std::uint32_t(out.tree.nodes.size() - 1);
            }
            std::uint32_t octree_node(const node& c) {
                if (c.is_leaf()) {
                    out.boxes.push_back(*clip(c));
                    return push({-1, 0, 0, 0, std::uint32_t(out.boxes.size() - 1)});
                }
                std::vector<node> children;
                for (int i = 0; i < 8; ++i)
                    if (clip(c[i])) children.push_back(c[i]);
                return binary_level(children, 0, clip(c)->lo, (side >> c.depth()) / 2);
            }
            /// Octree children of one node, cut on `axis` at the node's midpoint, then on the
            /// next axes; a cut with nothing on one side is no node.
            std::uint32_t binary_level(const std::vector<node>& members, int axis, const index3& lo,
                                       int half) {
                if (members.size() == 1) return octree_node(members[0]);
                // Octants differ on some axis, so three cuts always separate them.
                if (axis > 2) throw std::logic_error("octree: children share an octant");
                const int cut = lo[axis] + half;
                std::vector<node> low, high;
                for (const node& m : members) (clip(m)->lo[axis] < cut ? low : high).push_back(m);
                if (low.empty() || high.empty())
                    return binary_level(low.empty() ? high : low, axis + 1, lo, half);
                const std::uint32_t at = push({axis, cut, 0, 0, no_region});
                const std::uint32_t left = binary_level(low, axis + 1, lo, half);
                const std::uint32_t right = binary_level(high, axis + 1, lo, half);
                out.tree.nodes[at].left = left;
                out.tree.nodes[at].right = right;
                return at;
            }
        };
        emitter{out, clipped, side}.octree_node(octree.root());
        return out;
    }

  private:
    Criterion criterion_;
};

} // namespace shell::partitioners
