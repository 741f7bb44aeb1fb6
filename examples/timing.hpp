/// Wall-clock timing shared by the examples' benchmarks.
#pragma once

#include <algorithm>
#include <chrono>
#include <ctime>

namespace shell::examples {

inline double seconds_since(std::chrono::steady_clock::time_point start) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

/// Seconds of CPU time of this process, every thread's together.
inline double cpu_seconds() {
    timespec now{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &now);
    return double(now.tv_sec) + 1e-9 * double(now.tv_nsec);
}

/// What three runs of f took at best: wall seconds, and CPU seconds of every thread (on a shared
/// machine the time a thread waits for a core counts in the first, not in the second).
struct best_times {
    double wall = 1e300;
    double cpu = 1e300;
};

template <class F>
best_times best_times_of_three(F&& f) {
    best_times best;
    for (int i = 0; i < 3; ++i) {
        const auto start = std::chrono::steady_clock::now();
        const double cpu_start = cpu_seconds();
        f();
        best.wall = std::min(best.wall, seconds_since(start));
        best.cpu = std::min(best.cpu, cpu_seconds() - cpu_start);
    }
    return best;
}

/// The best wall seconds of three runs of f (the machine may be shared: the best is the least
/// disturbed).
template <class F>
double best_of_three(F&& f) {
    return best_times_of_three(f).wall;
}

} // namespace shell::examples
