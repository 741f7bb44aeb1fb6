/// CT numbers (Hounsfield units) as linear attenuation, the quantity a DRR integrates:
/// mu = mu_water (1 + HU / 1000), clamped at 0 below air.
#pragma once

#include "shell/grid.hpp"

#include <algorithm>

namespace shell {

/// Linear attenuation of water per mm, at about 70 keV.
inline constexpr double mu_water = 0.0195;

inline float attenuation(float hu, double water = mu_water) {
    return float(std::max(0.0, water * (1.0 + hu / 1000.0)));
}

/// A difference of HU (a partition criterion, an error bound) in attenuation units.
inline double attenuation_difference(double hu, double water = mu_water) {
    return hu * water / 1000.0;
}

/// Every voxel of a CT in HU converted to attenuation.
inline void to_attenuation(volume<float>& v, double water = mu_water) {
    for (float& x : v.values) x = attenuation(x, water);
}

} // namespace shell
