/// The error every reader of shell::io throws: the file and the reason, on one line.
#pragma once

#include <filesystem>
#include <stdexcept>
#include <string>
#include <system_error>

namespace shell::io {

struct io_error : std::runtime_error {
    using std::runtime_error::runtime_error;
};

/// Refuses a missing input before anything else is looked at.
inline void require_exists(const std::string& path) {
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) throw io_error(path + ": no such file or folder");
}

} // namespace shell::io
