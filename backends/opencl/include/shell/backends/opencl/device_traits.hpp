/// What each structure and attribute is on an OpenCL device: the attribute's decoding in OpenCL C,
/// a structure's kernels, layout, buffers and bytes per read, the walk kernels' arguments by name,
/// the profiling timings, and the host's record layout the device checks its own against.
#pragma once

#include "shell/backends/opencl/devices.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/device/records.h"
#include "shell/mesh.hpp"
#include "shell/shell_structure.hpp"
#include "shell/walker.hpp"

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace shell::opencl {

/// How a device turns an attribute's 32 bits into the value a path integral sums: an OpenCL C
/// expression of `bits`. Specialise it for your own attribute policy.
template <attribute A>
struct device_attribute;
template <>
struct device_attribute<density> {
    static constexpr const char* decode = "as_float(bits)";
};
template <>
struct device_attribute<label> {
    static constexpr const char* decode = "(float)(bits)";
};
/// An object list's id is a label too; its walks compile to the same program.
template <>
struct device_attribute<object_list> : device_attribute<label> {};

/// What a structure puts on the device: its kernels' name prefix, the Shell unit layout its
/// program is built for (SHELL_WALK_LAYOUT: a layout policy's name), its buffers (one or two),
/// and the bytes a walk's counted reads load.
template <class Structure>
struct device_traits;

template <attribute A, class Layout>
struct device_traits<shell_structure<A, Layout>> {
    static constexpr const char* kernels = "shell";
    static constexpr const char* layout = Layout::name;
    static std::vector<std::span<const std::byte>> buffers(const shell_structure<A, Layout>& s) {
        return {std::as_bytes(std::span(s.units))};
    }
    static std::uint64_t bytes(const shell_walk_counts& c) {
        return std::uint64_t(c.reads + c.extra_reads) * Layout::read_bytes();
    }
};

template <attribute A>
struct device_traits<kdrope_structure<A>> {
    static constexpr const char* kernels = "kdrope";
    static constexpr const char* layout = paper_layout::name;
    static std::vector<std::span<const std::byte>> buffers(const kdrope_structure<A>& s) {
        return {std::as_bytes(std::span(s.nodes)), std::as_bytes(std::span(s.leaves))};
    }
    /// A leaf read loads its 16-byte head and one 4-byte rope; a node read 8 bytes.
    static std::uint64_t bytes(const shell_walk_counts& c) {
        return std::uint64_t(c.reads) * 20u + std::uint64_t(c.extra_reads) * sizeof(kdrope_node);
    }
};

template <attribute A>
struct device_traits<dda_structure<A>> {
    static constexpr const char* kernels = "dda";
    static constexpr const char* layout = paper_layout::name;
    static std::vector<std::span<const std::byte>> buffers(const dda_structure<A>& s) {
        return {std::as_bytes(std::span(s.values))};
    }
    static std::uint64_t bytes(const shell_walk_counts& c) {
        return std::uint64_t(c.reads) * sizeof(std::uint32_t);
    }
};

/// Every walk kernel's arguments by position, as walks.cl's SHELL_WALK_KERNELS lays them out: the
/// structure's two buffers (a placeholder where it has one), the rays, their count, the grid's
/// size and spacing, the flag word, the output, then the mode's own inputs.
enum class kernel_arg : cl_uint {
    structure = 0, ///< and structure + 1
    rays = 2,
    ray_count = 3,
    grid_dims = 4,
    grid_spacing = 5,
    flags = 6,
    output = 7,
    visit_offsets = 8, ///< NAME_visits: where each ray's visits start
    channel_count = 8, ///< NAME_channels: lengths per ray
    weights = 8,       ///< dda_back_project: one per ray (its output is the volume)
    triangles = 8,     ///< NAME_hits: the mesh's triangles, its object lists, any or closest
    list_offsets = 9,
    list_items = 10,
    any_hit = 11,
};

/// Binds one kernel argument by name.
template <class T>
void bind(cl::Kernel& k, kernel_arg at, const T& value) {
    k.setArg(static_cast<cl_uint>(at), value);
}

/// Seconds spent on the device by the last call, from profiling events.
struct timing {
    double upload_s = 0.0;
    double kernel_s = 0.0;
    double download_s = 0.0;
};

inline double event_seconds(const cl::Event& e) {
    return double(e.getProfilingInfo<CL_PROFILING_COMMAND_END>() -
                  e.getProfilingInfo<CL_PROFILING_COMMAND_START>()) *
           1e-9;
}

/// The host's sizes and offsets of the shared records, in SHELL_DEVICE_LAYOUT's order.
inline std::vector<cl_uint> host_layout() {
    std::vector<cl_uint> out;
#define SHELL_HOST_SIZE(type) out.push_back(cl_uint(sizeof(type)));
#define SHELL_HOST_FIELD(type, member) out.push_back(cl_uint(offsetof(type, member)));
    SHELL_DEVICE_LAYOUT(SHELL_HOST_SIZE, SHELL_HOST_FIELD)
#undef SHELL_HOST_SIZE
#undef SHELL_HOST_FIELD
    return out;
}

} // namespace shell::opencl
