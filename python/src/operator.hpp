// shellrt._core's ray operator, behind shellrt.torch: path integrals of a volume along rays,
// their derivatives with respect to each ray, and the matched adjoint (the back projection), all
// walked over the volume's 3D-DDA (shell/gradients.hpp): by the scalar backend in double, or, where
// an OpenCL device is named, by the same walks in float on that device, the volume resident there
// across calls.
#pragma once

#include "arrays.hpp"

#include "shell/backends/opencl.hpp"
#include "shell/backends/scalar.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/gradients.hpp"
#include "shell/labels.hpp"
#include "shell/partitioners/bsp.hpp"
#include "shell/shell_builder.hpp"

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <algorithm>
#include <cstddef>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace shellrt_py {

static_assert(sizeof(shell::exact_ray) == 8 * sizeof(double));
static_assert(offsetof(shell::exact_ray, direction) == 3 * sizeof(double));
static_assert(offsetof(shell::exact_ray, t_min) == 6 * sizeof(double));

using exact_ray_array = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using weight_array = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

/// The rays of an (N, 8) float64 array, in place: origin, direction, t_min, t_max.
inline std::span<const shell::exact_ray> exact_rays_of(const exact_ray_array& a) {
    if (a.shape(1) != 8)
        throw std::invalid_argument("rays must be an (N, 8) array: origin, direction, t_min, "
                                    "t_max; got " +
                                    std::to_string(a.shape(1)) + " columns");
    return {reinterpret_cast<const shell::exact_ray*>(a.data()), a.shape(0)};
}

/// The context of the OpenCL device `request` names, opened once for the process: its compiled
/// walks serve every operator on that device (shellrt.torch.project builds an operator per call).
inline shell::opencl::context& shared_context(const std::string& request) {
    static std::map<std::size_t, std::unique_ptr<shell::opencl::context>> contexts;
    const shell::opencl::device_info device = shell::opencl::select_device(request);
    std::unique_ptr<shell::opencl::context>& c = contexts[device.index];
    if (!c) c = shell::opencl::context::open(device);
    return *c;
}

/// Values, and where `derivatives` is not empty the 8 derivatives of each (origin, direction,
/// t_min, t_max), of walked gradients, in their order.
inline void unpack_gradients(std::span<const shell::ray_gradient> g, std::span<double> values,
                             std::span<double> derivatives) {
    for (std::size_t i = 0; i < g.size(); ++i) {
        values[i] = g[i].value;
        if (derivatives.empty()) continue;
        double* d = derivatives.data() + 8 * i;
        for (int k = 0; k < 3; ++k) {
            d[k] = g[i].d_origin[std::size_t(k)];
            d[3 + k] = g[i].d_direction[std::size_t(k)];
        }
        d[6] = g[i].d_t_min;
        d[7] = g[i].d_t_max;
    }
}

/// A volume's 3D-DDA, built once and walked by every call, on the host or on one OpenCL device.
class py_ray_operator {
  public:
    py_ray_operator(const nb::ndarray<nb::device::cpu>& values, const vec3& spacing,
                    const vec3& origin, const std::string& device)
        : dda_(std::make_shared<const shell::dda_structure<>>(
              shell::build_dda(volume_from_array(values, spacing, origin).voxels))) {
        if (device.empty()) return;
        context_ = &shared_context(device);
        resident_.emplace(context_->upload(dda_));
    }

    /// The OpenCL device's description, or None on the host.
    nb::object device() const {
        return context_ ? nb::cast(context_->device().description()) : nb::none();
    }

    /// Per ray, the path integral in value x mm and, where asked, its derivatives with respect
    /// to the ray's 8 numbers, (N, 8).
    nb::tuple trace(const exact_ray_array& a, bool gradients) {
        const std::span<const shell::exact_ray> rays = exact_rays_of(a);
        const std::size_t n = rays.size();
        std::vector<double> values(n);
        std::vector<double> derivatives(gradients ? n * 8 : 0);
        {
            nb::gil_scoped_release unlocked;
            // On a device the integrals alone are a kernel of their own, 2.9x the gradients'
            // speed on an H100; the host's walk in double gives both at once.
            if (resident_ && !gradients) {
                const std::vector<float> integrals = resident_->path_integrals(rays);
                std::copy(integrals.begin(), integrals.end(), values.begin());
            } else {
                unpack_gradients(resident_ ? resident_->path_gradients(rays)
                                           : shell::scalar::path_gradients(*dda_, rays),
                                 values, derivatives);
            }
        }
        nb::object d = gradients ? nb::cast(to_numpy(std::move(derivatives), {n, 8})) : nb::none();
        return nb::make_tuple(to_numpy(std::move(values), {n}), d);
    }

    /// The adjoint: per voxel, the sum over rays of weight x the ray's length in it, [z, y, x]:
    /// float64 on the host, float32 (the device's sums) on a device.
    nb::object back_project(const exact_ray_array& a, const weight_array& w) {
        const std::span<const shell::exact_ray> rays = exact_rays_of(a);
        const std::span<const double> weights(w.data(), w.shape(0));
        const shell::index3 n = dda_->grid.dims;
        const std::initializer_list<std::size_t> shape{std::size_t(n[2]), std::size_t(n[1]),
                                                       std::size_t(n[0])};
        if (resident_) {
            std::vector<float> out;
            {
                nb::gil_scoped_release unlocked;
                const std::vector<float> narrow(weights.begin(), weights.end());
                out = resident_->back_project(rays, std::span<const float>(narrow));
            }
            return nb::cast(to_numpy(std::move(out), shape));
        }
        std::vector<double> out;
        {
            nb::gil_scoped_release unlocked;
            out = shell::scalar::back_project(*dda_, rays, weights);
        }
        return nb::cast(to_numpy(std::move(out), shape));
    }

    /// The device seconds of the last call's transfers and kernels (profiling events); None on
    /// the host.
    nb::object last_timing() const {
        if (!resident_) return nb::none();
        const shell::opencl::timing& t = resident_->last_timing();
        nb::dict out;
        out["upload_s"] = t.upload_s;
        out["kernel_s"] = t.kernel_s;
        out["download_s"] = t.download_s;
        return out;
    }

  private:
    std::shared_ptr<const shell::dda_structure<>> dda_;
    shell::opencl::context* context_ = nullptr; ///< shared_context's, where on a device
    std::optional<shell::opencl::resident<shell::dda_structure<>>> resident_;
};

/// A label map's Shell, built once over the lossless BSP of its channel volume (a region per
/// stretch of one label: few and large), and walked by every call: per ray and chosen label the
/// chord length and, where asked, its derivatives with respect to the ray (shell::label_gradient),
/// by the scalar backend in double; where an OpenCL device is named, lengths without derivatives
/// in float on that device, the Shell resident there.
class py_label_operator {
  public:
    py_label_operator(const nb::ndarray<nb::device::cpu>& labels, const vec3& spacing,
                      const vec3& origin, const std::vector<std::uint32_t>& label_values,
                      const std::string& device) {
        const shell::volume<float> map = volume_from_array(labels, spacing, origin).voxels;
        labels_ = shell::chosen_labels(map, label_values);
        const shell::volume<float> channels = shell::label_channels(map, labels_);
        namespace p = shell::partitioners;
        const shell::hierarchical_partition hp =
            p::bsp(p::max_deviation(0.0)).partition_tree(channels);
        shell_ = std::make_shared<const label_shell>(shell::build_shell<shell::label>(
            shell::make_partition<shell::label>(channels, hp.boxes)));
        if (device.empty()) return;
        context_ = &shared_context(device);
        resident_.emplace(context_->upload(shell_));
    }

    /// The chosen labels, one channel each, in channel order.
    const std::vector<std::uint32_t>& labels() const { return labels_; }
    std::size_t regions() const { return shell_->boxes.size(); }
    std::size_t bytes() const { return shell_->bytes(); }
    nb::object device() const {
        return context_ ? nb::cast(context_->device().description()) : nb::none();
    }

    /// Per ray and channel, the chord length in mm, (N, C), and where asked its derivatives with
    /// respect to the ray's 8 numbers, (N, C, 8).
    nb::tuple trace(const exact_ray_array& a, bool gradients) {
        const std::span<const shell::exact_ray> rays = exact_rays_of(a);
        const std::size_t n = rays.size(), c = labels_.size();
        const auto channels = std::uint32_t(c);
        std::vector<double> lengths(n * c);
        std::vector<double> derivatives(gradients ? n * c * 8 : 0);
        {
            nb::gil_scoped_release unlocked;
            if (resident_ && !gradients) {
                const std::vector<float> on_device = resident_->label_lengths(rays, channels);
                std::copy(on_device.begin(), on_device.end(), lengths.begin());
            } else {
                unpack_gradients(shell::scalar::label_gradients(*shell_, rays, channels), lengths,
                                 derivatives);
            }
        }
        nb::object d =
            gradients ? nb::cast(to_numpy(std::move(derivatives), {n, c, 8})) : nb::none();
        return nb::make_tuple(to_numpy(std::move(lengths), {n, c}), d);
    }

  private:
    using label_shell = shell::shell_structure<shell::label>;
    std::vector<std::uint32_t> labels_;
    std::shared_ptr<const label_shell> shell_;
    shell::opencl::context* context_ = nullptr;
    std::optional<shell::opencl::resident<label_shell>> resident_;
};

} // namespace shellrt_py
