// The fuzz harnesses (tests/fuzz) on their seeds, which they must serve, on every input kept in
// tests/fuzz/regressions/<harness>/ (inputs that once broke a property), which must now pass, and
// the ITK-backed volume harness on blind mutations of its seeds ($SHELL_FUZZ_MUTATIONS per seed).
#include "fuzz/mesh_harness.hpp"
#include "fuzz/volume_harness.hpp"

#include <doctest/doctest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>

using namespace shell;
namespace fs = std::filesystem;

namespace {

const std::pair<const char*, std::function<fuzz::outcome(fuzz::bytes)>> harnesses[] = {
    {"hostile_rays", fuzz::hostile_rays},
    {"ray_file", fuzz::ray_file},
    {"partition", fuzz::partition},
    {"scene_file", fuzz::scene_file},
    {"metaimage_file", fuzz::metaimage_file},
    {"volume_file", fuzz::volume_file},
    {"mesh_file", fuzz::mesh_file}};

std::vector<fuzz::seed> seeds_of(const std::string& harness) {
    if (harness == "hostile_rays") return fuzz::hostile_ray_seeds();
    if (harness == "ray_file") return fuzz::ray_file_seeds();
    if (harness == "partition") return fuzz::partition_seeds();
    if (harness == "scene_file") return fuzz::scene_file_seeds();
    if (harness == "metaimage_file") return fuzz::metaimage_file_seeds();
    if (harness == "mesh_file") return fuzz::mesh_file_seeds();
    return fuzz::volume_file_seeds();
}

} // namespace

TEST_CASE("fuzz harnesses serve their seeds") {
    for (const auto& [name, harness] : harnesses) {
        const std::vector<fuzz::seed> seeds = seeds_of(name);
        CHECK(!seeds.empty());
        for (const fuzz::seed& s : seeds) {
            const std::string where = std::string(name) + "/" + s.name;
            INFO(where);
            CHECK(harness(s.data) == fuzz::outcome::served);
        }
    }
}

TEST_CASE("fuzz harnesses hold on every kept regression input") {
    std::size_t replayed = 0;
    for (const auto& [name, harness] : harnesses) {
        const fs::path folder = fs::path(SHELL_SOURCE_DIR) / "tests/fuzz/regressions" / name;
        if (!fs::is_directory(folder)) continue;
        for (const auto& entry : fs::directory_iterator(folder)) {
            INFO(entry.path().string());
            std::ifstream in(entry.path(), std::ios::binary);
            const std::vector<std::uint8_t> data((std::istreambuf_iterator<char>(in)),
                                                 std::istreambuf_iterator<char>());
            harness(data); // aborts on a broken property
            ++replayed;
        }
    }
    MESSAGE(replayed, " kept inputs replayed");
}

TEST_CASE("the volume readers hold on blind mutations of every format's seed") {
    const char* env = std::getenv("SHELL_FUZZ_MUTATIONS");
    const long per_seed = env ? std::atol(env) : 2000;
    std::mt19937 rng(20261213);
    std::size_t served = 0, refused = 0;
    for (const fuzz::seed& s : fuzz::volume_file_seeds())
        for (long i = 0; i < per_seed; ++i) {
            const std::vector<std::uint8_t> input = fuzz::mutated(s.data, rng);
            // Kept where a broken property (an abort) leaves it, to be added to the regressions.
            std::ofstream("fuzz-volume-input.bin", std::ios::binary)
                .write(reinterpret_cast<const char*>(input.data()), std::streamsize(input.size()));
            (fuzz::volume_file(input) == fuzz::outcome::served ? served : refused) += 1;
            fuzz::metaimage_file({input.data() + 1, input.size() - 1});
        }
    const std::size_t total = served + refused;
    MESSAGE(total, " mutated volume files: ", served, " read, ", refused, " refused");
    CHECK(refused > 0);
}
