// Must not compile: a type without partition() and name() used as a partitioner.
#include "shell/partition.hpp"

struct not_a_partitioner {
    int regions = 3;
};

int main() {
    const shell::volume<float> v(shell::grid{});
    return int(shell::make_partition<shell::density>(v, not_a_partitioner{}).regions());
}
