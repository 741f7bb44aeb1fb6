/// The custom partitioner: a box list the user brings (their own decomposition), checked by the
/// validator when the partition is made, so gaps and overlaps are reported with the boxes.
#pragma once

#include "shell/box.hpp"
#include "shell/grid.hpp"
#include "shell/partition.hpp"

#include <string>
#include <vector>

namespace shell::partitioners {

class custom {
  public:
    explicit custom(std::vector<box> boxes) : boxes_(std::move(boxes)) {}

    std::string name() const { return "custom"; }

    std::vector<box> partition(const volume<float>& v) const {
        validate_partition(v.grid, boxes_);
        return boxes_;
    }

  private:
    std::vector<box> boxes_;
};

} // namespace shell::partitioners
