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
#include <optional>
#include <ostream>
#include <set>
#include <span>
#include <string>
#include <string_view>
#include <thread>
#include <type_traits>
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

    /// Uploads the structure to every device. The result shares `s` and the devices' sessions,
    /// so neither the structure nor this pool needs to outlive it.
    template <class Structure>
    pooled<std::remove_const_t<Structure>> upload(std::shared_ptr<Structure> s) {
        return pooled<std::remove_const_t<Structure>>(*this, std::move(s));
    }
    /// Uploads a copy of a structure (pass a shared_ptr to share it instead).
    template <class Structure>
    pooled<Structure> upload(const Structure& s) {
        return upload(std::make_shared<const Structure>(s));
    }

  private:
    std::vector<std::unique_ptr<context>> contexts_;
};

/// A structure on every device of a pool: a model of shell::backend, every result in ray order
/// as resident gives it. It holds its residents (each holding the structure and its device) and
/// the pool's chunk sizes at upload.
template <class Structure>
class pooled {
  public:
    pooled(device_pool& pool, std::shared_ptr<const Structure> s)
        : min_chunk_(pool.min_chunk), max_chunk_(pool.max_chunk) {
        for (std::size_t d = 0; d < pool.size(); ++d) {
            residents_.push_back(std::make_unique<resident<Structure>>(pool[d], s));
            names_.push_back(pool[d].device().name);
        }
    }

    std::vector<float> path_integrals(std::span<const ray> rays) {
        return gather<float>(rays, [this](std::size_t d, std::span<const ray> chunk) {
            return residents_[d]->path_integrals(chunk);
        });
    }

    std::vector<std::vector<region_segment>> region_lists(std::span<const ray> rays) {
        return gather<std::vector<region_segment>>(
            rays, [this](std::size_t d, std::span<const ray> chunk) {
                return residents_[d]->region_lists(chunk);
            });
    }

    std::vector<float> label_lengths(std::span<const ray> rays, std::uint32_t channels) {
        std::vector<float> out(rays.size() * channels);
        spread(rays, [&](std::size_t d, std::span<const ray> chunk, std::size_t first) {
            const std::vector<float> part = residents_[d]->label_lengths(chunk, channels);
            std::copy(part.begin(), part.end(), out.begin() + std::ptrdiff_t(first * channels));
        });
        return out;
    }

    /// Over a 3D-DDA: per ray, `channels` line integrals by label (resident::label_integrals),
    /// each device's share of the rays on it.
    std::vector<float> label_integrals(std::span<const ray> rays,
                                       std::span<const std::uint32_t> channel_of,
                                       std::uint32_t channels) requires is_dda<Structure> {
        std::vector<float> out(rays.size() * channels);
        spread(rays, [&](std::size_t d, std::span<const ray> chunk, std::size_t first) {
            const std::vector<float> part =
                residents_[d]->label_integrals(chunk, channel_of, channels);
            std::copy(part.begin(), part.end(), out.begin() + std::ptrdiff_t(first * channels));
        });
        return out;
    }

    std::vector<shell_walk_counts> walk_counts(std::span<const ray> rays) {
        return gather<shell_walk_counts>(rays, [this](std::size_t d, std::span<const ray> chunk) {
            return residents_[d]->walk_counts(chunk);
        });
    }

    walk_totals count_walks(std::span<const ray> rays) {
        return resident<Structure>::totals(walk_counts(rays));
    }

    /// First hits on a mesh scene (see resident::first_hits); its triangles and lists go to each
    /// device once per call, by that device's thread before its first chunk.
    std::vector<hit> first_hits(std::span<const ray> rays, const mesh_scene& scene, bool any) {
        std::vector<std::optional<device_mesh>> meshes(residents_.size());
        return gather<hit>(rays, [&](std::size_t d, std::span<const ray> chunk) {
            if (!meshes[d]) meshes[d] = residents_[d]->upload_mesh(scene);
            return residents_[d]->first_hits(chunk, *meshes[d], any);
        });
    }

    const std::vector<device_share>& last_shares() const { return shares_; }
    double last_wall_seconds() const { return wall_s_; }

  private:
    /// Each ray's result of trace(device, chunk), in ray order.
    template <class T, class Trace>
    std::vector<T> gather(std::span<const ray> rays, Trace&& trace) {
        std::vector<T> out(rays.size());
        spread(rays, [&](std::size_t d, std::span<const ray> chunk, std::size_t first) {
            std::vector<T> part = trace(d, chunk);
            std::move(part.begin(), part.end(), out.begin() + std::ptrdiff_t(first));
        });
        return out;
    }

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
            count =
                devices == 1 ? left : std::min(left, std::clamp(guided, min_chunk_, max_chunk_));
            first = next;
            next += count;
            return true;
        };
        auto work = [&](std::size_t d) {
            device_share& share = shares_[d];
            share.device = names_[d];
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

    std::size_t min_chunk_, max_chunk_;
    std::vector<std::unique_ptr<resident<Structure>>> residents_;
    std::vector<std::string> names_;
    std::vector<device_share> shares_;
    double wall_s_ = 0.0;
};

static_assert(backend<pooled<shell_structure<density>>>);

} // namespace shell::opencl
