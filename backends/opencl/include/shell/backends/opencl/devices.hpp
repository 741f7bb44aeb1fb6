/// The OpenCL devices: every device of every platform, the one a request names, and the one-line
/// error every failure of the OpenCL backend throws (shell/backends/opencl.hpp).
#pragma once

#ifndef CL_HPP_TARGET_OPENCL_VERSION
#define CL_HPP_TARGET_OPENCL_VERSION 120
#endif
#ifndef CL_HPP_MINIMUM_OPENCL_VERSION
#define CL_HPP_MINIMUM_OPENCL_VERSION 120
#endif
#ifndef CL_HPP_ENABLE_EXCEPTIONS
#define CL_HPP_ENABLE_EXCEPTIONS
#endif
#include <CL/opencl.hpp>

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace shell::opencl {

/// Anything the OpenCL backend cannot do, with the reason.
struct error : std::runtime_error {
    using std::runtime_error::runtime_error;
};

/// The name of an OpenCL status code.
inline std::string status_name(cl_int status) {
    switch (status) {
    case CL_DEVICE_NOT_FOUND:
        return "CL_DEVICE_NOT_FOUND";
    case CL_MEM_OBJECT_ALLOCATION_FAILURE:
        return "CL_MEM_OBJECT_ALLOCATION_FAILURE";
    case CL_OUT_OF_RESOURCES:
        return "CL_OUT_OF_RESOURCES";
    case CL_OUT_OF_HOST_MEMORY:
        return "CL_OUT_OF_HOST_MEMORY";
    case CL_BUILD_PROGRAM_FAILURE:
        return "CL_BUILD_PROGRAM_FAILURE";
    case CL_INVALID_BUFFER_SIZE:
        return "CL_INVALID_BUFFER_SIZE";
    case CL_INVALID_WORK_GROUP_SIZE:
        return "CL_INVALID_WORK_GROUP_SIZE";
    case CL_INVALID_KERNEL_NAME:
        return "CL_INVALID_KERNEL_NAME";
    case -1001:
        return "CL_PLATFORM_NOT_FOUND_KHR";
    default:
        return "OpenCL status " + std::to_string(status);
    }
}

/// Runs f, turning the C++ bindings' exceptions into an error saying what was being done.
template <class F>
auto checked(const std::string& doing, F&& f) -> decltype(f()) {
    try {
        return f();
    } catch (const cl::Error& e) {
        throw error("OpenCL: " + doing + " failed: " + e.what() + " returned " +
                    status_name(e.err()));
    }
}

/// One device of one platform, as `devices()` lists them.
struct device_info {
    std::size_t index = 0; ///< position in devices(): what a numeric request names
    std::string platform;
    std::string name;
    std::string version;
    bool gpu = false;
    std::uint64_t global_memory = 0;
    std::uint64_t max_allocation = 0;
    unsigned compute_units = 0;
    cl::Device handle;

    /// Whether "platform / device" holds `text`, ignoring case (what a name request matches).
    bool matches(std::string_view text) const {
        auto lower = [](std::string s) {
            for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
            return s;
        };
        return lower(platform + " / " + name).find(lower(std::string(text))) != std::string::npos;
    }

    /// "platform / device (OpenCL version, N compute units, G GiB)".
    std::string description() const {
        return platform + " / " + name + " (" + version + ", " + std::to_string(compute_units) +
               " compute units, " + std::to_string(global_memory >> 20) + " MiB)";
    }
};

/// Every device of every platform, in the order the ICD loader reports them.
inline std::vector<device_info> devices() {
    std::vector<cl::Platform> platforms;
    try {
        cl::Platform::get(&platforms);
    } catch (const cl::Error& e) {
        throw error("OpenCL: no platform found (" + status_name(e.err()) +
                    "); install an ICD, e.g. Debian's pocl-opencl-icd, or a GPU driver");
    }
    std::vector<device_info> out;
    for (const cl::Platform& p : platforms) {
        std::vector<cl::Device> found;
        try {
            p.getDevices(CL_DEVICE_TYPE_ALL, &found);
        } catch (const cl::Error&) {
            continue; // a platform without devices
        }
        for (const cl::Device& d : found) {
            device_info info;
            info.index = out.size();
            info.platform = p.getInfo<CL_PLATFORM_NAME>().c_str();
            info.name = d.getInfo<CL_DEVICE_NAME>().c_str();
            info.version = d.getInfo<CL_DEVICE_VERSION>().c_str();
            info.gpu = (d.getInfo<CL_DEVICE_TYPE>() & CL_DEVICE_TYPE_GPU) != 0;
            info.global_memory = d.getInfo<CL_DEVICE_GLOBAL_MEM_SIZE>();
            info.max_allocation = d.getInfo<CL_DEVICE_MAX_MEM_ALLOC_SIZE>();
            info.compute_units = d.getInfo<CL_DEVICE_MAX_COMPUTE_UNITS>();
            info.handle = d;
            out.push_back(std::move(info));
        }
    }
    if (out.empty()) throw error("OpenCL: no device found on any platform");
    return out;
}

/// The device a request names: its index in devices(), or text found (ignoring case) in
/// "platform / device". An empty request reads $SHELL_OPENCL_DEVICE; with that unset too, the
/// first GPU, else the first device.
inline device_info select_device(std::string_view request = {}) {
    std::string wanted(request);
    if (wanted.empty())
        if (const char* env = std::getenv("SHELL_OPENCL_DEVICE")) wanted = env;
    std::vector<device_info> all = devices();
    auto listing = [&] {
        std::string text;
        for (const device_info& d : all)
            text += " [" + std::to_string(d.index) + "] " + d.platform + " / " + d.name + ";";
        return text;
    };
    if (wanted.empty()) {
        auto gpu = std::find_if(all.begin(), all.end(), [](const device_info& d) { return d.gpu; });
        return gpu != all.end() ? *gpu : all.front();
    }
    if (std::all_of(wanted.begin(), wanted.end(),
                    [](unsigned char c) { return std::isdigit(c); })) {
        const std::size_t index = std::stoul(wanted);
        if (index >= all.size())
            throw error("OpenCL: no device " + wanted + "; devices:" + listing());
        return all[index];
    }
    for (const device_info& d : all)
        if (d.matches(wanted)) return d;
    throw error("OpenCL: no device matches \"" + wanted + "\"; devices:" + listing());
}

} // namespace shell::opencl
