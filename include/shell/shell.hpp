/// The core of shell: include this for the grid, label maps, partitions, the Shell builder, the walker and
/// its queries, mesh scenes and their first-hit queries. Partitioners (the mesh voxeliser among
/// them), backends and readers have their own headers and CMake targets.
#pragma once

#include "shell/attributes.hpp"
#include "shell/box.hpp"
#include "shell/grid.hpp"
#include "shell/labels.hpp"
#include "shell/mesh.hpp"
#include "shell/partition.hpp"
#include "shell/queries.hpp"
#include "shell/ray.hpp"
#include "shell/shell_builder.hpp"
#include "shell/shell_layout.hpp"
#include "shell/shell_structure.hpp"
#include "shell/walker.hpp"
