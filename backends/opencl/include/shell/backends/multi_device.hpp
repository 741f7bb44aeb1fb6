/// One batch of rays on several OpenCL devices at once: the structure uploaded once per device,
/// the rays handed out in chunks from one shared queue, results gathered in ray order.
///
///     shell::opencl::device_pool pool("all:NVIDIA");   // every NVIDIA device
///     auto spread = pool.upload(structure);
///     std::vector<float> drr = spread.path_integrals(rays);  // as one device would give them
///     for (const auto& share : spread.last_shares()) ...     // rays and seconds per device
///
/// Chunks are guided (each grab takes a quarter of what is left divided by the device count,
/// between min_chunk and max_chunk rays), so a fast device keeps taking work while a slow one
/// finishes its last chunk, and the tail stays short; a pool of one device takes the whole batch
/// at once, as resident does. Every device walks its rays with the same
/// kernels as the single-device backend: the same devices give the same bits.
#pragma once

#include "shell/backends/opencl.hpp"

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <exception>
#include <memory>
#include <mutex>
#include <ostream>
#include <set>
#include <span>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

namespace shell::opencl {

/// The devices a request names: "all" (every device), "all:TEXT" (every device whose
/// "platform / device" contains TEXT, ignoring case), or a comma-separated list of single
/// requests (select_device: an index or a name). An empty request reads $SHELL_OPENCL_DEVICES,
/// then falls back to select_device's default (one device). Naming a device twice is an error.
inline std::vector<device_info> select_devices(std::string_view request = {}) {
    std::string wanted(request);
    if (wanted.empty())
        if (const char* env = std::getenv("SHELL_OPENCL_DEVICES")) wanted = env;
    if (wanted.empty()) return {select_device()};
    std::vector<device_info> out;
    if (wanted == "all" || wanted.rfind("all:", 0) == 0) {
        const std::string text = wanted == "all" ? "" : wanted.substr(4);
        for (const device_info& d : devices())
            if (d.matches(text)) out.push_back(d);
        if (out.empty()) throw error("OpenCL: no device matches \"" + text + "\"");
        return out;
    }
    std::set<std::size_t> seen;
    for (std::size_t at = 0; at <= wanted.size();) {
        const std::size_t comma = std::min(wanted.find(',', at), wanted.size());
        const std::string one = wanted.substr(at, comma - at);
        if (one.empty()) throw error("OpenCL: empty device name in \"" + wanted + "\"");
        device_info d = select_device(one);
        if (!seen.insert(d.index).second)
            throw error("OpenCL: device [" + std::to_string(d.index) + "] " + d.name +
                        " is named twice in \"" + wanted + "\"");
        out.push_back(std::move(d));
        at = comma + 1;
    }
    return out;
}

/// What one device did in the last call.
struct device_share {
    std::string device;
    std::size_t rays = 0;
    std::size_t chunks = 0;
    double kernel_s = 0.0; ///< from profiling events
    double busy_s = 0.0;   ///< wall clock from its first grab to its last result
};

template <class Structure>
class pooled;

/// Several devices, each with its own context and queue.
class device_pool {
  public:
    explicit device_pool(std::string_view request = {}, std::ostream* log = nullptr) {
        for (device_info& d : select_devices(request))
            contexts_.push_back(context::open(std::move(d), log));
    }

    std::size_t size() const { return contexts_.size(); }
    context& operator[](std::size_t i) { return *contexts_[i]; }
    /// Every device's description, "; " between them.
    std::string description() const {
        std::string out;
        for (const auto& c : contexts_)
            out += (out.empty() ? "" : "; ") + c->device().description();
        return out;
    }

    /// Rays per grab: at least min_chunk (a launch must fill a device), at most max_chunk.
    std::size_t min_chunk = std::size_t(1) << 16;
    std::size_t max_chunk = std::size_t(1) << 22;

    /// Uploads the structure to every device; `s` must outlive the result.
    template <class Structure>
    pooled<Structure> upload(const Structure& s) {
        return pooled<Structure>(*this, s);
    }

  private:
    std::vector<std::unique_ptr<context>> contexts_;
};

/// A structure on every device of a pool.
template <class Structure>
class pooled {
  public:
    pooled(device_pool& pool, const Structure& s) : pool_(&pool) {
        for (std::size_t d = 0; d < pool.size(); ++d)
            residents_.push_back(std::make_unique<resident<Structure>>(pool[d], s));
    }

    /// Path integrals, in ray order, as resident::path_integrals gives them.
    std::vector<float> path_integrals(std::span<const ray> rays) {
        std::vector<float> out(rays.size());
        spread(rays, [&](std::size_t d, std::span<const ray> chunk, std::size_t first) {
            const std::vector<float> part = residents_[d]->path_integrals(chunk);
            std::copy(part.begin(), part.end(), out.begin() + std::ptrdiff_t(first));
        });
        return out;
    }

    /// First hits on a mesh scene (see resident::first_hits); its lists are uploaded to each
    /// device on first use.
    std::vector<hit> first_hits(std::span<const ray> rays, const mesh_scene& scene, bool any) {
        if (meshes_.empty() || mesh_scene_ != &scene) {
            meshes_.clear();
            for (std::size_t d = 0; d < pool_->size(); ++d)
                meshes_.push_back((*pool_)[d].upload_mesh(scene));
            mesh_scene_ = &scene;
        }
        std::vector<hit> out(rays.size());
        spread(rays, [&](std::size_t d, std::span<const ray> chunk, std::size_t first) {
            const std::vector<hit> part = residents_[d]->first_hits(chunk, meshes_[d], any);
            std::copy(part.begin(), part.end(), out.begin() + std::ptrdiff_t(first));
        });
        return out;
    }

    const std::vector<device_share>& last_shares() const { return shares_; }
    double last_wall_seconds() const { return wall_s_; }

  private:
    /// Runs trace(device, chunk, first ray) on every device's thread until the rays run out.
    /// Invalid rays are refused first (naming the first one), so no device starts on a batch
    /// another would refuse; the first failure on any device stops the others' grabs and is
    /// rethrown once all have stopped.
    template <class Trace>
    void spread(std::span<const ray> rays, Trace&& trace) {
        require_valid(rays);
        const auto start = std::chrono::steady_clock::now();
        const std::size_t devices = residents_.size();
        shares_.assign(devices, {});
        std::mutex queue;
        std::size_t next = 0;
        bool stop = false;
        std::exception_ptr failure;
        auto grab = [&](std::size_t& first, std::size_t& count) {
            const std::lock_guard lock(queue);
            if (stop || next >= rays.size()) return false;
            const std::size_t left = rays.size() - next;
            const std::size_t guided = left / (4 * devices);
            count = devices == 1
                        ? left
                        : std::min(left, std::clamp(guided, pool_->min_chunk, pool_->max_chunk));
            first = next;
            next += count;
            return true;
        };
        auto work = [&](std::size_t d) {
            device_share& share = shares_[d];
            share.device = (*pool_)[d].device().name;
            const auto begin = std::chrono::steady_clock::now();
            try {
                for (std::size_t first = 0, count = 0; grab(first, count);) {
                    trace(d, rays.subspan(first, count), first);
                    share.rays += count;
                    share.chunks += 1;
                    share.kernel_s += residents_[d]->last_timing().kernel_s;
                }
            } catch (...) {
                const std::lock_guard lock(queue);
                stop = true;
                if (!failure) failure = std::current_exception();
            }
            share.busy_s =
                std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
        };
        std::vector<std::thread> threads;
        for (std::size_t d = 1; d < devices; ++d) threads.emplace_back(work, d);
        work(0);
        for (std::thread& t : threads) t.join();
        wall_s_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        if (failure) std::rethrow_exception(failure);
    }

    device_pool* pool_;
    std::vector<std::unique_ptr<resident<Structure>>> residents_;
    std::vector<device_mesh> meshes_;
    const mesh_scene* mesh_scene_ = nullptr;
    std::vector<device_share> shares_;
    double wall_s_ = 0.0;
};

} // namespace shell::opencl
