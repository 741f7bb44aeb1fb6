/// The error every reader of shell::io throws: the file and the reason, on one line.
#pragma once

#include <stdexcept>

namespace shell::io {

struct io_error : std::runtime_error {
    using std::runtime_error::runtime_error;
};

} // namespace shell::io
