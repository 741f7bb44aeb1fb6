/// The OpenCL backend: Shell, Kd-rope and 3D-DDA walks on any OpenCL 1.2 device — the NVIDIA
/// driver on GPUs, PoCL on CPUs — with the scalar backend's per-step code compiled in float.
///
///     shell::opencl::context gpu;             // $SHELL_OPENCL_DEVICE, else the first GPU
///     auto resident = gpu.upload(structure);  // a copy, once (or pass a shared_ptr to share it)
///     std::vector<float> drr = resident.path_integrals(rays);
///     double kernel_s = resident.last_timing().kernel_s;  // from profiling events
///
///     auto dda = gpu.upload(shell::build_dda(voxels));   // gradients and the adjoint:
///     std::vector<shell::ray_gradient> g = dda.path_gradients(rays);
///     std::vector<float> adjoint = dda.back_project(rays, weights);
///
///     auto mesh = gpu.upload_mesh(scene);     // a mesh scene's triangles and object lists
///     std::vector<shell::hit> hits = resident.first_hits(rays, mesh, /*any=*/false);
///
/// Every failure is a shell::opencl::error (or invalid_ray) with a one-line reason: no platform,
/// no device matching the request, a kernel build failure (with the build log), a structure or
/// batch larger than the device's memory, host and device disagreeing on a record's layout, a
/// walk that broke its step bound. Nothing falls back silently to another device.
#pragma once

#include "shell/backend.hpp"
#include "shell/backends/opencl/device_traits.hpp"
#include "shell/backends/opencl/devices.hpp"
#include "shell/backends/opencl/session.hpp"
#include "shell/backends/opencl/walks_source.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/device/records.h"
#include "shell/gradients.hpp"
#include "shell/mesh.hpp"
#include "shell/parallel.hpp"
#include "shell/queries.hpp"
#include "shell/ray.hpp"
#include "shell/shell_structure.hpp"
#include "shell/walker.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <ostream>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace shell::opencl {

template <class Structure>
class resident;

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

    const device_info& device() const { return session_->device; }
    /// Work-group size of every launch from now on, by this context's uploads too; 0 lets the
    /// driver choose.
    void set_work_group_size(std::size_t size) { session_->work_group_size = size; }
    std::size_t work_group_size() const { return session_->work_group_size; }
    /// Wall-clock seconds spent compiling programs so far.
    double compile_seconds() const { return compile_s_; }

    /// Uploads a structure. The result shares `s` (and this device), so either may go first.
    template <class Structure>
    resident<std::remove_const_t<Structure>> upload(std::shared_ptr<Structure> s);
    /// Uploads a copy of a structure (pass a shared_ptr to share it instead).
    template <class Structure>
    resident<Structure> upload(const Structure& s) {
        return upload(std::make_shared<const Structure>(s));
    }

    /// Uploads a mesh scene's triangles and object lists.
    device_mesh upload_mesh(const mesh_scene& s) { return session_->upload_mesh(s); }

    /// Validates the rays, takes them to the grid's index space and copies them to the device.
    device_rays upload(std::span<const ray> rays, const grid& g) {
        return session_->upload_rays(rays, g);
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

    /// The walks' program for an attribute decoding and a Shell unit layout (a layout policy's
    /// name), compiled on first use; its record layouts are checked against the host's before it
    /// is returned.
    const cl::Program& program(const std::string& decode,
                               const std::string& layout = paper_layout::name) {
        const std::string defines = "#define SHELL_DECODE(bits) (" + decode + ")\n" +
                                    "#define SHELL_WALK_LAYOUT " + layout + "\n";
        const std::string key = build_options() + "\n" + defines;
        auto found = programs_.find(key);
        if (found != programs_.end()) return found->second;
        const std::string source = defines + kernels::walks;
        const auto start = std::chrono::steady_clock::now();
        cl::Program program =
            checked("creating the program", [&] { return cl::Program(session_->context, source); });
        try {
            // Argument information, for check_kernel_args and bind().
            program.build(std::vector<cl::Device>{device().handle},
                          (build_options() + " -cl-kernel-arg-info").c_str());
        } catch (const cl::Error& e) {
            std::string log;
            try {
                log = program.getBuildInfo<CL_PROGRAM_BUILD_LOG>(device().handle).c_str();
            } catch (const cl::Error&) {
                log = "(no build log)";
            }
            throw error("OpenCL: kernel build failed on " + device().name + " (" +
                        status_name(e.err()) + "):\n" + log);
        }
        compile_s_ +=
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        check_layout(program);
        check_kernel_args(program);
        dump_binary(program, layout, decode);
        return programs_.emplace(key, std::move(program)).first->second;
    }

    /// Where $SHELL_OPENCL_DUMP names a folder, each program built is written there as the device
    /// returns it (PTX on NVIDIA's driver, for ptxas and nvdisasm to report registers and
    /// instructions), named by layout and an FNV-1a hash of its decoding and build options.
    void dump_binary(const cl::Program& program, const std::string& layout,
                     const std::string& decode) const {
        const char* folder = std::getenv("SHELL_OPENCL_DUMP");
        if (!folder || !*folder) return;
        std::uint32_t hash = 2166136261u;
        for (char c : decode + build_options()) hash = (hash ^ std::uint8_t(c)) * 16777619u;
        const auto binaries = checked("reading the program binary",
                                      [&] { return program.getInfo<CL_PROGRAM_BINARIES>(); });
        char name[32];
        std::snprintf(name, sizeof name, "-%08x.bin", hash);
        const std::string path = std::string(folder) + "/" + layout + name;
        std::ofstream out(path, std::ios::binary);
        for (const auto& binary : binaries)
            out.write(reinterpret_cast<const char*>(binary.data()), std::streamsize(binary.size()));
        if (!out) throw error("OpenCL: could not write the program binary to " + path);
    }

    /// A buffer of `bytes`, refused with the numbers when the device cannot hold it.
    cl::Buffer allocate(std::size_t bytes, const std::string& what) {
        return session_->allocate(bytes, what);
    }

    cl::CommandQueue& queue() { return session_->queue; }

    /// The device's sizes and offsets of the shared records, in SHELL_DEVICE_LAYOUT's order, as
    /// the program's probe kernel reads them.
    std::vector<cl_uint> device_layout(const cl::Program& program) {
        std::vector<cl_uint> out(host_layout().size());
        checked("probing record layouts", [&] {
            cl::Buffer buffer = allocate(out.size() * sizeof(cl_uint), "the layout probe");
            cl::Kernel probe(program, "shell_layout_probe");
            probe.setArg(0, buffer);
            queue().enqueueNDRangeKernel(probe, cl::NullRange, cl::NDRange(1));
            queue().enqueueReadBuffer(buffer, CL_TRUE, 0, out.size() * sizeof(cl_uint), out.data());
        });
        return out;
    }

  private:
    template <class>
    friend class resident;

    context(device_info device, std::ostream* log, int)
        : session_(std::make_shared<detail::session>()) {
        session_->device = std::move(device);
        checked("creating a context on " + session_->device.name, [&] {
            session_->context = cl::Context(session_->device.handle);
            session_->queue = cl::CommandQueue(session_->context, session_->device.handle,
                                               CL_QUEUE_PROFILING_ENABLE);
        });
        if (log)
            *log << "OpenCL device [" << session_->device.index
                 << "]: " << session_->device.description() << "\n";
    }

    /// Throws unless the device's sizes and offsets of the shared records equal the host's.
    void check_layout(const cl::Program& program) {
        const std::vector<cl_uint> host = host_layout(), device = device_layout(program);
        for (std::size_t i = 0; i < host.size(); ++i)
            if (host[i] != device[i])
                throw error("OpenCL: " + this->device().name +
                            " lays out the shared records differently from the host (entry " +
                            std::to_string(i) + " of SHELL_DEVICE_LAYOUT: host " +
                            std::to_string(host[i]) + ", device " + std::to_string(device[i]) +
                            ")");
    }

    std::shared_ptr<detail::session> session_;
    std::map<std::string, cl::Program> programs_;
    double compile_s_ = 0.0;
};

/// A structure on one device, ready to walk rays: a model of shell::backend. It holds the
/// structure it maps walks back to and the device session, so neither the structure nor the
/// context needs to outlive it.
template <class Structure>
class resident {
    using traits = structure_traits<Structure>;
    using A = typename Structure::attribute_type;

  public:
    resident(context& c, std::shared_ptr<const Structure> s)
        : session_(c.session_), structure_(std::move(s)) {
        program_ = c.program(device_attribute<A>::decode, traits::layout);
        for (std::span<const std::byte> bytes : traits::buffers(*structure_)) {
            buffers_.push_back(
                session_->put(bytes, std::string(traits::name) + " structure", &upload_s_));
            bytes_ += bytes.size();
        }
        // Kernels take two structure buffers; a one-buffer structure's second is a placeholder.
        if (buffers_.size() < 2) buffers_.push_back(session_->allocate(4, "a placeholder"));
        flags_ = session_->allocate(sizeof(cl_uint), "the flag word");
        for (int a = 0; a < 3; ++a) {
            dims_.s[a] = structure_->grid.dims[a];
            spacing_.s[a] = cl_float(structure_->grid.spacing[a]);
        }
        dims_.s[3] = 0;
        spacing_.s[3] = 0.0f;
    }

    const Structure& structure() const { return *structure_; }
    std::size_t bytes() const { return bytes_; }
    double upload_seconds() const { return upload_s_; }
    const timing& last_timing() const { return last_; }

    std::vector<float> path_integrals(const device_rays& rays) {
        std::vector<float> out(rays.size());
        run<float>(rays, "_integrals", out.data());
        return out;
    }
    std::vector<float> path_integrals(std::span<const ray> rays) {
        return path_integrals(upload(rays));
    }
    /// Rays in double, taken to index space in double as float rays are.
    std::vector<float> path_integrals(std::span<const exact_ray> rays) {
        return path_integrals(upload(rays));
    }

    /// Per ray, `channels` chord lengths, ray-major (shell::backend's label_lengths).
    std::vector<float> label_lengths(const device_rays& rays, std::uint32_t channels) {
        std::vector<float> out(rays.size() * channels);
        if (channels == 0) return out;
        run<float>(
            rays, "_channels", out.data(),
            [&](cl::Kernel& k) { bind(k, kernel_arg::channel_count, cl_uint(channels)); },
            channels);
        return out;
    }
    std::vector<float> label_lengths(std::span<const ray> rays, std::uint32_t channels) {
        return label_lengths(upload(rays), channels);
    }
    std::vector<float> label_lengths(std::span<const exact_ray> rays, std::uint32_t channels) {
        return label_lengths(upload(rays), channels);
    }

    /// Over a 3D-DDA: per ray, `channels` line integrals by label (one channel per voxel in
    /// `channel_of`: shell::voxel_label_integral), ray-major, in one walk of the voxels.
    std::vector<float> label_integrals(std::span<const ray> rays,
                                       std::span<const std::uint32_t> channel_of,
                                       std::uint32_t channels) requires is_dda<Structure> {
        require_voxel_channels(channel_of.size(), structure_->values.size());
        std::vector<float> out(rays.size() * channels);
        if (channels == 0 || rays.empty()) return out;
        const device_rays uploaded = upload(rays);
        double upload_s = 0.0;
        const cl::Buffer voxels =
            session_->put(std::as_bytes(channel_of), "the voxels' channels", &upload_s);
        run<float>(
            uploaded, "_label_integrals", out.data(),
            [&](cl::Kernel& k) {
                bind(k, kernel_arg::channel_count, cl_uint(channels));
                bind(k, kernel_arg::voxel_channels, voxels);
            },
            channels);
        last_.upload_s += upload_s;
        return out;
    }

    /// Per ray, the path integral and its derivatives with respect to the ray (the scalar
    /// backend's path_gradients), walked in float and taken to the world ray in double.
    template <class T>
    std::vector<ray_gradient> path_gradients(std::span<const basic_ray<T>> rays) {
        std::vector<shell_gradient_record> records(rays.size());
        run<shell_gradient_record>(upload(rays), "_gradients", records.data());
        std::vector<ray_gradient> out(rays.size());
        parallel_for(rays.size(), [&](std::size_t i) {
            out[i] = gradient_of(gradient_state_of(records[i]), rays[i]);
        });
        return out;
    }

    /// The adjoint of path_integrals over a 3D-DDA's voxels (the scalar backend's back_project):
    /// per voxel, x fastest, the sum over rays of weights[i] x ray i's length in it, in world
    /// units, added in float by atomics (in no fixed order: results agree to float rounding).
    template <class T>
    std::vector<float> back_project(
        std::span<const basic_ray<T>> rays,
        std::span<const float> weights) requires std::is_same_v<Structure, dda_structure<A>> {
        if (weights.size() != rays.size())
            throw std::invalid_argument("back_project: " + std::to_string(weights.size()) +
                                        " weights for " + std::to_string(rays.size()) + " rays");
        const device_rays uploaded = upload(rays);
        std::vector<float> out(structure_->values.size());
        const std::size_t bytes = out.size() * sizeof(float);
        last_ = timing{uploaded.upload_seconds(), 0.0, 0.0};
        checked("running dda_back_project", [&] {
            const cl::Buffer volume = session_->allocate(bytes, "the back projection");
            session_->queue.enqueueFillBuffer(volume, cl_float(0), 0, bytes);
            for (const auto& b : uploaded.batches_) {
                const cl::Buffer batch_weights = session_->put(
                    std::as_bytes(weights.subspan(b.first, b.count)), "weights", &last_.upload_s);
                cl::Kernel k = kernel("_back_project", b);
                bind(k, kernel_arg::output, volume);
                bind(k, kernel_arg::weights, batch_weights);
                launch(k, b.count);
                check_flags();
            }
            cl::Event done;
            session_->queue.enqueueReadBuffer(volume, CL_TRUE, 0, bytes, out.data(), nullptr,
                                              &done);
            last_.download_s += event_seconds(done);
        });
        return out;
    }

    /// Per ray: regions visited, per-region reads and other reads (an instrumented run).
    std::vector<shell_walk_counts> walk_counts(const device_rays& rays) {
        std::vector<shell_walk_counts> out(rays.size());
        run<shell_walk_counts>(rays, "_counts", out.data());
        return out;
    }
    std::vector<shell_walk_counts> walk_counts(std::span<const ray> rays) {
        return walk_counts(upload(rays));
    }

    /// What the paper counts, summed over the rays; bytes as the device's loads fetch them.
    walk_totals count_walks(const device_rays& rays) { return totals(walk_counts(rays)); }
    walk_totals count_walks(std::span<const ray> rays) { return count_walks(upload(rays)); }

    /// walk_counts summed as count_walks sums them.
    static walk_totals totals(std::span<const shell_walk_counts> counts) {
        return totals_of<Structure>(counts);
    }

    /// The regions each ray crosses with positive length, in region ids (as scalar::region_lists).
    std::vector<std::vector<region_segment>> region_lists(std::span<const ray> rays) {
        const device_rays uploaded = upload(rays);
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
            const cl::Buffer offset_buffer =
                session_->put(std::as_bytes(std::span(offsets)), "region list offsets");
            const cl::Buffer visit_buffer =
                session_->allocate(visits.size() * sizeof(shell_visit_record), "region lists");
            checked("listing regions", [&] {
                cl::Kernel k = kernel("_visits", b);
                bind(k, kernel_arg::output, visit_buffer);
                bind(k, kernel_arg::visit_offsets, offset_buffer);
                launch(k, b.count);
                session_->queue.enqueueReadBuffer(visit_buffer, CL_TRUE, 0,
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
        const grid& g = mesh.grid();
        if (g.dims != structure_->grid.dims || g.spacing != structure_->grid.spacing ||
            g.origin != structure_->grid.origin)
            throw error("OpenCL: the mesh scene lies on another grid than the structure");
        std::vector<shell_hit_record> records(rays.size());
        run<shell_hit_record>(rays, "_hits", records.data(), [&](cl::Kernel& k) {
            bind(k, kernel_arg::triangles, mesh.triangles_);
            bind(k, kernel_arg::list_offsets, mesh.offsets_);
            bind(k, kernel_arg::list_items, mesh.items_);
            bind(k, kernel_arg::any_hit, cl_int(any ? 1 : 0));
        });
        std::vector<hit> out(rays.size());
        for (std::size_t i = 0; i < out.size(); ++i) {
            const shell_hit_record& r = records[i];
            if (r.triangle != SHELL_NO_TRIANGLE) out[i] = {r.t, r.triangle, r.u, r.v};
        }
        return out;
    }
    std::vector<hit> first_hits(std::span<const ray> rays, const device_mesh& mesh, bool any) {
        return first_hits(upload(rays), mesh, any);
    }
    /// The same, uploading the scene's triangles and lists for this call.
    std::vector<hit> first_hits(std::span<const ray> rays, const mesh_scene& scene, bool any) {
        return first_hits(rays, upload_mesh(scene), any);
    }
    /// A mesh scene's triangles and lists on this structure's device, for several calls.
    device_mesh upload_mesh(const mesh_scene& scene) { return session_->upload_mesh(scene); }

  private:
    template <class T>
    device_rays upload(std::span<const basic_ray<T>> rays) {
        return session_->upload_rays(rays, structure_->grid);
    }

    /// The kernel `suffix` with every argument but its output and its mode's inputs bound, and
    /// the flag word cleared.
    cl::Kernel kernel(const char* suffix, const device_rays::batch& b) {
        cl::Kernel k(program_, (std::string(traits::name) + suffix).c_str());
        const cl_uint structure = kernel_arg_at(kernel_arg::structure).position;
        k.setArg(structure, buffers_[0]);
        k.setArg(structure + 1, buffers_[1]);
        bind(k, kernel_arg::rays, b.buffer);
        bind(k, kernel_arg::ray_count, cl_uint(b.count));
        bind(k, kernel_arg::grid_dims, dims_);
        bind(k, kernel_arg::grid_spacing, spacing_);
        bind(k, kernel_arg::flags, flags_);
        const cl_uint zero = 0;
        session_->queue.enqueueWriteBuffer(flags_, CL_TRUE, 0, sizeof zero, &zero);
        return k;
    }

    void launch(cl::Kernel& k, std::size_t count) {
        const std::size_t local = session_->work_group_size;
        const std::size_t global = local ? (count + local - 1) / local * local : count;
        cl::Event done;
        session_->queue.enqueueNDRangeKernel(k, cl::NullRange, cl::NDRange(global),
                                             local ? cl::NDRange(local) : cl::NullRange, nullptr,
                                             &done);
        done.wait();
        last_.kernel_s += event_seconds(done);
    }

    /// Runs the kernel `suffix` over every batch, each writing `per_ray` T per ray into out;
    /// `inputs` binds the mode's own inputs.
    template <class T, class Inputs>
    void run(const device_rays& rays, const char* suffix, T* out, Inputs&& inputs,
             std::size_t per_ray = 1) {
        const grid& g = structure_->grid;
        if (rays.grid().dims != g.dims || rays.grid().spacing != g.spacing ||
            rays.grid().origin != g.origin)
            throw error("OpenCL: these rays were uploaded for another grid");
        last_ = timing{rays.upload_seconds(), 0.0, 0.0};
        for (const auto& b : rays.batches_) {
            checked(std::string("running ") + traits::name + suffix, [&] {
                const std::size_t bytes = b.count * per_ray * sizeof(T);
                cl::Buffer results = session_->allocate(bytes, "results");
                cl::Kernel k = kernel(suffix, b);
                bind(k, kernel_arg::output, results);
                inputs(k);
                launch(k, b.count);
                cl::Event done;
                session_->queue.enqueueReadBuffer(results, CL_TRUE, 0, bytes,
                                                  out + b.first * per_ray, nullptr, &done);
                last_.download_s += event_seconds(done);
            });
            check_flags();
        }
    }

    template <class T>
    void run(const device_rays& rays, const char* suffix, T* out) {
        run<T>(rays, suffix, out, [](cl::Kernel&) {});
    }

    void check_flags() {
        cl_uint flags = 0;
        checked("reading the flag word", [&] {
            session_->queue.enqueueReadBuffer(flags_, CL_TRUE, 0, sizeof flags, &flags);
        });
        if (flags & SHELL_FLAG_STEP_BOUND)
            throw std::logic_error(std::string(traits::name) +
                                   " device walk exceeded its step bound");
        if (flags & SHELL_FLAG_DEGENERATE_RAY)
            throw invalid_ray("invalid ray: a direction vanishes at the device's float precision");
    }

    std::shared_ptr<detail::session> session_;
    std::shared_ptr<const Structure> structure_;
    cl::Program program_;
    std::vector<cl::Buffer> buffers_;
    cl::Buffer flags_;
    cl_int4 dims_{};
    cl_float4 spacing_{};
    std::size_t bytes_ = 0;
    double upload_s_ = 0.0;
    timing last_;
};

static_assert(backend<resident<shell_structure<density>>>);

template <class Structure>
resident<std::remove_const_t<Structure>> context::upload(std::shared_ptr<Structure> s) {
    return resident<std::remove_const_t<Structure>>(*this, std::move(s));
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
