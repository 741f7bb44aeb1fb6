/// A scratch folder for tests that write files: one per test program, under the system's
/// temporary folder.
#pragma once

#include <filesystem>
#include <string>

namespace shell::test {

/// The path of `name` inside the scratch folder `folder`, which is created if needed.
inline std::filesystem::path scratch_file(const std::string& folder, const std::string& name) {
    const std::filesystem::path dir = std::filesystem::temp_directory_path() / folder;
    std::filesystem::create_directories(dir);
    return dir / name;
}

} // namespace shell::test
