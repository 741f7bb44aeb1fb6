/// The OpenCL backend: Shell, Kd-rope and 3D-DDA walks on any OpenCL 1.2 device — the NVIDIA
/// driver on GPUs, PoCL on CPUs — with the scalar backend's per-step code compiled in float.
///
///     shell::opencl::context gpu;             // $SHELL_OPENCL_DEVICE, else the first GPU
///     auto resident = gpu.upload(structure);  // the structure, once; it must outlive `resident`
///     std::vector<float> drr = resident.path_integrals(rays);
///     double kernel_s = resident.last_timing().kernel_s;  // from profiling events
///
///     auto mesh = gpu.upload_mesh(scene);     // a mesh scene's triangles and object lists
///     std::vector<shell::hit> hits = resident.first_hits(rays, mesh, /*any=*/false);
///
/// Every failure is a shell::opencl::error (or invalid_ray) with a one-line reason: no platform,
/// no device matching the request, a kernel build failure (with the build log), a structure or
/// batch larger than the device's memory, host and device disagreeing on a record's layout, a
/// walk that broke its step bound. Nothing falls back silently to another device.
#pragma once

#include "shell/backends/opencl/walks_source.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/device/records.h"
#include "shell/mesh.hpp"
#include "shell/parallel.hpp"
#include "shell/queries.hpp"
#include "shell/ray.hpp"
#include "shell/shell_structure.hpp"
#include "shell/walker.hpp"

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
#include <array>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <map>
#include <memory>
#include <mutex>
#include <ostream>
#include <span>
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
/// program is built for, its buffers, and the bytes a walk's counted reads load.
template <class Structure>
struct device_traits;

template <attribute A, class Layout>
struct device_traits<shell_structure<A, Layout>> {
    static constexpr const char* kernels = "shell";
    static constexpr int layout = Layout::id;
    static std::vector<std::span<const std::byte>> buffers(const shell_structure<A, Layout>& s) {
        return {std::as_bytes(std::span(s.units))};
    }
    static std::uint64_t bytes(const shell_walk_counts& c) {
        return std::uint64_t(c.reads + c.extra_reads) * sizeof(shell_unit);
    }
};

template <attribute A>
struct device_traits<kdrope_structure<A>> {
    static constexpr const char* kernels = "kdrope";
    static constexpr int layout = SHELL_LAYOUT_PAPER;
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
    static constexpr int layout = SHELL_LAYOUT_PAPER;
    static std::vector<std::span<const std::byte>> buffers(const dda_structure<A>& s) {
        return {std::as_bytes(std::span(s.values))};
    }
    static std::uint64_t bytes(const shell_walk_counts& c) {
        return std::uint64_t(c.reads) * sizeof(std::uint32_t);
    }
};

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

/// A valid ray as a device walks it (shell_ray_record), computed in double. Throws invalid_ray
/// where float cannot carry it: a direction whose every component underflows, an origin beyond
/// float's range.
inline shell_ray_record device_record(const grid& g, const ray& r) {
    shell_ray_record out;
    bool moves = false;
    for (int a = 0; a < 3; ++a) {
        const double o = (double(r.origin[a]) - g.origin[a]) / g.spacing[a] + 0.5;
        out.origin[a] = float(o);
        out.direction[a] = float(double(r.direction[a]) / g.spacing[a]);
        if (!std::isfinite(out.origin[a]))
            throw invalid_ray("invalid ray: origin is beyond the device's float range");
        moves = moves || std::isfinite(1.0f / out.direction[a]);
    }
    if (!moves)
        throw invalid_ray("invalid ray: direction vanishes at the device's float precision");
    out.t_min = r.t_min;
    out.t_max = r.t_max;
    return out;
}

/// Rays on the device for one grid, in batches that respect the device's largest allocation.
class device_rays {
  public:
    std::size_t size() const { return count_; }
    const shell::grid& grid() const { return grid_; }
    /// Device seconds the upload took.
    double upload_seconds() const { return upload_s_; }
    /// Host seconds spent validating the rays and taking them to index space.
    double prepare_seconds() const { return prepare_s_; }

  private:
    friend class context;
    template <class>
    friend class resident;
    struct batch {
        cl::Buffer buffer;
        std::size_t first = 0;
        std::size_t count = 0;
    };
    std::vector<batch> batches_;
    std::size_t count_ = 0;
    shell::grid grid_;
    double upload_s_ = 0.0;
    double prepare_s_ = 0.0;
};

template <class Structure>
class resident;

/// A mesh scene's triangles and object lists on one device, for first-hit walks.
class device_mesh {
  public:
    const mesh_scene& scene() const { return *scene_; }
    std::size_t bytes() const { return bytes_; }

  private:
    friend class context;
    template <class>
    friend class resident;
    const mesh_scene* scene_ = nullptr;
    cl::Buffer triangles_, offsets_, items_;
    std::size_t bytes_ = 0;
};

/// One device, its queue (with profiling) and its compiled programs.
class context {
  public:
    /// Opens the device `request` names (see select_device) and reports it on `log`, if given.
    explicit context(std::string_view request = {}, std::ostream* log = nullptr)
        : context(select_device(request), log, 0) {}

    /// Opens one device of devices().
    static std::unique_ptr<context> open(device_info device, std::ostream* log = nullptr) {
        return std::unique_ptr<context>(new context(std::move(device), log, 0));
    }

    const device_info& device() const { return device_; }
    /// Work-group size of every launch; 0 lets the driver choose.
    std::size_t work_group_size = 0;
    /// Wall-clock seconds spent compiling programs so far.
    double compile_seconds() const { return compile_s_; }

    /// Uploads a structure; `s` must outlive the result, which maps walks back to its regions.
    template <class Structure>
    resident<Structure> upload(const Structure& s);

    /// Uploads a mesh scene's triangles and object lists; `s` must outlive the result.
    device_mesh upload_mesh(const mesh_scene& s) {
        device_mesh out;
        out.scene_ = &s;
        auto put = [&](cl::Buffer& buffer, std::span<const std::byte> bytes, const char* what) {
            buffer = allocate(bytes.size(), what);
            checked(std::string("uploading ") + what, [&] {
                if (!bytes.empty())
                    queue_.enqueueWriteBuffer(buffer, CL_TRUE, 0, bytes.size(), bytes.data());
            });
            out.bytes_ += bytes.size();
        };
        put(out.triangles_, std::as_bytes(std::span(s.triangles)), "the mesh's triangles");
        put(out.offsets_, std::as_bytes(std::span(s.lists.offsets)), "the object list offsets");
        put(out.items_, std::as_bytes(std::span(s.lists.items)), "the object lists");
        return out;
    }

    /// Validates the rays, takes them to the grid's index space and copies them to the device.
    device_rays upload(std::span<const ray> rays, const grid& g) {
        const auto start = std::chrono::steady_clock::now();
        require_valid(rays);
        std::vector<shell_ray_record> records(rays.size());
        std::atomic<std::size_t> first_bad{rays.size()};
        std::string problem;
        std::mutex problem_mutex;
        parallel_for(rays.size(), [&](std::size_t i) {
            try {
                records[i] = device_record(g, rays[i]);
            } catch (const invalid_ray& e) {
                const std::lock_guard lock(problem_mutex);
                if (i < first_bad) {
                    first_bad = i;
                    problem = e.what();
                }
            }
        });
        if (first_bad < rays.size())
            throw invalid_ray("ray " + std::to_string(first_bad.load()) + " is " + problem);
        device_rays out;
        out.count_ = rays.size();
        out.grid_ = g;
        out.prepare_s_ =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        const std::size_t per_batch = std::size_t(std::min<std::uint64_t>(
            device_.max_allocation / sizeof(shell_ray_record), std::uint64_t(1) << 24));
        for (std::size_t first = 0; first < rays.size(); first += per_batch) {
            const std::size_t count = std::min(per_batch, rays.size() - first);
            const std::size_t bytes = count * sizeof(shell_ray_record);
            cl::Event done;
            cl::Buffer buffer = allocate(bytes, "a batch of rays");
            checked("uploading rays", [&] {
                queue_.enqueueWriteBuffer(buffer, CL_TRUE, 0, bytes, records.data() + first,
                                          nullptr, &done);
            });
            out.upload_s_ += event_seconds(done);
            out.batches_.push_back({buffer, first, count});
        }
        return out;
    }

    /// Options every program is built with: OpenCL C 1.2, then $SHELL_OPENCL_OPTIONS (a vendor's
    /// tuning flags, e.g. -cl-nv-maxrregcount=N), then `extra_build_options`.
    std::string build_options() const {
        std::string options = "-cl-std=CL1.2";
        if (const char* env = std::getenv("SHELL_OPENCL_OPTIONS"); env && *env)
            options += std::string(" ") + env;
        if (!extra_build_options.empty()) options += " " + extra_build_options;
        return options;
    }
    /// Appended to the build options of programs compiled from now on.
    std::string extra_build_options;

    /// The walks' program for an attribute decoding and a Shell unit layout (SHELL_LAYOUT_*),
    /// compiled on first use; its record layouts are checked against the host's before it is
    /// returned.
    const cl::Program& program(const std::string& decode, int layout = SHELL_LAYOUT_PAPER) {
        const std::string defines = "#define SHELL_DECODE(bits) (" + decode + ")\n" +
                                    "#define SHELL_LAYOUT " + std::to_string(layout) + "\n";
        const std::string key = build_options() + "\n" + defines;
        auto found = programs_.find(key);
        if (found != programs_.end()) return found->second;
        const std::string source = defines + kernels::walks;
        const auto start = std::chrono::steady_clock::now();
        cl::Program program =
            checked("creating the program", [&] { return cl::Program(context_, source); });
        try {
            program.build(std::vector<cl::Device>{device_.handle}, build_options().c_str());
        } catch (const cl::Error& e) {
            std::string log;
            try {
                log = program.getBuildInfo<CL_PROGRAM_BUILD_LOG>(device_.handle).c_str();
            } catch (const cl::Error&) {
                log = "(no build log)";
            }
            throw error("OpenCL: kernel build failed on " + device_.name + " (" +
                        status_name(e.err()) + "):\n" + log);
        }
        compile_s_ +=
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        check_layout(program);
        return programs_.emplace(key, std::move(program)).first->second;
    }

    /// A buffer of `bytes`, refused with the numbers when the device cannot hold it.
    cl::Buffer allocate(std::size_t bytes, const std::string& what) {
        if (bytes > device_.max_allocation || bytes > device_.global_memory)
            throw error("OpenCL: " + what + " needs " + std::to_string(bytes >> 20) + " MiB; " +
                        device_.name + " allocates at most " +
                        std::to_string(device_.max_allocation >> 20) + " MiB at once");
        return checked("allocating " + std::to_string(bytes) + " bytes for " + what, [&] {
            return cl::Buffer(context_, CL_MEM_READ_WRITE, std::max<std::size_t>(bytes, 1));
        });
    }

    cl::CommandQueue& queue() { return queue_; }

    /// The device's sizes and offsets of the shared records, in SHELL_DEVICE_LAYOUT's order, as
    /// the program's probe kernel reads them.
    std::vector<cl_uint> device_layout(const cl::Program& program) {
        std::vector<cl_uint> out(host_layout().size());
        checked("probing record layouts", [&] {
            cl::Buffer buffer = allocate(out.size() * sizeof(cl_uint), "the layout probe");
            cl::Kernel probe(program, "shell_layout_probe");
            probe.setArg(0, buffer);
            queue_.enqueueNDRangeKernel(probe, cl::NullRange, cl::NDRange(1));
            queue_.enqueueReadBuffer(buffer, CL_TRUE, 0, out.size() * sizeof(cl_uint), out.data());
        });
        return out;
    }

  private:
    context(device_info device, std::ostream* log, int) : device_(std::move(device)) {
        checked("creating a context on " + device_.name, [&] {
            context_ = cl::Context(device_.handle);
            queue_ = cl::CommandQueue(context_, device_.handle, CL_QUEUE_PROFILING_ENABLE);
        });
        if (log)
            *log << "OpenCL device [" << device_.index << "]: " << device_.description() << "\n";
    }

    /// Throws unless the device's sizes and offsets of the shared records equal the host's.
    void check_layout(const cl::Program& program) {
        const std::vector<cl_uint> host = host_layout(), device = device_layout(program);
        for (std::size_t i = 0; i < host.size(); ++i)
            if (host[i] != device[i])
                throw error("OpenCL: " + device_.name +
                            " lays out the shared records differently from the host (entry " +
                            std::to_string(i) + " of SHELL_DEVICE_LAYOUT: host " +
                            std::to_string(host[i]) + ", device " + std::to_string(device[i]) +
                            ")");
    }

    device_info device_;
    cl::Context context_;
    cl::CommandQueue queue_;
    std::map<std::string, cl::Program> programs_;
    double compile_s_ = 0.0;
};

/// A structure on one device, ready to walk rays.
template <class Structure>
class resident {
    using traits = device_traits<Structure>;
    using A = typename Structure::attribute_type;

  public:
    resident(context& c, const Structure& s) : context_(&c), structure_(&s) {
        program_ = c.program(device_attribute<A>::decode, traits::layout);
        for (std::span<const std::byte> bytes : traits::buffers(s)) {
            cl::Buffer b = c.allocate(bytes.size(), std::string(traits::kernels) + " structure");
            cl::Event done;
            checked("uploading the structure", [&] {
                c.queue().enqueueWriteBuffer(b, CL_TRUE, 0, bytes.size(), bytes.data(), nullptr,
                                             &done);
            });
            upload_s_ += event_seconds(done);
            bytes_ += bytes.size();
            buffers_.push_back(b);
        }
        for (int a = 0; a < 3; ++a) {
            dims_.s[a] = s.grid.dims[a];
            spacing_.s[a] = cl_float(s.grid.spacing[a]);
        }
        dims_.s[3] = 0;
        spacing_.s[3] = 0.0f;
    }

    std::size_t bytes() const { return bytes_; }
    double upload_seconds() const { return upload_s_; }
    const timing& last_timing() const { return last_; }

    std::vector<float> path_integrals(const device_rays& rays) {
        std::vector<float> out(rays.size());
        run<float>(rays, "_integrals", out.data());
        return out;
    }
    std::vector<float> path_integrals(std::span<const ray> rays) {
        return path_integrals(context_->upload(rays, structure_->grid));
    }

    /// Per ray: regions visited, per-region reads and other reads (an instrumented run).
    std::vector<shell_walk_counts> walk_counts(const device_rays& rays) {
        std::vector<shell_walk_counts> out(rays.size());
        run<shell_walk_counts>(rays, "_counts", out.data());
        return out;
    }

    /// What the paper counts, summed over the rays; bytes as the device's loads fetch them.
    walk_totals count_walks(const device_rays& rays) {
        walk_totals totals;
        totals.rays = rays.size();
        for (const shell_walk_counts& c : walk_counts(rays)) {
            totals.regions += c.regions;
            totals.reads += c.reads + c.extra_reads;
            totals.passes += c.passes;
            totals.bytes += traits::bytes(c);
        }
        return totals;
    }

    /// The regions each ray crosses with positive length, in region ids (as scalar::region_lists).
    std::vector<std::vector<region_segment>> region_lists(std::span<const ray> rays) {
        const device_rays uploaded = context_->upload(rays, structure_->grid);
        const std::vector<shell_walk_counts> counts = walk_counts(uploaded);
        std::vector<std::vector<region_segment>> lists(rays.size());
        for (const auto& b : uploaded.batches_) {
            std::vector<cl_uint> offsets(b.count + 1, 0);
            for (std::size_t i = 0; i < b.count; ++i) {
                const std::uint64_t next = std::uint64_t(offsets[i]) + counts[b.first + i].regions;
                if (next > 0xFFFFFFFFu)
                    throw error("OpenCL: region lists of one batch exceed 2^32");
                offsets[i + 1] = cl_uint(next);
            }
            std::vector<shell_visit_record> visits(std::max<std::size_t>(offsets.back(), 1));
            cl::Buffer offset_buffer =
                context_->allocate(offsets.size() * sizeof(cl_uint), "region list offsets");
            cl::Buffer visit_buffer =
                context_->allocate(visits.size() * sizeof(shell_visit_record), "region lists");
            checked("listing regions", [&] {
                context_->queue().enqueueWriteBuffer(
                    offset_buffer, CL_TRUE, 0, offsets.size() * sizeof(cl_uint), offsets.data());
                cl::Kernel k = kernel("_visits", b);
                k.setArg(arg_ + 4, offset_buffer);
                k.setArg(arg_ + 5, visit_buffer);
                k.setArg(arg_ + 6, flags_);
                launch(k, b.count);
                context_->queue().enqueueReadBuffer(visit_buffer, CL_TRUE, 0,
                                                    visits.size() * sizeof(shell_visit_record),
                                                    visits.data());
            });
            check_flags();
            for (std::size_t i = 0; i < b.count; ++i) {
                std::vector<region_segment>& list = lists[b.first + i];
                for (cl_uint k = offsets[i]; k < offsets[i + 1]; ++k) {
                    const shell_visit_record& v = visits[k];
                    if (v.t_exit > v.t_enter)
                        list.push_back({structure_->region_of_base(v.handle), double(v.t_enter),
                                        double(v.t_exit), v.attribute});
                }
            }
        }
        return lists;
    }

    /// First hits on a mesh scene whose object lists this structure's attributes index: the
    /// closest hit of each ray in [t_min, t_max], or with `any` whether it hits at all there
    /// (the triangle of some hit, t and barycentrics of that hit).
    std::vector<hit> first_hits(const device_rays& rays, const device_mesh& mesh, bool any) {
        const grid& g = mesh.scene().grid;
        if (g.dims != structure_->grid.dims || g.spacing != structure_->grid.spacing ||
            g.origin != structure_->grid.origin)
            throw error("OpenCL: the mesh scene lies on another grid than the structure");
        std::vector<shell_hit_record> records(rays.size());
        run<shell_hit_record>(rays, "_hits", records.data(), [&](cl::Kernel& k) {
            k.setArg(arg_ + 4, mesh.triangles_);
            k.setArg(arg_ + 5, mesh.offsets_);
            k.setArg(arg_ + 6, mesh.items_);
            k.setArg(arg_ + 7, cl_int(any ? 1 : 0));
            return arg_ + 8;
        });
        std::vector<hit> out(rays.size());
        for (std::size_t i = 0; i < out.size(); ++i) {
            const shell_hit_record& r = records[i];
            if (r.triangle != SHELL_NO_TRIANGLE) out[i] = {r.t, r.triangle, r.u, r.v};
        }
        return out;
    }
    std::vector<hit> first_hits(std::span<const ray> rays, const device_mesh& mesh, bool any) {
        return first_hits(context_->upload(rays, structure_->grid), mesh, any);
    }

  private:
    /// The kernel `suffix` with the structure, the batch's rays and the grid's size; its outputs
    /// go at arg_ + 4 onwards.
    cl::Kernel kernel(const char* suffix, const device_rays::batch& b) {
        cl::Kernel k(program_, (std::string(traits::kernels) + suffix).c_str());
        cl_uint arg = 0;
        for (const cl::Buffer& buffer : buffers_) k.setArg(arg++, buffer);
        arg_ = arg;
        k.setArg(arg++, b.buffer);
        k.setArg(arg++, cl_uint(b.count));
        k.setArg(arg++, dims_);
        k.setArg(arg++, spacing_);
        if (!flags_()) flags_ = context_->allocate(sizeof(cl_uint), "the flag word");
        const cl_uint zero = 0;
        context_->queue().enqueueWriteBuffer(flags_, CL_TRUE, 0, sizeof zero, &zero);
        return k;
    }

    void launch(cl::Kernel& k, std::size_t count) {
        const std::size_t local = context_->work_group_size;
        const std::size_t global = local ? (count + local - 1) / local * local : count;
        cl::Event done;
        context_->queue().enqueueNDRangeKernel(k, cl::NullRange, cl::NDRange(global),
                                               local ? cl::NDRange(local) : cl::NullRange, nullptr,
                                               &done);
        done.wait();
        last_.kernel_s += event_seconds(done);
    }

    /// Runs the kernel `suffix` over every batch, each writing one T per ray into out. `inputs`
    /// sets the kernel's further inputs from arg_ + 4 and returns the argument after them.
    template <class T, class Inputs>
    void run(const device_rays& rays, const char* suffix, T* out, Inputs&& inputs) {
        const grid& g = structure_->grid;
        if (rays.grid().dims != g.dims || rays.grid().spacing != g.spacing ||
            rays.grid().origin != g.origin)
            throw error("OpenCL: these rays were uploaded for another grid");
        last_ = timing{rays.upload_seconds(), 0.0, 0.0};
        for (const auto& b : rays.batches_) {
            checked(std::string("running ") + traits::kernels + suffix, [&] {
                cl::Buffer results = context_->allocate(b.count * sizeof(T), "results");
                cl::Kernel k = kernel(suffix, b);
                const cl_uint at = inputs(k);
                k.setArg(at, results);
                k.setArg(at + 1, flags_);
                launch(k, b.count);
                cl::Event done;
                context_->queue().enqueueReadBuffer(results, CL_TRUE, 0, b.count * sizeof(T),
                                                    out + b.first, nullptr, &done);
                last_.download_s += event_seconds(done);
            });
            check_flags();
        }
    }

    template <class T>
    void run(const device_rays& rays, const char* suffix, T* out) {
        run<T>(rays, suffix, out, [&](cl::Kernel&) { return arg_ + 4; });
    }

    void check_flags() {
        cl_uint flags = 0;
        checked("reading the flag word", [&] {
            context_->queue().enqueueReadBuffer(flags_, CL_TRUE, 0, sizeof flags, &flags);
        });
        if (flags & SHELL_FLAG_STEP_BOUND)
            throw std::logic_error(std::string(traits::kernels) +
                                   " device walk exceeded its step bound");
        if (flags & SHELL_FLAG_DEGENERATE_RAY)
            throw invalid_ray("invalid ray: a direction vanishes at the device's float precision");
    }

    context* context_;
    const Structure* structure_;
    cl::Program program_;
    std::vector<cl::Buffer> buffers_;
    cl::Buffer flags_;
    cl_uint arg_ = 0;
    cl_int4 dims_{};
    cl_float4 spacing_{};
    std::size_t bytes_ = 0;
    double upload_s_ = 0.0;
    timing last_;
};

template <class Structure>
resident<Structure> context::upload(const Structure& s) {
    return resident<Structure>(*this, s);
}

/// Path integrals of rays through a structure on the device `request` names (one-shot use; keep a
/// context and a resident structure to trace many batches).
template <class Structure>
std::vector<float> path_integrals(const Structure& s, std::span<const ray> rays,
                                  std::string_view request = {}) {
    context c(request);
    return c.upload(s).path_integrals(rays);
}

} // namespace shell::opencl
