// shellrt._core's reading of volume files (shellrt.read_volume) through shell::io: ITK and CGAL's
// ImageIO. The one part of the module that needs ITK, included only where the build has it
// (python/CMakeLists.txt); module.cpp refuses the call in one line otherwise.
#pragma once

#include "arrays.hpp"

#include "shell/io/io_error.hpp"
#include "shell/io/volume.hpp"

#include <nanobind/nanobind.h>

#include <string>
#include <utility>

namespace shellrt_py {

py_volume read_volume(const std::string& path) {
    nb::gil_scoped_release unlocked;
    shell::io::require_exists(path);
    shell::io::loaded_volume in = shell::io::read_volume(path);
    return py_volume{
        std::move(in.voxels),
        {std::move(in.info.format), std::move(in.info.voxel_type), in.info.min, in.info.max}};
}

} // namespace shellrt_py
