/// What an OpenCL context shares with the structures uploaded through it (detail::session: the
/// device, its context and queue, buffers sized against the device), and the rays and meshes it
/// puts on the device for them (device_rays, device_mesh). shell/backends/opencl.hpp builds the
/// programs and walks structures over these.
#pragma once

#include "shell/backends/opencl/device_traits.hpp"
#include "shell/backends/opencl/devices.hpp"
#include "shell/device/records.h"
#include "shell/mesh.hpp"
#include "shell/parallel.hpp"
#include "shell/ray.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <mutex>
#include <span>
#include <string>
#include <vector>

namespace shell::opencl {

namespace detail {
struct session;
} // namespace detail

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
    friend struct detail::session;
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

/// A mesh scene's triangles and object lists on one device, for first-hit walks. It holds its
/// buffers and the grid they lie on, not the scene.
class device_mesh {
  public:
    const shell::grid& grid() const { return grid_; }
    std::size_t bytes() const { return bytes_; }

  private:
    friend struct detail::session;
    template <class>
    friend class resident;
    shell::grid grid_;
    cl::Buffer triangles_, offsets_, items_;
    std::size_t bytes_ = 0;
};

namespace detail {

/// What a context shares with the structures uploaded through it: the device, its OpenCL context
/// and queue, the launch shape. Each holds it by shared_ptr, so that a resident structure keeps
/// its device's queue whatever the order of destruction.
struct session {
    device_info device;
    cl::Context context;
    cl::CommandQueue queue;
    std::size_t work_group_size = 0;

    /// A buffer of `bytes`, refused with the numbers when the device cannot hold it.
    cl::Buffer allocate(std::size_t bytes, const std::string& what) {
        if (bytes > device.max_allocation || bytes > device.global_memory)
            throw error("OpenCL: " + what + " needs " + std::to_string(bytes >> 20) + " MiB; " +
                        device.name + " allocates at most " +
                        std::to_string(device.max_allocation >> 20) + " MiB at once");
        return checked("allocating " + std::to_string(bytes) + " bytes for " + what, [&] {
            return cl::Buffer(context, CL_MEM_READ_WRITE, std::max<std::size_t>(bytes, 1));
        });
    }

    /// A buffer holding `bytes`, with the device seconds the copy took added to *seconds.
    cl::Buffer put(std::span<const std::byte> bytes, const std::string& what,
                   double* seconds = nullptr) {
        cl::Buffer buffer = allocate(bytes.size(), what);
        checked("uploading " + what, [&] {
            if (bytes.empty()) return;
            cl::Event done;
            queue.enqueueWriteBuffer(buffer, CL_TRUE, 0, bytes.size(), bytes.data(), nullptr,
                                     &done);
            if (seconds) *seconds += event_seconds(done);
        });
        return buffer;
    }

    device_mesh upload_mesh(const mesh_scene& s) {
        device_mesh out;
        out.grid_ = s.grid;
        auto put_part = [&](cl::Buffer& buffer, std::span<const std::byte> bytes,
                            const char* what) {
            buffer = put(bytes, what);
            out.bytes_ += bytes.size();
        };
        put_part(out.triangles_, std::as_bytes(std::span(s.triangles)), "the mesh's triangles");
        put_part(out.offsets_, std::as_bytes(std::span(s.lists.offsets)),
                 "the object list offsets");
        put_part(out.items_, std::as_bytes(std::span(s.lists.items)), "the object lists");
        return out;
    }

    /// Validates the rays, takes them to the grid's index space and copies them to the device.
    template <class T>
    device_rays upload_rays(std::span<const basic_ray<T>> rays, const grid& g) {
        const auto start = std::chrono::steady_clock::now();
        require_valid_rays(rays);
        std::vector<shell_ray_record> records(rays.size());
        std::atomic<std::size_t> first_bad{rays.size()};
        std::string problem;
        std::mutex problem_mutex;
        parallel_for(rays.size(), [&](std::size_t i) {
            try {
                records[i] = float_record(g, rays[i]);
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
            device.max_allocation / sizeof(shell_ray_record), std::uint64_t(1) << 24));
        for (std::size_t first = 0; first < rays.size(); first += per_batch) {
            const std::size_t count = std::min(per_batch, rays.size() - first);
            const cl::Buffer buffer = put(std::as_bytes(std::span(records).subspan(first, count)),
                                          "a batch of rays", &out.upload_s_);
            out.batches_.push_back({buffer, first, count});
        }
        return out;
    }
};

} // namespace detail

} // namespace shell::opencl
