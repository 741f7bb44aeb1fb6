/// What each attribute is on an OpenCL device (its decoding in OpenCL C), the walk kernels'
/// arguments by name, the profiling timings, and the host's record layout the device checks its
/// own against. What a structure is on a device (its kernels' name, program layout, buffers and
/// bytes per read) is its shell::structure_traits, the same for every backend.
#pragma once

#include "shell/backends/opencl/devices.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/device/records.h"
#include "shell/mesh.hpp"
#include "shell/shell_structure.hpp"
#include "shell/walker.hpp"

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <iterator>
#include <span>
#include <stdexcept>
#include <string>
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

/// Every walk kernel's arguments, as walks.cl's SHELL_WALK_KERNELS lays them out: the
/// structure's two buffers (a placeholder where it has one), the rays, their count, the grid's
/// size and spacing, the flag word, the output, then the mode's own inputs. kernel_arg_at gives
/// each its position and the name its parameter has in walks.cl: every program is built with
/// argument information, check_kernel_args holds each kernel's parameters to these names, and
/// bind() binds an argument only where the kernel's parameter there carries its name.
enum class kernel_arg {
    structure, ///< and the position after it
    rays,
    ray_count,
    grid_dims,
    grid_spacing,
    flags,
    output,
    visit_offsets,  ///< NAME_visits: where each ray's visits start
    channel_count,  ///< NAME_channels, dda_label_integrals: channels per ray
    voxel_channels, ///< dda_label_integrals: each voxel's channel
    weights,        ///< dda_back_project: one per ray (its output is the volume)
    triangles,      ///< NAME_hits: the mesh's triangles, its object lists, any or closest
    list_offsets,
    list_items,
    any_hit,
};

/// Where a kernel argument stands and what walks.cl names it.
struct kernel_arg_place {
    cl_uint position;
    const char* name;
};

/// kernel_arg's places, in its order.
inline constexpr kernel_arg_place kernel_arg_places[] = {
    {0, "units, nodes or values"},
    {2, "rays"},
    {3, "n"},
    {4, "dims"},
    {5, "spacing"},
    {6, "flags"},
    {7, "output"},
    {8, "offsets"},
    {8, "channels"},
    {9, "voxel_channels"},
    {8, "weights"},
    {8, "triangles"},
    {9, "list_offsets"},
    {10, "list_items"},
    {11, "any_hit"},
};
static_assert(std::size(kernel_arg_places) == std::size_t(kernel_arg::any_hit) + 1);

constexpr kernel_arg_place kernel_arg_at(kernel_arg a) {
    return kernel_arg_places[static_cast<std::size_t>(a)];
}

/// Argument `position` of kernel k as the program's argument information names it.
inline std::string kernel_arg_name_of(const cl::Kernel& k, cl_uint position) {
    // The string the driver returns may carry its terminating NUL.
    return k.getArgInfo<CL_KERNEL_ARG_NAME>(position).c_str();
}

inline std::string kernel_name_of(const cl::Kernel& k) {
    return k.getInfo<CL_KERNEL_FUNCTION_NAME>().c_str();
}

/// Throws std::logic_error unless every walk kernel of `program` (every kernel but the layout
/// probe) takes the structure's two buffers, then at each later position an argument that
/// kernel_arg places there, by name.
inline void check_kernel_args(cl::Program program) {
    std::vector<cl::Kernel> kernels;
    program.createKernels(&kernels);
    const cl_uint first = kernel_arg_at(kernel_arg::rays).position;
    for (const cl::Kernel& k : kernels) {
        const std::string kernel = kernel_name_of(k);
        if (kernel == "shell_layout_probe") continue;
        const cl_uint count = k.getInfo<CL_KERNEL_NUM_ARGS>();
        if (count <= kernel_arg_at(kernel_arg::output).position)
            throw std::logic_error("OpenCL: kernel " + kernel + " has " + std::to_string(count) +
                                   " arguments, fewer than opencl::kernel_arg lays out");
        for (cl_uint i = first; i < count; ++i) {
            const std::string name = kernel_arg_name_of(k, i);
            const auto placed = [&](const kernel_arg_place& p) {
                return p.position == i && name == p.name;
            };
            if (std::none_of(std::begin(kernel_arg_places), std::end(kernel_arg_places), placed))
                throw std::logic_error("OpenCL: argument " + std::to_string(i) + " of kernel " +
                                       kernel + " is named " + name +
                                       ", which opencl::kernel_arg does not place there");
        }
    }
}

/// Binds one kernel argument where kernel_arg places it, once the kernel's parameter there is
/// found to carry its name. The structure's buffers bind by position alone (their names differ
/// by structure).
template <class T>
void bind(cl::Kernel& k, kernel_arg a, const T& value) {
    const kernel_arg_place place = kernel_arg_at(a);
    if (a != kernel_arg::structure && kernel_arg_name_of(k, place.position) != place.name)
        throw std::logic_error("OpenCL: argument " + std::to_string(place.position) +
                               " of kernel " + kernel_name_of(k) + " is not " + place.name);
    k.setArg(place.position, value);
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
