// Plugging in your own decomposition: a greedy box merger, run through the conformance suite.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include "shell/testing/conformance.hpp"

#include <string>
#include <vector>

/// Grows a box from every unclaimed voxel, along x, then y, then z, while the voxels are equal
/// and unclaimed: lossless, and no tree behind it.
struct greedy_merger {
    std::string name() const { return "greedy merger"; }
    std::vector<shell::box> partition(const shell::volume<float>& v) const {
        const shell::index3 n = v.grid.dims;
        std::vector<bool> claimed(v.grid.voxel_count(), false);
        auto free_and_equal = [&](const shell::box& b, float value) {
            bool ok = true;
            shell::for_each_voxel(b, [&](const shell::index3& p) {
                ok = ok && !claimed[v.grid.linear_index(p[0], p[1], p[2])] && v.at(p) == value;
            });
            return ok;
        };
        std::vector<shell::box> boxes;
        shell::for_each_voxel(shell::grid_box(v.grid), [&](const shell::index3& p) {
            if (claimed[v.grid.linear_index(p[0], p[1], p[2])]) return;
            shell::box b{p, p};
            for (int axis = 0; axis < 3; ++axis)
                for (shell::box grown = b; grown.hi[axis] + 1 < n[axis]; b = grown) {
                    shell::box slab = grown;
                    slab.lo[axis] = slab.hi[axis] = grown.hi[axis] + 1;
                    if (!free_and_equal(slab, v.at(p))) break;
                    grown.hi[axis] += 1;
                }
            shell::for_each_voxel(b, [&](const shell::index3& q) {
                claimed[v.grid.linear_index(q[0], q[1], q[2])] = true;
            });
            boxes.push_back(b);
        });
        return boxes;
    }
};

struct greedy_policy {
    static constexpr const char* name = "greedy merger";
    static constexpr double epsilon = 0.0; // lossless: every region is uniform
    static greedy_merger make() { return {}; }
};

TEST_CASE_TEMPLATE_APPLY(shell::testing::shell_conformance,
                         shell::testing::conformance_suite<greedy_policy>);
