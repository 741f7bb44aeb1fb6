// The Python module's arrays: volumes from numpy (any integer or float dtype, any strides),
// results to numpy without a copy, and the caller's rays in place.
#pragma once

#include "shell/grid.hpp"
#include "shell/ray.hpp"

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <limits>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace shellrt_py {

namespace nb = nanobind;
using shell::vec3;

// (N, 8) float32 rows are the library's rays in memory: traced in place, not copied.
static_assert(sizeof(shell::ray) == 8 * sizeof(float));
static_assert(offsetof(shell::ray, direction) == 3 * sizeof(float));
static_assert(offsetof(shell::ray, t_min) == 6 * sizeof(float));
static_assert(offsetof(shell::ray, t_max) == 7 * sizeof(float));

/// What was known of a volume's storage: where it came from, and the voxel type and value range
/// that the HU detection of `hu_conversion='auto'` reads. Its own, not shell::io::volume_info, so
/// that a module built without ITK (python/CMakeLists.txt) holds volumes too.
struct volume_storage {
    std::string format;     ///< "MetaImage", "NRRD", "NIfTI", "DICOM series", "INR", "array", ...
    std::string voxel_type; ///< "int16", "uint8", "uint16", "float", or the array's dtype
    float min = 0.0f, max = 0.0f;
};

/// A volume as the library holds it (x fastest) and what was known of its storage.
struct py_volume {
    shell::volume<float> voxels;
    volume_storage info;
};

void set_range(py_volume& v) {
    const auto [lo, hi] = std::minmax_element(v.voxels.values.begin(), v.voxels.values.end());
    v.info.min = *lo;
    v.info.max = *hi;
}

template <class T>
void copy_strided(const nb::ndarray<nb::device::cpu>& a, std::vector<float>& out) {
    const T* data = static_cast<const T*>(a.data());
    std::size_t i = 0;
    for (std::size_t z = 0; z < a.shape(0); ++z)
        for (std::size_t y = 0; y < a.shape(1); ++y)
            for (std::size_t x = 0; x < a.shape(2); ++x)
                out[i++] =
                    float(data[std::int64_t(z) * a.stride(0) + std::int64_t(y) * a.stride(1) +
                               std::int64_t(x) * a.stride(2)]);
}

/// Takes an array of any shape, so that a wrong one is refused in one line of ours rather than
/// in nanobind's list of the signatures it tried.
py_volume volume_from_array(const nb::ndarray<nb::device::cpu>& a, const vec3& spacing,
                            const vec3& origin) {
    if (a.ndim() != 3) {
        std::string shape;
        for (std::size_t d = 0; d < a.ndim(); ++d)
            shape += (d ? ", " : "") + std::to_string(a.shape(d));
        throw std::invalid_argument("the volume array must be 3-D, indexed [z, y, x]; got " +
                                    std::to_string(a.ndim()) + "-D, shape (" + shape +
                                    (a.ndim() == 1 ? ",)" : ")"));
    }
    py_volume v;
    shell::grid g;
    // numpy's (z, y, x), as SimpleITK's GetArrayFromImage gives it; the grid is (x, y, z).
    for (int axis = 0; axis < 3; ++axis) {
        const std::size_t n = a.shape(2 - axis);
        if (n == 0 || n > std::size_t(std::numeric_limits<int>::max()))
            throw std::invalid_argument("the volume array must have at least one voxel on each "
                                        "axis");
        g.dims[axis] = int(n);
    }
    g.spacing = spacing;
    g.origin = origin;
    v.voxels = shell::volume<float>(g);
    v.info.format = "array";
    const nb::dlpack::dtype t = a.dtype();
    auto is = [&](auto sample) { return t == nb::dtype<decltype(sample)>(); };
    std::vector<float>& out = v.voxels.values;
    if (is(float{}))
        copy_strided<float>(a, out), v.info.voxel_type = "float";
    else if (is(double{}))
        copy_strided<double>(a, out), v.info.voxel_type = "float64";
    else if (is(std::int16_t{}))
        copy_strided<std::int16_t>(a, out), v.info.voxel_type = "int16";
    else if (is(std::uint16_t{}))
        copy_strided<std::uint16_t>(a, out), v.info.voxel_type = "uint16";
    else if (is(std::uint8_t{}))
        copy_strided<std::uint8_t>(a, out), v.info.voxel_type = "uint8";
    else if (is(std::int8_t{}))
        copy_strided<std::int8_t>(a, out), v.info.voxel_type = "int8";
    else if (is(std::int32_t{}))
        copy_strided<std::int32_t>(a, out), v.info.voxel_type = "int32";
    else if (is(std::uint32_t{}))
        copy_strided<std::uint32_t>(a, out), v.info.voxel_type = "uint32";
    else if (is(std::int64_t{}))
        copy_strided<std::int64_t>(a, out), v.info.voxel_type = "int64";
    else
        throw std::invalid_argument("the volume array must hold integers or floats (int8 to "
                                    "int64, uint8 to uint32, float32 or float64)");
    shell::require_finite(v.voxels);
    set_range(v);
    return v;
}

/// Owns a buffer of T for a numpy array that refers to it.
template <class T>
nb::ndarray<nb::numpy, T> to_numpy(std::vector<T>&& values,
                                   std::initializer_list<std::size_t> shape) {
    auto* held = new std::vector<T>(std::move(values));
    nb::capsule owner(held, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
    return nb::ndarray<nb::numpy, T>(held->data(), shape, owner);
}

/// The caller's rays: an (N, 8) float32 C-contiguous array is used in place; (N, 6) gets
/// t in [0, inf) as a ray file's six columns do.
struct ray_input {
    std::vector<shell::ray> owned;
    std::span<const shell::ray> rays;
};

using ray_array = nb::ndarray<const float, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

ray_input rays_of(const ray_array& a) {
    ray_input in;
    const std::size_t n = a.shape(0);
    if (a.shape(1) == 8) {
        in.rays = {reinterpret_cast<const shell::ray*>(a.data()), n};
        return in;
    }
    if (a.shape(1) != 6)
        throw std::invalid_argument("rays must be an (N, 6) array of ox,oy,oz,dx,dy,dz or an "
                                    "(N, 8) array with t_min,t_max; got " +
                                    std::to_string(a.shape(1)) + " columns");
    in.owned.resize(n);
    const float* p = a.data();
    for (std::size_t i = 0; i < n; ++i, p += 6) {
        std::copy(p, p + 3, in.owned[i].origin.begin());
        std::copy(p + 3, p + 6, in.owned[i].direction.begin());
    }
    in.rays = in.owned;
    return in;
}

} // namespace shellrt_py
