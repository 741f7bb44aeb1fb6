// shellrt._core: the C++ side of the Python package (python/shellrt): a front end of the
// pipeline (shell/pipeline/job.hpp), as shellrt is, so that a call and the matching shellrt
// command run the same job and give the same images and the same one-line messages.
#include "arrays.hpp"
#include "calls.hpp"
#include "operator.hpp"

#include "shell/phantom.hpp"

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <variant>
#include <vector>

#if SHELLRT_WITH_ITK
#include "volume_files.hpp"
#else
namespace shellrt_py {
/// A module built without ITK (python/CMakeLists.txt): volumes come from arrays alone.
py_volume read_volume(const std::string&) {
    throw std::runtime_error(
        "shellrt was built without ITK, so it reads no volume files: reinstall it where ITK and "
        "CGAL's ImageIO are installed (Debian: libinsighttoolkit5-dev libcgal-dev; "
        "scripts/install-deps), or pass the voxels as an array: shellrt.Volume(array, spacing, "
        "origin)");
}
} // namespace shellrt_py
#endif

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using namespace shellrt_py;

namespace rt = shell::rt;
namespace pipeline = shell::pipeline;
using shell::density;
using shell::vec3;

std::vector<nb::dict> devices() {
    std::vector<shell::opencl::device_info> found;
    try {
        found = shell::opencl::devices();
    } catch (const shell::opencl::error&) {
        return {}; // no platform or no device: an empty listing, not an error
    }
    std::vector<nb::dict> out;
    for (const shell::opencl::device_info& d : found) {
        nb::dict e;
        e["index"] = d.index;
        e["platform"] = d.platform;
        e["name"] = d.name;
        e["version"] = d.version;
        e["gpu"] = d.gpu;
        e["global_memory"] = d.global_memory;
        e["max_allocation"] = d.max_allocation;
        e["compute_units"] = d.compute_units;
        e["description"] = d.description();
        out.push_back(std::move(e));
    }
    return out;
}

/// What a volume is, in a line: printing one must not list its voxels, nor say only where it
/// lies in memory.
std::string volume_repr(const py_volume& v) {
    const shell::grid& g = v.voxels.grid;
    char text[320];
    std::snprintf(text, sizeof text,
                  "<shellrt.Volume shape (%d, %d, %d), %s from %s, spacing (%g, %g, %g) mm, "
                  "values [%g, %g]>",
                  g.dims[2], g.dims[1], g.dims[0], v.info.voxel_type.c_str(), v.info.format.c_str(),
                  g.spacing[0], g.spacing[1], g.spacing[2], double(v.info.min), double(v.info.max));
    return text;
}

std::string scene_repr(const py_scene& s) {
    return visit(s, [](const auto& h) {
        const shell::grid& g = h.parts.grid;
        char text[320];
        std::snprintf(text, sizeof text,
                      "<shellrt.Scene shape (%d, %d, %d), %zu regions (%.2f voxels/region), "
                      "%s-layout Shell %.1f MB>",
                      g.dims[2], g.dims[1], g.dims[0], h.parts.regions(),
                      h.parts.mean_voxels_per_region(),
                      std::decay_t<decltype(h.shell)>::layout_type::name, h.shell.bytes() / 1e6);
        return std::string(text);
    });
}

} // namespace

NB_MODULE(_core, m) {
    // A _RayOperator lives on in PyTorch's autograd graphs and modules, whose reference cycles
    // the interpreter may leave uncollected at exit: nanobind would report them as our leaks.
    nb::set_leak_warnings(false);
    m.doc() = "The compiled core of shellrt; use the shellrt package's functions.";
    nb::exception<shell::io::io_error>(m, "InputError", PyExc_OSError);
    nb::exception<shell::io::output_error>(m, "OutputError", PyExc_OSError);

    nb::class_<py_volume>(m, "Volume",
                          "A CT or any scalar volume: voxels with spacing and origin.\n\n"
                          "array is indexed [z, y, x] (SimpleITK's GetArrayFromImage order); "
                          "spacing and origin are (x, y, z) in mm, as SimpleITK's GetSpacing() "
                          "and GetOrigin() give them. origin is the centre of voxel [0, 0, 0]. "
                          "The values are copied once, as float32.")
        .def(
            "__init__",
            [](py_volume* self, const nb::ndarray<nb::device::cpu>& array, const vec3& spacing,
               const vec3& origin) {
                new (self) py_volume(volume_from_array(array, spacing, origin));
            },
            "array"_a, "spacing"_a = vec3{1.0, 1.0, 1.0}, "origin"_a = vec3{0.0, 0.0, 0.0})
        .def_prop_ro(
            "array",
            [](py_volume& v) {
                const shell::index3& n = v.voxels.grid.dims;
                return nb::ndarray<nb::numpy, float, nb::ndim<3>>(
                    v.voxels.values.data(),
                    {std::size_t(n[2]), std::size_t(n[1]), std::size_t(n[0])}, nb::handle());
            },
            nb::rv_policy::reference_internal,
            "The voxels as float32, [z, y, x], without a copy (writable: it is the volume's own).")
        .def_prop_ro(
            "shape",
            [](const py_volume& v) {
                const shell::index3& n = v.voxels.grid.dims;
                return std::array<int, 3>{n[2], n[1], n[0]};
            },
            "(z, y, x) voxels.")
        .def_prop_ro(
            "spacing", [](const py_volume& v) { return v.voxels.grid.spacing; }, "(x, y, z) mm.")
        .def_prop_ro(
            "origin", [](const py_volume& v) { return v.voxels.grid.origin; },
            "(x, y, z) mm: the centre of voxel [0, 0, 0].")
        .def_prop_ro(
            "format", [](const py_volume& v) { return v.info.format; },
            "The file format read ('MetaImage', 'NRRD', 'NIfTI', 'DICOM series', 'INR'), or "
            "'array'.")
        .def_prop_ro(
            "voxel_type", [](const py_volume& v) { return v.info.voxel_type; },
            "The stored voxel type ('int16', 'uint8', 'uint16', 'float', or the array's dtype).")
        .def_prop_ro(
            "value_range",
            [](const py_volume& v) {
                return std::array<float, 2>{v.info.min, v.info.max};
            },
            "(min, max) of the values as read.")
        .def_prop_ro("holds_hu", &holds_hu,
                     "Whether hu_conversion='auto' takes the values for HU and converts them.")
        .def("__repr__", &volume_repr);

    nb::class_<py_scene>(m, "Scene",
                         "A volume partitioned into box regions, with its split tree and its "
                         "Shell: what shellrt build writes and shellrt drr reads.")
        .def(
            "__init__",
            [](py_scene* self, const py_volume& volume, const std::string& partitioner,
               const std::optional<double>& max_deviation, const std::optional<double>& threshold,
               const std::string& layout, const std::string& hu_conversion, double mu_water,
               std::uint64_t max_memory, const std::string& device) {
                new (self)
                    py_scene(build_scene(volume, partitioner, max_deviation, threshold, layout,
                                         hu_conversion, mu_water, max_memory, device));
            },
            "volume"_a, nb::kw_only(), "partitioner"_a = "octree", "max_deviation"_a = nb::none(),
            "threshold"_a = nb::none(), "layout"_a = "paper", "hu_conversion"_a = "auto",
            "mu_water"_a = shell::mu_water, "max_memory"_a = 0, "device"_a = "",
            "Partitions `volume` (octree, kdtree, bsp or voxels) with a max-deviation bound "
            "(default 0: lossless) or a std-dev threshold, in the volume's units (HU for a "
            "CT), converts HU as drr does, and builds its Shell in the paper, faces, "
            "compressed or narrow layout. max_memory (bytes) or an OpenCL device refuses a Shell "
            "that "
            "would not fit, before it is built.")
        .def_static("load", &load_scene, "path"_a,
                    "Reads a scene file (shellrt build's, or Scene.save's), checking its CRC.")
        .def(
            "save",
            [](const py_scene& s, const std::string& path, bool overwrite) {
                nb::gil_scoped_release unlocked;
                visit(s, [&](const auto& held) {
                    shell::io::save_scene(path, held.parts, held.tree, held.shell, overwrite,
                                          held.deviations);
                });
            },
            "path"_a, "overwrite"_a = false,
            "Writes the scene (atomically; an existing file only with overwrite=True).")
        .def_prop_ro(
            "layout",
            [](const py_scene& s) {
                return visit(s, [](const auto& held) {
                    return std::string(std::decay_t<decltype(held.shell)>::layout_type::name);
                });
            },
            "The Shell's unit layout: 'paper', 'faces', 'compressed' or 'narrow'.")
        .def_prop_ro(
            "regions",
            [](const py_scene& s) {
                return visit(s, [](const auto& h) { return h.parts.regions(); });
            },
            "Regions of the partition.")
        .def_prop_ro(
            "voxels_per_region",
            [](const py_scene& s) {
                return visit(s, [](const auto& h) { return h.parts.mean_voxels_per_region(); });
            },
            "Mean voxels per region.")
        .def_prop_ro(
            "structure_bytes",
            [](const py_scene& s) {
                return visit(s, [](const auto& h) { return h.shell.bytes(); });
            },
            "Bytes of the Shell.")
        .def_prop_ro(
            "shape",
            [](const py_scene& s) {
                return visit(s, [](const auto& h) {
                    const shell::index3& n = h.parts.grid.dims;
                    return std::array<int, 3>{n[2], n[1], n[0]};
                });
            },
            "(z, y, x) voxels of the grid.")
        .def_prop_ro(
            "spacing",
            [](const py_scene& s) {
                return visit(s, [](const auto& h) { return h.parts.grid.spacing; });
            },
            "(x, y, z) mm.")
        .def_prop_ro(
            "origin",
            [](const py_scene& s) {
                return visit(s, [](const auto& h) { return h.parts.grid.origin; });
            },
            "(x, y, z) mm: the centre of voxel [0, 0, 0].")
        .def_prop_ro(
            "note", [](const py_scene& s) { return s.note; },
            "What was recognised in the volume it was built from (HU converted); empty for a "
            "loaded scene.")
        .def("__repr__", &scene_repr);

    m.def("read_volume", &read_volume, "path"_a,
          "Reads a volume: MetaImage, NRRD, NIfTI, a DICOM series (a folder) through ITK, INR "
          "through CGAL. Raises InputError (an OSError) for a missing, unreadable or corrupt "
          "file, and RuntimeError in a module built without ITK.");
    m.def(
        "phantom",
        [](const shell::index3& dims, const vec3& spacing, double noise_hu) {
            py_volume v{shell::thorax_phantom({dims[2], dims[1], dims[0]}, spacing, noise_hu), {}};
            v.info.format = "phantom";
            v.info.voxel_type = "int16";
            set_range(v);
            return v;
        },
        "shape"_a = shell::index3{64, 96, 96}, "spacing"_a = vec3{1.953, 1.953, 2.5},
        "noise_hu"_a = 20.0,
        "The embedded thorax phantom in HU (integers, as an int16 CT), shape (z, y, x), "
        "spacing (x, y, z) mm, centred on the world origin.");

    nb::class_<py_request>(m, "_DrrRequest");
    m.def("_drr_request", &drr_request_of, "sad"_a, "sid"_a, "normal"_a, "vup"_a, "resolution"_a,
          "size"_a, "center"_a.none(), "isocenter"_a.none(), "angles"_a, "start_angle"_a,
          "angle_step"_a.none(), "tolerance"_a, "structure"_a, "hu_conversion"_a, "mu_water"_a,
          "backend"_a, "device"_a, "max_memory"_a, "samples_per_view"_a, "tolerance_check"_a,
          "seed"_a);
    m.def("_drr_volume", &drr_volume, "volume"_a, "request"_a, "exponential"_a);
    m.def("_drr_labels", &drr_labels, "labels"_a, "request"_a, "label_values"_a,
          "density"_a.none());
    m.def("_drr_scene", &drr_scene, "scene"_a, "request"_a, "exponential"_a);
    nb::class_<py_projector>(m, "_Projector")
        .def_prop_ro("structure",
                     [](const py_projector& p) {
                         return std::string(shell::name(p.planned->chosen().structure));
                     })
        .def_prop_ro("plan", [](const py_projector& p) { return p.planned->chosen().plan; })
        .def_prop_ro("explain", [](const py_projector& p) { return p.planned->chosen().explain; })
        .def_prop_ro("backend", [](const py_projector& p) { return p.backend; })
        .def_prop_ro("regions", [](const py_projector& p) { return p.planned->chosen().regions; })
        .def_prop_ro("bytes", [](const py_projector& p) { return p.planned->bytes(); })
        .def_prop_ro("build_s",
                     [](const py_projector& p) {
                         return p.planned->chosen().plan_s + p.planned->chosen().build_s;
                     })
        .def_prop_ro("tolerance",
                     [](const py_projector& p) { return p.planned->chosen().tolerance; })
        .def_prop_ro("note", [](const py_projector& p) { return p.note; });
    m.def("_projector", &make_projector, "volume"_a, "request"_a, "expected_drrs"_a);
    m.def("_projector_drr", &projector_drr, "projector"_a, "request"_a, "exponential"_a);
    m.def("_trace_volume", &trace_volume, "volume"_a, "rays"_a, "query"_a, "structure"_a,
          "backend"_a, "device"_a, "hu_conversion"_a, "mu_water"_a);
    m.def("_trace_scene", &trace_scene, "scene"_a, "rays"_a, "query"_a, "structure"_a, "backend"_a,
          "device"_a);
    nb::class_<py_ray_operator>(m, "_RayOperator")
        .def(nb::init<const nb::ndarray<nb::device::cpu>&, const vec3&, const vec3&,
                      const std::string&>(),
             "volume"_a, "spacing"_a, "origin"_a, "device"_a = "")
        .def("trace", &py_ray_operator::trace, "rays"_a, "gradients"_a)
        .def("back_project", &py_ray_operator::back_project, "rays"_a, "weights"_a)
        .def_prop_ro("device", &py_ray_operator::device)
        .def("last_timing", &py_ray_operator::last_timing);
    nb::class_<py_label_operator>(m, "_LabelOperator")
        .def(nb::init<const nb::ndarray<nb::device::cpu>&, const vec3&, const vec3&,
                      const std::vector<std::uint32_t>&, const std::string&>(),
             "labels"_a, "spacing"_a, "origin"_a, "label_values"_a, "device"_a = "")
        .def("trace", &py_label_operator::trace, "rays"_a, "gradients"_a)
        .def_prop_ro("labels", &py_label_operator::labels)
        .def_prop_ro("regions", &py_label_operator::regions)
        .def_prop_ro("bytes", &py_label_operator::bytes)
        .def_prop_ro("device", &py_label_operator::device);
    m.def("_render", &render, "mesh"_a, "size"_a, "resolution"_a, "eye"_a.none(),
          "look_at"_a.none(), "view_from"_a, "up"_a, "fov"_a, "light"_a, "structure"_a, "backend"_a,
          "device"_a);
    m.def("devices", &devices,
          "The OpenCL devices, in the order a numeric device request indexes them (empty "
          "without an OpenCL platform).");
}
