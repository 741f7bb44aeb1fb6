/// Real CTs for tests: the lung CT (lung-t0.mha, 256x256x128 int16 HU, not distributed with
/// shell) where it is found, and the head CT that scripts/fetch-data writes (data/head-ct.mha).
#pragma once

#include "shell/io/metaimage.hpp"

#include <cstdlib>
#include <fstream>
#include <optional>
#include <string>

namespace shell::test {

/// What a test that pins facts of the lung CT says when it is not there (a std::string: doctest
/// prints a const char* constant as a pointer).
inline const std::string lung_ct_absent =
    "skipped: the lung CT lung-t0.mha is absent (set SHELL_LUNG_CT to its path)";

/// What a test that needs a real CT says when there is none.
inline const std::string real_ct_absent =
    "skipped: no real CT (run scripts/fetch-data for data/head-ct.mha)";

/// Where the lung CT is looked for: SHELL_LUNG_CT, else beside this checkout.
inline std::string lung_ct_path() {
    const char* env = std::getenv("SHELL_LUNG_CT");
    return env ? env : SHELL_SOURCE_DIR "/../shared/data/lung-t0.mha";
}

/// Where the head CT of scripts/fetch-data is looked for: SHELL_HEAD_CT (empty: nowhere), else
/// data/.
inline std::string head_ct_path() {
    const char* env = std::getenv("SHELL_HEAD_CT");
    return env ? env : SHELL_SOURCE_DIR "/data/head-ct.mha";
}

inline std::optional<volume<float>> read_if_present(const std::string& path) {
    if (!std::ifstream(path)) return std::nullopt;
    return io::read_metaimage(path);
}

/// The lung CT, if it is there.
inline std::optional<volume<float>> lung_ct() {
    return read_if_present(lung_ct_path());
}

/// The head CT, if it is there.
inline std::optional<volume<float>> head_ct() {
    return read_if_present(head_ct_path());
}

/// A real CT in HU, for tests that need one but no particular one.
struct real_ct {
    std::string name; ///< "lung" or "head"
    std::string path;
    volume<float> ct;
};

/// The lung CT where it is there, else the head CT, else nothing.
inline std::optional<real_ct> any_real_ct() {
    if (auto lung = lung_ct()) return real_ct{"lung", lung_ct_path(), std::move(*lung)};
    if (auto head = head_ct()) return real_ct{"head", head_ct_path(), std::move(*head)};
    return std::nullopt;
}

} // namespace shell::test
