/// The backend a user names, chosen in one place: `shellrt --backend`, the hostile-ray benchmark
/// and the Python module parse the name with parse_backend, open it as a backend_choice and place
/// their structures on it.
///
///     shell::backend_choice chosen(shell::parse_backend("opencl"), "all");  // every device
///     auto on = chosen.place(std::make_shared<const S>(build_shell(parts)));
///     std::vector<float> drr = on.path_integrals(rays);  // shell::backend, whichever it is
#pragma once

#include "shell/backend.hpp"
#include "shell/backends/multi_device.hpp"
#include "shell/backends/scalar.hpp"
#include "shell/backends/simd.hpp"
#include "shell/named.hpp"
#include "shell/parallel.hpp"

#include <algorithm>
#include <array>
#include <memory>
#include <ostream>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <variant>
#include <vector>

namespace shell {

/// The backends a user may name.
enum class backend_kind {
    scalar, ///< every CPU core, in double: the reference
    simd,   ///< every CPU core, float packets of rays (the instruction set this program targets)
    opencl, ///< one or several OpenCL devices, in float
};

template <>
struct names_of<backend_kind> {
    static constexpr const char* what = "backend";
    static constexpr std::array<std::pair<backend_kind, const char*>, 3> table{
        {{backend_kind::scalar, "scalar"},
         {backend_kind::simd, "simd"},
         {backend_kind::opencl, "opencl"}}};
};

/// The backend `name` means: "scalar", "simd" or "opencl". Throws std::invalid_argument naming
/// them for anything else.
inline backend_kind parse_backend(std::string_view name) {
    return parse<backend_kind>(name);
}

/// A structure on the backend a user chose: a model of shell::backend.
template <class Structure>
class placed {
  public:
    explicit placed(scalar::resident<Structure> on) : on_(std::move(on)) {}
    explicit placed(simd::resident<Structure> on) : on_(std::move(on)) {}
    explicit placed(opencl::pooled<Structure> on) : on_(std::move(on)) {}

    std::vector<float> path_integrals(std::span<const ray> rays) {
        return std::visit([&](auto& on) { return on.path_integrals(rays); }, on_);
    }
    std::vector<std::vector<region_segment>> region_lists(std::span<const ray> rays) {
        return std::visit([&](auto& on) { return on.region_lists(rays); }, on_);
    }
    std::vector<float> label_lengths(std::span<const ray> rays, std::uint32_t channels) {
        return std::visit([&](auto& on) { return on.label_lengths(rays, channels); }, on_);
    }
    /// A 3D-DDA: per ray, `channels` line integrals by label (one channel per voxel in
    /// `channel_of`), in one walk of the voxels.
    std::vector<float> label_integrals(std::span<const ray> rays,
                                       std::span<const std::uint32_t> channel_of,
                                       std::uint32_t channels) requires is_dda<Structure> {
        return std::visit([&](auto& on) { return on.label_integrals(rays, channel_of, channels); },
                          on_);
    }
    std::vector<hit> first_hits(std::span<const ray> rays, const mesh_scene& scene, bool any) {
        return std::visit([&](auto& on) { return on.first_hits(rays, scene, any); }, on_);
    }
    std::vector<shell_walk_counts> walk_counts(std::span<const ray> rays) {
        return std::visit([&](auto& on) { return on.walk_counts(rays); }, on_);
    }
    walk_totals count_walks(std::span<const ray> rays) {
        return std::visit([&](auto& on) { return on.count_walks(rays); }, on_);
    }

    /// The structure on its devices (their shares and timings), or null on a CPU backend.
    opencl::pooled<Structure>* on_devices() { return std::get_if<opencl::pooled<Structure>>(&on_); }

  private:
    std::variant<scalar::resident<Structure>, simd::resident<Structure>, opencl::pooled<Structure>>
        on_;
};

/// A backend opened: a CPU backend (scalar, simd), or the OpenCL devices a request names (one, a list,
/// all, all:TEXT: opencl::select_devices).
class backend_choice {
  public:
    /// Opens the devices of an OpenCL choice, reporting each on `log` if given. The simd backend
    /// runs its packets on `walks` (by default the instruction set the caller is compiled for).
    explicit backend_choice(backend_kind kind, std::string_view devices = {},
                            std::ostream* log = nullptr, simd::packet_walks walks = {})
        : kind_(kind), walks_(walks) {
        if (kind == backend_kind::opencl)
            pool_ = std::make_shared<opencl::device_pool>(devices, log);
    }

    backend_kind kind() const { return kind_; }
    /// The devices, or null on a CPU backend.
    opencl::device_pool* devices() const { return pool_.get(); }

    /// The simd backend's rays per packet (its instruction set's lanes).
    unsigned lanes() const { return unsigned(walks_.lanes); }

    /// The devices' descriptions, or the CPU backend, its instruction set and its threads.
    std::string description() const {
        if (pool_) return pool_->description();
        const std::string threads = std::to_string(hardware_threads()) + " threads";
        if (kind_ == backend_kind::simd)
            return std::string("simd backend (") + walks_.instruction_set + ", " +
                   std::to_string(walks_.lanes) + " lanes), " + threads;
        return "scalar backend, " + threads;
    }

    /// The device that can hold least at once (what a structure must fit), or null on the
    /// CPU backend.
    const opencl::device_info* smallest_device() const {
        if (!pool_) return nullptr;
        const opencl::device_info* out = nullptr;
        for (std::size_t d = 0; d < pool_->size(); ++d) {
            const opencl::device_info& info = (*pool_)[d].device();
            if (!out || std::min(info.max_allocation, info.global_memory) <
                            std::min(out->max_allocation, out->global_memory))
                out = &info;
        }
        return out;
    }

    /// The structure on this backend; the result shares it.
    template <class Structure>
    placed<std::remove_const_t<Structure>> place(std::shared_ptr<Structure> s) const {
        using S = std::remove_const_t<Structure>;
        if (pool_) return placed<S>(pool_->upload(std::move(s)));
        if (kind_ == backend_kind::simd)
            return placed<S>(
                simd::resident<S>(std::shared_ptr<const S>(std::move(s)), walks_.of<S>()));
        return placed<S>(scalar::resident<S>(std::shared_ptr<const S>(std::move(s))));
    }

  private:
    backend_kind kind_;
    simd::packet_walks walks_;
    std::shared_ptr<opencl::device_pool> pool_;
};

static_assert(backend<placed<shell_structure<density>>>);

} // namespace shell
