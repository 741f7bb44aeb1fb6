/// What every backend does with a structure it holds: the paper's queries over a span of rays,
/// each result in ray order. Modelled by shell::scalar::resident (every CPU core),
/// shell::opencl::resident (one OpenCL device), shell::opencl::pooled (several) and
/// shell::placed (whichever of them a user named: shell/backends/choice.hpp).
#pragma once

#include "shell/device/records.h"
#include "shell/mesh.hpp"
#include "shell/queries.hpp"
#include "shell/ray.hpp"
#include "shell/walker.hpp"

#include <concepts>
#include <span>
#include <vector>

namespace shell {

template <class B>
concept backend = requires(B& b, std::span<const ray> rays, const mesh_scene& scene) {
    /// Sum of attribute x length in world units per ray (a DRR's line integrals).
    { b.path_integrals(rays) } -> std::same_as<std::vector<float>>;
    /// Per ray, `channels` chord lengths in world units (ray-major: ray i's channel c at
    /// i * channels + c), over a structure whose attribute is a label naming the channel
    /// (shell::label_length); a region of a channel at or above `channels` counts nowhere.
    { b.label_lengths(rays, 1u) } -> std::same_as<std::vector<float>>;
    /// The regions each ray crosses with positive length, in region ids, with their intervals.
    { b.region_lists(rays) } -> std::same_as<std::vector<std::vector<region_segment>>>;
    /// The closest hit (any = false) or some hit (any = true) on a mesh scene whose object lists
    /// the structure's attributes index.
    { b.first_hits(rays, scene, true) } -> std::same_as<std::vector<hit>>;
    /// Per ray: regions visited, per-region reads, other reads, passes.
    { b.walk_counts(rays) } -> std::same_as<std::vector<shell_walk_counts>>;
    /// The same summed, with the bytes the backend's reads load.
    { b.count_walks(rays) } -> std::same_as<walk_totals>;
};

} // namespace shell
