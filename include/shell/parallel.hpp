/// Work on every CPU core: chunks of an index range handed out on demand, so fast threads take
/// more and none idles while work is left.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

#if defined(__linux__)
#include <sched.h>
#endif

namespace shell {

/// The hardware threads this process may run on: the CPUs of its affinity mask where the system
/// has one (taskset, a container's cpuset), else std::thread::hardware_concurrency; at least 1.
inline unsigned hardware_threads() {
#if defined(__linux__)
    cpu_set_t allowed;
    if (sched_getaffinity(0, sizeof allowed, &allowed) == 0)
        return unsigned(std::max(1, CPU_COUNT(&allowed)));
#endif
    return std::max(1u, std::thread::hardware_concurrency());
}

/// Runs f(i) for every i in [0, n) on all hardware threads; returns when all are done. The first
/// exception thrown by f stops the hand-out of work and is rethrown here, on the caller's thread.
template <class F>
void parallel_for(std::size_t n, F&& f, std::size_t chunk = 256) {
    const std::size_t workers = std::min<std::size_t>(hardware_threads(), (n + chunk - 1) / chunk);
    std::atomic<std::size_t> next{0};
    std::exception_ptr failure;
    std::mutex failure_mutex;
    auto work = [&] {
        try {
            for (std::size_t start; (start = next.fetch_add(chunk)) < n;)
                for (std::size_t i = start; i < std::min(n, start + chunk); ++i) f(i);
        } catch (...) {
            const std::lock_guard lock(failure_mutex);
            if (!failure) failure = std::current_exception();
            next = n;
        }
    };
    {
        std::vector<std::jthread> pool;
        for (std::size_t w = 1; w < workers; ++w) pool.emplace_back(work);
        work();
    }
    if (failure) std::rethrow_exception(failure);
}

} // namespace shell
