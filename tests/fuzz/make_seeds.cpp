// Writes the seed corpus of every libFuzzer target: DIR/<harness>/<seed>.
#include "seeds.hpp"

#include <cstdio>
#include <filesystem>
#include <fstream>

int main(int argc, char** argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: make_seeds DIR\n");
        return 2;
    }
    namespace fs = std::filesystem;
    using namespace shell::fuzz;
    const std::pair<const char*, std::vector<seed>> sets[] = {
        {"hostile_rays", hostile_ray_seeds()},      {"ray_file", ray_file_seeds()},
        {"partition", partition_seeds()},           {"scene_file", scene_file_seeds()},
        {"metaimage_file", metaimage_file_seeds()}, {"mesh_file", mesh_file_seeds()}};
    for (const auto& [harness, seeds] : sets) {
        const fs::path folder = fs::path(argv[1]) / harness;
        fs::create_directories(folder);
        for (const seed& s : seeds)
            std::ofstream(folder / s.name, std::ios::binary)
                .write(reinterpret_cast<const char*>(s.data.data()),
                       std::streamsize(s.data.size()));
    }
    return 0;
}
