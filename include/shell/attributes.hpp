/// Attribute policies: what a region carries in the 32-bit attribute of its shell units.
///
/// A model of `attribute` names its host value type, how a region's value is formed from the
/// voxels of its box, and how it is encoded into and decoded from the 32 bits a device sees.
#pragma once

#include "shell/box.hpp"
#include "shell/grid.hpp"

#include <bit>
#include <concepts>
#include <cstdint>
#include <stdexcept>

namespace shell {

template <class A>
concept attribute = requires(const typename A::value_type& value, std::uint32_t bits,
                             const volume<float>& v, const box& b) {
    typename A::value_type;
    { A::encode(value) } -> std::same_as<std::uint32_t>;
    { A::decode(bits) } -> std::same_as<typename A::value_type>;
    { A::form(v, b) } -> std::same_as<typename A::value_type>;
};

/// A density (HU, linear attenuation, mass density, ...): the region's value is the mean of its
/// voxels, so a lossless partition (uniform regions) reproduces every voxel exactly.
struct density {
    using value_type = float;
    static std::uint32_t encode(float v) { return std::bit_cast<std::uint32_t>(v); }
    static float decode(std::uint32_t bits) { return std::bit_cast<float>(bits); }
    static float form(const volume<float>& v, const box& b) {
        double sum = 0.0;
        for_each_voxel(b, [&](const index3& p) { sum += v.at(p); });
        return float(sum / double(b.voxel_count()));
    }
};

/// A label (material id, organ, object-list index): every voxel of a region must carry the same
/// value, which must be a non-negative integer below 2^24 (exact in the float volume).
struct label {
    using value_type = std::uint32_t;
    static std::uint32_t encode(std::uint32_t v) { return v; }
    static std::uint32_t decode(std::uint32_t bits) { return bits; }
    static std::uint32_t form(const volume<float>& v, const box& b) {
        const float first = v.at(b.lo);
        for_each_voxel(b, [&](const index3& p) {
            if (v.at(p) != first)
                throw std::invalid_argument("label region " + to_string(b) +
                                            " holds more than one label");
        });
        if (!(first >= 0.0f && first < 16777216.0f && float(std::uint32_t(first)) == first))
            throw std::invalid_argument("label " + std::to_string(first) + " in region " +
                                        to_string(b) + " is not an integer in [0, 2^24)");
        return std::uint32_t(first);
    }
};

} // namespace shell
