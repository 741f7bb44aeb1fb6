/// A built Shell structure: the unit array of shell/shell_layout.hpp and the host-side tables
/// that map results back to regions.
#pragma once

#include "shell/attributes.hpp"
#include "shell/box.hpp"
#include "shell/grid.hpp"
#include "shell/shell_layout.hpp"

#include <algorithm>
#include <cstdint>
#include <vector>

namespace shell {

template <attribute A = density, shell_layout Layout = paper_layout>
struct shell_structure {
    using attribute_type = A;
    using layout_type = Layout;

    shell::grid grid;
    /// Entry table at 0, then one SR per region; in the narrow layout their 4-byte words, then
    /// the region records.
    std::vector<shell_unit> units;
    std::vector<box> boxes;           ///< region boxes by region id
    std::vector<std::uint32_t> bases; ///< first cell of each region's SR, increasing with the id

    std::size_t regions() const { return boxes.size(); }
    std::size_t bytes() const { return units.size() * sizeof(shell_unit); }

    /// The region whose SR starts at `base` (a walk reports regions by their base).
    std::uint32_t region_of_base(std::uint32_t base) const {
        return std::uint32_t(std::lower_bound(bases.begin(), bases.end(), base) - bases.begin());
    }
};

template <class S>
inline constexpr bool is_shell_structure = false;
template <attribute A, class L>
inline constexpr bool is_shell_structure<shell_structure<A, L>> = true;

} // namespace shell
