/// Wall-clock timing shared by the examples' benchmarks.
#pragma once

#include <algorithm>
#include <chrono>

namespace shell::examples {

inline double seconds_since(std::chrono::steady_clock::time_point start) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

/// The best wall seconds of three runs of f (the machine may be shared: the best is the least
/// disturbed).
template <class F>
double best_of_three(F&& f) {
    double best = 1e300;
    for (int i = 0; i < 3; ++i) {
        const auto start = std::chrono::steady_clock::now();
        f();
        best = std::min(best, seconds_since(start));
    }
    return best;
}

} // namespace shell::examples
