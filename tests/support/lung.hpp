/// The shared lung CT, for tests that need real data.
#pragma once

#include "shell/io/metaimage.hpp"

#include <cstdlib>
#include <fstream>
#include <optional>
#include <string>

namespace shell::test {

/// What a test that needs the lung CT says when it is not there.
inline constexpr const char* lung_ct_absent =
    "skipped: ../shared/data/lung-t0.mha is absent (set SHELL_LUNG_CT to its path)";

/// Where the shared lung CT is looked for: SHELL_LUNG_CT, else ../shared beside this checkout.
inline std::string lung_ct_path() {
    const char* env = std::getenv("SHELL_LUNG_CT");
    return env ? env : SHELL_SOURCE_DIR "/../shared/data/lung-t0.mha";
}

/// The shared lung CT, if it is there.
inline std::optional<volume<float>> lung_ct() {
    const std::string path = lung_ct_path();
    if (!std::ifstream(path)) return std::nullopt;
    return io::read_metaimage(path);
}

} // namespace shell::test
