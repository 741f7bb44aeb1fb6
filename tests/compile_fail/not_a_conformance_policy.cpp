// Must not compile: a conformance policy without its epsilon.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include "shell/partitioners/voxels.hpp"
#include "shell/testing/conformance.hpp"

struct incomplete_policy {
    static constexpr const char* name = "incomplete";
    static shell::partitioners::voxels make() { return {}; }
};

int main() {
    shell::testing::check_combination<
        shell::testing::combination<incomplete_policy, shell::density, shell::testing::shell_policy,
                                    shell::testing::scalar_backend>>();
}
