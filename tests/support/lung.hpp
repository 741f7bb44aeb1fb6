/// The shared lung CT, for tests that need real data.
#pragma once

#include "shell/io/metaimage.hpp"

#include <cstdlib>
#include <fstream>
#include <optional>
#include <string>

namespace shell::test {

/// The shared lung CT, if this checkout sits beside ../shared (SHELL_LUNG_CT overrides the path).
inline std::optional<volume<float>> lung_ct() {
    const char* env = std::getenv("SHELL_LUNG_CT");
    const std::string path = env ? env : SHELL_SOURCE_DIR "/../shared/data/lung-t0.mha";
    if (!std::ifstream(path)) return std::nullopt;
    return io::read_metaimage(path);
}

} // namespace shell::test
