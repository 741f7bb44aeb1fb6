/// A volume's values as a run integrates them: CT numbers in HU converted to attenuation when
/// asked, or when --hu-conversion auto recognises them; the partition's criterion in the same
/// units. One rule for every front end (the CLI reads a file, Python hands an array).
#pragma once

#include "shell/grid.hpp"
#include "shell/hounsfield.hpp"
#include "shell/pipeline/choices.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace shell::pipeline {

/// What a volume's values were stored as: its voxel type (uint8, int16, float, ...) and range.
struct stored_values {
    std::string voxel_type;
    float min = 0.0f, max = 0.0f;
};

/// Whether a volume holds CT numbers: signed, its minimum about air (-1000 HU; scanners pad the
/// field of view down to -3024) and its maximum within what HU reach.
inline bool holds_hounsfield_units(const stored_values& s) {
    const bool signed_type = s.voxel_type.starts_with("int") || s.voxel_type.starts_with("float");
    return signed_type && s.min <= -900.0f && s.min >= -3100.0f && s.max > 0.0f &&
           s.max <= 32767.0f;
}

/// How a conversion applies to a volume, and the request it makes: its criterion in the
/// integrated values' units, the criterion as given kept for the report.
struct conversion {
    bool linear = false; ///< whether the values are converted from HU
    request job;
    std::string note; ///< what --hu-conversion auto recognised, if it converted
};

/// How `how` applies to values stored as `stored`, for request `q` (its criterion in their units).
inline conversion conversion_of(const stored_values& stored, hu_conversion how, double mu_water,
                                const request& q) {
    if (!(mu_water > 0.0) || !std::isfinite(mu_water))
        throw std::invalid_argument("--mu-water must be a positive attenuation per mm");
    conversion c{how == hu_conversion::linear ||
                     (how == hu_conversion::automatic && holds_hounsfield_units(stored)),
                 q,
                 {}};
    c.job.stated_criterion = q.criterion;
    if (!c.linear) return c;
    c.job.criterion = attenuation_difference(q.criterion, mu_water);
    if (how == hu_conversion::automatic)
        c.note = "values in HU (" + stored.voxel_type + ", minimum " +
                 std::to_string(int(stored.min)) +
                 "): converted to attenuation, mu = mu_water (1 + HU/1000); "
                 "--hu-conversion none keeps them";
    return c;
}

/// Refuses a conversion asked of a saved scene: its values were converted when it was built.
inline void check_scene_conversion(hu_conversion how) {
    if (how == hu_conversion::linear)
        throw std::invalid_argument("a scene's values were converted when it was built: drop "
                                    "--hu-conversion with a scene");
}

} // namespace shell::pipeline
