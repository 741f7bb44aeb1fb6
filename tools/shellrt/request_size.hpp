/// What a request would hold at once, checked against the memory there is before any work: for
/// shellrt drr, trace and render, so that a run too large for the machine is refused at once with
/// the bytes it would need instead of failing with std::bad_alloc or being killed.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <stdexcept>
#include <string>

namespace shell::rt::detail {

/// This machine's physical memory in bytes; 0 where the system does not say.
inline std::uint64_t physical_memory() {
    const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGESIZE);
    return pages > 0 && page > 0 ? std::uint64_t(pages) * std::uint64_t(page) : 0;
}

/// "680.0 GB (680000000000 bytes)", "6800 bytes"; in double, as a request's estimate may pass
/// 2^64 bytes.
inline std::string bytes_text(double bytes) {
    char text[80];
    if (bytes >= 1e9)
        std::snprintf(text, sizeof text, "%.1f GB (%.0f bytes)", bytes / 1e9, bytes);
    else if (bytes >= 1e6)
        std::snprintf(text, sizeof text, "%.1f MB (%.0f bytes)", bytes / 1e6, bytes);
    else
        std::snprintf(text, sizeof text, "%.0f bytes", bytes);
    return text;
}

/// Refuses, before anything is read, what a request would hold at once (`bytes`, described by
/// `what`) beyond `max_memory` (0: no limit) or beyond this machine's memory: a run that cannot
/// fit would otherwise fail with std::bad_alloc after reading its input, or be killed.
inline void check_fits_memory(const std::string& what, double bytes, std::uint64_t max_memory) {
    if (max_memory && bytes > double(max_memory))
        throw std::invalid_argument(what + " would need " + bytes_text(bytes) +
                                    ", more than --max-memory " + bytes_text(double(max_memory)));
    const std::uint64_t machine = physical_memory();
    if (machine && bytes > double(machine))
        throw std::invalid_argument(what + " would need " + bytes_text(bytes) +
                                    ", more than this machine's memory of " +
                                    bytes_text(double(machine)));
}

} // namespace shell::rt::detail
