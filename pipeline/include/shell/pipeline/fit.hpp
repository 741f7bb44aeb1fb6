/// Structures sized before they are built: refused beyond --max-memory or beyond what the OpenCL
/// device can hold in one buffer, and a Shell's layout chosen as the fastest that fits.
#pragma once

#include "shell/backends/opencl.hpp"
#include "shell/pipeline/choices.hpp"
#include "shell/shell.hpp"

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

namespace shell::pipeline {

inline std::string megabytes(std::uint64_t bytes) {
    char text[48];
    std::snprintf(text, sizeof text, "%.1f MB", double(bytes) / 1e6);
    return text;
}

/// Refuses, before it is built, a structure of `bytes` beyond `max_memory` (0: no limit) or
/// beyond what the OpenCL device (if any) can hold in one buffer.
inline void check_fits(const std::string& what, std::uint64_t bytes, std::uint64_t max_memory,
                       const opencl::device_info* device) {
    if (max_memory && bytes > max_memory)
        throw std::invalid_argument(what + " would take " + megabytes(bytes) + " (" +
                                    std::to_string(bytes) + " bytes), more than --max-memory " +
                                    std::to_string(max_memory) + " bytes");
    if (device && (bytes > device->max_allocation || bytes > device->global_memory))
        throw std::invalid_argument(
            what + " would take " + megabytes(bytes) + "; " + device->name + " holds at most " +
            megabytes(std::min<std::uint64_t>(device->max_allocation, device->global_memory)) +
            " in one buffer");
}

/// A partition's Shell in layout L, planned and checked against the limits before it is built.
template <shell_layout L, attribute A>
shell_structure<A, L> planned_shell(const shell::partition<A>& parts, std::uint64_t max_memory,
                                    const opencl::device_info* device) {
    const shell_plan<L> plan = plan_shell<L>(parts);
    check_fits("the " + std::string(L::name) + "-layout Shell of " +
                   std::to_string(parts.regions()) + " regions",
               plan.bytes(), max_memory, device);
    return build_shell<A, L>(parts, plan);
}

/// Calls f(std::type_identity<L>{}, plan) with the layout `layout` names, or without one the
/// fastest (shell::layouts, fastest first) whose plan of `parts`, `copies` times over, fits
/// `max_memory` and the device (planned one by one, nothing built), adding a line to `explain` for
/// each layout planned. Throws, with the numbers, if none fits.
template <attribute A, class F>
void with_fitting_layout(const shell::partition<A>& parts, const std::string& layout,
                         std::uint64_t max_memory, const opencl::device_info* device,
                         std::vector<std::string>& explain, F&& f, int copies = 1) {
    // A certified tolerance builds the same Shell twice: over the values and over the bound's.
    const std::string also = copies > 1 ? " and its certified bound's" : "";
    auto what = [&](const char* name) {
        return "the " + std::string(name) + "-layout Shell of " + std::to_string(parts.regions()) +
               " regions" + also;
    };
    if (!layout.empty() || (!max_memory && !device)) {
        with_layout(layout.empty() ? std::string(paper_layout::name) : layout, [&](auto tag) {
            using L = typename decltype(tag)::type;
            const shell_plan<L> plan = plan_shell<L>(parts);
            check_fits(what(L::name), std::uint64_t(copies) * plan.bytes(), max_memory, device);
            f(tag, plan);
        });
        return;
    }
    std::string refused;
    const bool fitted = any_layout([&](auto tag) {
        using L = typename decltype(tag)::type;
        const shell_plan<L> plan = plan_shell<L>(parts);
        const std::uint64_t bytes = std::uint64_t(copies) * plan.bytes();
        try {
            check_fits(what(L::name), bytes, max_memory, device);
        } catch (const std::invalid_argument& e) {
            explain.push_back(std::string("layout ") + L::name + ": planned " + megabytes(bytes) +
                              ", does not fit");
            refused = e.what();
            return false;
        }
        explain.push_back(std::string("layout ") + L::name + ": planned " + megabytes(bytes) +
                          ", fits: chosen");
        f(tag, plan);
        return true;
    });
    if (!fitted) throw std::invalid_argument(refused + " (the smallest layout)");
}

} // namespace shell::pipeline
