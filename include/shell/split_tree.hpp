/// Binary split trees over a partition's regions: what hierarchical partitioners yield besides
/// their boxes, and what the Kd-rope baseline traverses. Shell itself needs no tree.
///
/// An inner node cuts its cell on one axis at an integer position p: voxels with coordinate < p
/// go to the left child, the others to the right. A leaf names one region, whose box is the leaf's
/// cell. An octree node becomes three binary levels (x, then y, then z).
#pragma once

#include "shell/box.hpp"
#include "shell/grid.hpp"
#include "shell/parallel.hpp"
#include "shell/partition.hpp"

#include <algorithm>
#include <cstdint>
#include <future>
#include <memory>
#include <numeric>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace shell {

struct split_node {
    std::int32_t axis = -1;    ///< 0, 1, 2 for an inner node; -1 for a leaf
    std::int32_t position = 0; ///< the cut: left holds coordinates < position
    std::uint32_t left = 0;    ///< child node indices (inner nodes)
    std::uint32_t right = 0;
    std::uint32_t region = no_region; ///< the region (leaves)

    bool is_leaf() const { return axis < 0; }
};

/// nodes[0] is the root.
struct split_tree {
    std::vector<split_node> nodes;

    std::size_t depth() const {
        std::size_t deepest = 0;
        std::vector<std::pair<std::uint32_t, std::size_t>> todo{{0, 1}};
        while (!todo.empty()) {
            const auto [n, d] = todo.back();
            todo.pop_back();
            deepest = std::max(deepest, d);
            if (!nodes[n].is_leaf()) {
                todo.push_back({nodes[n].left, d + 1});
                todo.push_back({nodes[n].right, d + 1});
            }
        }
        return deepest;
    }
};

/// The boxes of a hierarchical partition and the tree whose leaves they are.
struct hierarchical_partition {
    std::vector<box> boxes;
    split_tree tree;
};

/// A partitioner that also yields its split tree.
template <class P>
concept hierarchical_partitioner = partitioner<P> && requires(const P& p, const volume<float>& v) {
    { p.partition_tree(v) } -> std::convertible_to<hierarchical_partition>;
};

/// A cut chosen for a cell, with what the refinement carries into each half (a partitioner's own
/// per-cell state, e.g. the node of a tree it follows).
template <class State>
struct cell_cut {
    int axis;
    int position;
    State lower;
    State upper;
};

namespace detail {

/// refine_top_down below `cell` on the calling thread, numbered as if `cell` were the grid.
template <class State, class IsRegion, class Choose>
hierarchical_partition refine_serially(const box& cell, State root, const IsRegion& is_region,
                                       const Choose& choose) {
    hierarchical_partition out;
    struct item {
        box cell;
        std::uint32_t index;
        State state;
    };
    out.tree.nodes.emplace_back();
    std::vector<item> todo{{cell, 0, root}};
    while (!todo.empty()) {
        const item it = todo.back();
        todo.pop_back();
        if (is_region(it.cell)) {
            out.tree.nodes[it.index].region = std::uint32_t(out.boxes.size());
            out.boxes.push_back(it.cell);
            continue;
        }
        const cell_cut<State> cut = choose(it.cell, it.state);
        const auto [lower, upper] = split_box(it.cell, cut.axis, cut.position);
        const std::uint32_t children = std::uint32_t(out.tree.nodes.size());
        out.tree.nodes[it.index] = {cut.axis, cut.position, children, children + 1, no_region};
        out.tree.nodes.emplace_back();
        out.tree.nodes.emplace_back();
        todo.push_back({upper, children + 1, cut.upper});
        todo.push_back({lower, children, cut.lower});
    }
    return out;
}

/// The top of a refinement on threads: a cut cell (`cut` and its two halves) or a subtree
/// refined serially (`serial`, numbered from its own root).
struct refined_piece {
    int axis = -1;
    int position = 0;
    std::unique_ptr<refined_piece> lower, upper;
    hierarchical_partition serial;
    std::size_t nodes = 0;
    std::size_t regions = 0;
};

/// The top `levels` levels of cuts hand their halves to two threads; below, each thread refines
/// serially.
template <class State, class IsRegion, class Choose>
refined_piece refine_in_parallel(const box& cell, State state, const IsRegion& is_region,
                                 const Choose& choose, int levels) {
    refined_piece piece;
    if (levels == 0 || cell.voxel_count() < (std::size_t(1) << 16)) {
        piece.serial = refine_serially(cell, state, is_region, choose);
    } else if (is_region(cell)) {
        piece.serial.tree.nodes.push_back({-1, 0, 0, 0, 0});
        piece.serial.boxes.push_back(cell);
    } else {
        const cell_cut<State> cut = choose(cell, state);
        const auto [lower, upper] = split_box(cell, cut.axis, cut.position);
        auto upper_half = std::async(std::launch::async, [&, upper = upper] {
            return refine_in_parallel(upper, cut.upper, is_region, choose, levels - 1);
        });
        piece.lower = std::make_unique<refined_piece>(
            refine_in_parallel(lower, cut.lower, is_region, choose, levels - 1));
        piece.upper = std::make_unique<refined_piece>(upper_half.get());
        piece.axis = cut.axis;
        piece.position = cut.position;
        piece.nodes = 1 + piece.lower->nodes + piece.upper->nodes;
        piece.regions = piece.lower->regions + piece.upper->regions;
        return piece;
    }
    piece.nodes = piece.serial.tree.nodes.size();
    piece.regions = piece.serial.boxes.size();
    return piece;
}

/// Where a piece's nodes and regions go in the whole partition: its root at `root`, its node
/// j >= 1 at rest + j - 1, its regions from `region`.
struct piece_place {
    const refined_piece* piece;
    std::uint32_t root, rest, region;
};

/// The serial pieces below `at`, placed as the serial refinement of the whole cell numbers them:
/// a cut cell's two children next (at rest, rest + 1), then the lower half's other nodes, then the
/// upper's; the lower half's regions first. Writes the cut cells' own nodes into `nodes`.
inline void place_pieces(const piece_place& at, std::vector<split_node>& nodes,
                         std::vector<piece_place>& serial) {
    const refined_piece& p = *at.piece;
    if (!p.lower) {
        serial.push_back(at);
        return;
    }
    nodes[at.root] = {p.axis, p.position, at.rest, at.rest + 1, no_region};
    const std::uint32_t lower_rest = at.rest + 2;
    place_pieces({p.lower.get(), at.rest, lower_rest, at.region}, nodes, serial);
    place_pieces({p.upper.get(), at.rest + 1, lower_rest + std::uint32_t(p.lower->nodes) - 1,
                  at.region + std::uint32_t(p.lower->regions)},
                 nodes, serial);
}

/// The whole partition from the pieces of a refinement on threads, numbered as the serial
/// refinement numbers it; each serial piece is copied once, on every core.
inline hierarchical_partition assemble(const refined_piece& top) {
    hierarchical_partition out;
    out.tree.nodes.resize(top.nodes);
    out.boxes.resize(top.regions);
    std::vector<piece_place> serial;
    place_pieces({&top, 0, 1, 0}, out.tree.nodes, serial);
    parallel_for(
        serial.size(),
        [&](std::size_t i) {
            const piece_place& at = serial[i];
            const hierarchical_partition& part = at.piece->serial;
            auto index = [&](std::uint32_t j) { return j == 0 ? at.root : at.rest + j - 1; };
            for (std::uint32_t j = 0; j < part.tree.nodes.size(); ++j) {
                split_node n = part.tree.nodes[j];
                if (n.is_leaf())
                    n.region += at.region;
                else
                    n.left = index(n.left), n.right = index(n.right);
                out.tree.nodes[index(j)] = n;
            }
            std::copy(part.boxes.begin(), part.boxes.end(),
                      out.boxes.begin() + std::ptrdiff_t(at.region));
        },
        1);
    return out;
}

} // namespace detail

/// Top-down refinement from the whole grid, shared by the hierarchical partitioners: a cell for
/// which `is_region(cell)` holds becomes a leaf and a region; any other is cut where
/// `choose(cell, state)` says (a cell_cut<State>), and both halves are refined in turn. Regions
/// are numbered depth-first, lower half first. Halves are refined on every core, so is_region
/// and choose are called from several threads at once (they must not change shared state).
template <class State, class IsRegion, class Choose>
hierarchical_partition refine_top_down(const grid& g, State root, IsRegion&& is_region,
                                       Choose&& choose) {
    // Four times as many subtrees as cores, so that uneven halves still keep every core busy.
    int levels = 2;
    while ((1u << (levels - 2)) < hardware_threads()) ++levels;
    return detail::assemble(
        detail::refine_in_parallel(grid_box(g), root, is_region, choose, levels));
}

/// Throws std::invalid_argument unless every leaf's cell is exactly its region's box and every
/// region is the leaf of exactly one node.
inline void validate_split_tree(const grid& g, const split_tree& t, std::span<const box> boxes) {
    if (t.nodes.empty()) throw std::invalid_argument("split tree has no nodes");
    std::vector<int> seen(boxes.size(), 0);
    struct item {
        std::uint32_t node;
        box cell;
    };
    std::vector<item> todo{{0, grid_box(g)}};
    while (!todo.empty()) {
        const item it = todo.back();
        todo.pop_back();
        if (it.node >= t.nodes.size()) throw std::invalid_argument("split tree child out of range");
        const split_node& n = t.nodes[it.node];
        if (n.is_leaf()) {
            if (n.region >= boxes.size() || !(boxes[n.region] == it.cell))
                throw std::invalid_argument("split tree leaf " + std::to_string(it.node) +
                                            " cell " + to_string(it.cell) +
                                            " is not its region's box");
            ++seen[n.region];
            continue;
        }
        if (n.axis > 2 || n.position <= it.cell.lo[n.axis] || n.position > it.cell.hi[n.axis])
            throw std::invalid_argument("split tree node " + std::to_string(it.node) +
                                        " cuts outside its cell " + to_string(it.cell));
        const auto [left, right] = split_box(it.cell, n.axis, n.position);
        todo.push_back({n.left, left});
        todo.push_back({n.right, right});
    }
    for (std::size_t id = 0; id < seen.size(); ++id)
        if (seen[id] != 1)
            throw std::invalid_argument("region " + std::to_string(id) + " is a leaf " +
                                        std::to_string(seen[id]) + " times in the split tree");
}

/// Validates the volume and a hierarchical partition's split tree, and forms each region's value
/// with the attribute policy A. The leaves of a valid tree tile the grid, so this checks a node at
/// a time where make_partition of the boxes alone checks every voxel.
template <attribute A>
partition<A> make_partition(const volume<float>& v, const hierarchical_partition& hp) {
    require_finite(v);
    validate(v.grid);
    require_region_count(hp.boxes.size());
    validate_split_tree(v.grid, hp.tree, hp.boxes);
    return detail::with_values<A>(v, hp.boxes);
}

/// The region of voxel v, found by descending a validated tree from its root: a region lookup
/// that needs no voxel-sized map (depth steps per voxel).
inline std::uint32_t locate_region(const split_tree& t, const index3& v) {
    const split_node* n = &t.nodes[0];
    while (!n->is_leaf()) n = &t.nodes[v[n->axis] < n->position ? n->left : n->right];
    return n->region;
}

/// A split tree for any guillotine partition: at every node, the cut that separates its boxes
/// nearest the middle of the cell. Throws partition_error for a partition no cut separates (a
/// pinwheel), which no tree describes.
inline split_tree derive_split_tree(const grid& g, std::span<const box> boxes) {
    split_tree t;
    struct item {
        std::uint32_t node;
        box cell;
        std::vector<std::uint32_t> regions;
    };
    std::vector<std::uint32_t> all(boxes.size());
    std::iota(all.begin(), all.end(), 0u);
    t.nodes.emplace_back();
    std::vector<item> todo;
    todo.push_back({0, grid_box(g), std::move(all)});
    while (!todo.empty()) {
        item it = std::move(todo.back());
        todo.pop_back();
        if (it.regions.size() == 1) {
            t.nodes[it.node].region = it.regions[0];
            continue;
        }
        int best_axis = -1, best_position = 0;
        double best_distance = 0.0;
        for (int a = 0; a < 3; ++a) {
            std::vector<std::uint32_t> order = it.regions;
            std::sort(order.begin(), order.end(), [&](std::uint32_t x, std::uint32_t y) {
                return boxes[x].lo[a] < boxes[y].lo[a];
            });
            int reach = boxes[order[0]].hi[a];
            const double middle = 0.5 * (it.cell.lo[a] + it.cell.hi[a] + 1);
            for (std::size_t i = 1; i < order.size(); ++i) {
                const int lo = boxes[order[i]].lo[a];
                if (reach < lo) {
                    const double distance = std::abs(lo - middle);
                    if (best_axis < 0 || distance < best_distance)
                        best_axis = a, best_position = lo, best_distance = distance;
                }
                reach = std::max(reach, boxes[order[i]].hi[a]);
            }
        }
        if (best_axis < 0)
            throw partition_error("no axis-aligned cut separates the " +
                                  std::to_string(it.regions.size()) + " boxes of cell " +
                                  to_string(it.cell) + ": the partition has no split tree");
        const auto [left_cell, right_cell] = split_box(it.cell, best_axis, best_position);
        item left{std::uint32_t(t.nodes.size()), left_cell, {}};
        item right{std::uint32_t(t.nodes.size() + 1), right_cell, {}};
        for (std::uint32_t r : it.regions)
            (boxes[r].lo[best_axis] < best_position ? left : right).regions.push_back(r);
        t.nodes[it.node].axis = best_axis;
        t.nodes[it.node].position = best_position;
        t.nodes[it.node].left = left.node;
        t.nodes[it.node].right = right.node;
        t.nodes.emplace_back();
        t.nodes.emplace_back();
        todo.push_back(std::move(left));
        todo.push_back(std::move(right));
    }
    return t;
}

} // namespace shell
