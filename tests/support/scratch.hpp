/// A scratch folder for tests that write files: one per test program, under the build tree
/// (SHELL_SCRATCH_DIR, which tests/CMakeLists.txt sets), so that nothing lands in the working
/// folder or the source tree and two build trees testing at once never share a file.
#pragma once

#include <filesystem>
#include <string>

#ifndef SHELL_SCRATCH_DIR
#error "SHELL_SCRATCH_DIR must name a scratch folder in the build tree (tests/CMakeLists.txt)"
#endif

namespace shell::test {

/// The path of `name` inside the scratch folder `folder`, which is created if needed.
inline std::filesystem::path scratch_file(const std::string& folder, const std::string& name) {
    const std::filesystem::path dir = std::filesystem::path(SHELL_SCRATCH_DIR) / folder;
    std::filesystem::create_directories(dir);
    return dir / name;
}

} // namespace shell::test
