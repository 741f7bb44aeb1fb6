/// Homogeneity criteria: when a box of voxels is uniform enough to be one region.
///
/// `std_dev_threshold` is the paper's: a box is a region once the standard deviation of its
/// voxels is at most the threshold. `max_deviation` bounds every voxel's distance to the value
/// the region will carry, |voxel - region value| <= epsilon, so a path integral through the
/// partition is off by at most epsilon x path length. Both are lossless at 0.
#pragma once

#include "shell/box.hpp"
#include "shell/grid.hpp"

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <limits>
#include <stdexcept>
#include <string>

namespace shell::partitioners {

struct box_statistics {
    std::size_t count = 0;
    double sum = 0.0;
    double sum_squares = 0.0;
    float min = std::numeric_limits<float>::infinity();
    float max = -std::numeric_limits<float>::infinity();

    double mean() const { return sum / double(count); }
    double std_dev() const {
        const double m = mean();
        return std::sqrt(std::max(0.0, sum_squares / double(count) - m * m));
    }
};

inline box_statistics statistics(const volume<float>& v, const box& b) {
    box_statistics s;
    for_each_voxel(b, [&](const index3& p) {
        const float x = v.at(p);
        ++s.count;
        s.sum += x;
        s.sum_squares += double(x) * x;
        s.min = std::min(s.min, x);
        s.max = std::max(s.max, x);
    });
    return s;
}

template <class C>
concept homogeneity_criterion = requires(const C& c, const box_statistics& s) {
    { c.homogeneous(s) } -> std::convertible_to<bool>;
};

/// The paper's criterion. At threshold 0 a box must be exactly uniform (min == max), which
/// does not depend on the rounding of the variance.
struct std_dev_threshold {
    double threshold = 0.0;

    explicit std_dev_threshold(double t) : threshold(t) {
        if (!(t >= 0.0 && std::isfinite(t)))
            throw std::invalid_argument("standard-deviation threshold must be finite and >= 0");
    }
    bool homogeneous(const box_statistics& s) const {
        if (threshold == 0.0) return s.min == s.max;
        return s.std_dev() <= threshold;
    }
    std::string describe() const { return "std-dev <= " + std::to_string(threshold); }
};

/// Every voxel within epsilon of the region's value (its mean, as the float the structure stores).
struct max_deviation {
    double epsilon = 0.0;

    explicit max_deviation(double e) : epsilon(e) {
        if (!(e >= 0.0 && std::isfinite(e)))
            throw std::invalid_argument("maximum deviation must be finite and >= 0");
    }
    bool homogeneous(const box_statistics& s) const {
        const double value = double(float(s.mean()));
        return double(s.max) - value <= epsilon && value - double(s.min) <= epsilon;
    }
    std::string describe() const { return "max deviation <= " + std::to_string(epsilon); }
};

} // namespace shell::partitioners
