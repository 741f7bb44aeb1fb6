/// Wall-clock phases of a shellrt command.
#pragma once

#include <chrono>

namespace shell::rt::detail {

using clock = std::chrono::steady_clock;

inline double seconds_since(clock::time_point start) {
    return std::chrono::duration<double>(clock::now() - start).count();
}

} // namespace shell::rt::detail
