// Must not compile: float is a value, not an attribute policy.
#include "shell/partition.hpp"
#include "shell/partitioners/voxels.hpp"

int main() {
    const shell::volume<float> v(shell::grid{});
    return int(shell::make_partition<float>(v, shell::partitioners::voxels{}).regions());
}
