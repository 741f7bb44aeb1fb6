// The Python module's calls: each a front end of the pipeline (shell/pipeline/job.hpp), as
// shellrt's commands are, so that a call and the matching command run the same job and give the
// same images and the same one-line messages.
#pragma once

#include "arrays.hpp"
#include "render_command.hpp"

#include "shell/io/scene_file.hpp"
#include "shell/pipeline/job.hpp"
#include "shell/pipeline/label_drrs.hpp"
#include "shell/pipeline/simd_dispatch.hpp"
#include "shell/pipeline/values.hpp"
#include "shell/pipeline/views.hpp"

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/vector.h>

#include <cmath>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <variant>
#include <vector>

namespace shellrt_py {

namespace nb = nanobind;
namespace rt = shell::rt;
namespace pipeline = shell::pipeline;
using shell::density;
using shell::vec3;

/// What a volume's storage says of its values, for the HU rule (shell/pipeline/values.hpp).
shell::pipeline::stored_values stored(const py_volume& v) {
    return {v.info.voxel_type, v.info.min, v.info.max};
}

bool holds_hu(const py_volume& v) {
    return shell::pipeline::holds_hounsfield_units(stored(v));
}

/// A volume's values as a run integrates them: converted to attenuation, or the caller's own
/// (not copied) when no conversion applies; the request's criterion in their units.
struct converted {
    std::optional<shell::volume<float>> owned;
    const shell::volume<float>* voxels = nullptr;
    pipeline::request job;
    std::string note;
};

converted convert(const py_volume& in, const pipeline::request& q, pipeline::hu_conversion how,
                  double mu_water) {
    pipeline::conversion c = pipeline::conversion_of(stored(in), how, mu_water, q);
    converted out;
    out.voxels = &in.voxels;
    out.job = std::move(c.job);
    out.note = std::move(c.note);
    if (!c.linear) return out;
    out.owned = in.voxels;
    shell::to_attenuation(*out.owned, mu_water);
    out.voxels = &*out.owned;
    return out;
}

/// A partitioned volume with its split tree and its Shell, in one of the unit layouts; shared
/// with the jobs that trace it (no copy of its Shell).
struct py_scene {
    std::shared_ptr<const pipeline::any_scene> held;
    std::string note; ///< what was recognised in the volume it was built from
};

template <class F>
decltype(auto) visit(const py_scene& s, F&& f) {
    return std::visit(std::forward<F>(f), *s.held);
}

/// What a run asks, parsed from Python's arguments once: the pipeline's request, the views, how
/// the values convert, the backend.
struct py_request {
    pipeline::request job;
    pipeline::view_request views;
    pipeline::hu_conversion hu = pipeline::hu_conversion::automatic;
    double mu_water = shell::mu_water;
    shell::backend_kind backend = shell::backend_kind::simd;
    std::string device;

    shell::backend_choice open() const {
        return shell::backend_choice(backend, device, nullptr, pipeline::widest_packet_walks());
    }
};

py_request drr_request_of(const double sad, double sid, const vec3& normal, const vec3& vup,
                          const std::array<int, 2>& resolution, const std::array<double, 2>& size,
                          const std::optional<std::array<double, 2>>& center,
                          const std::optional<vec3>& isocenter, int angles, double start_angle,
                          const std::optional<double>& angle_step, double tolerance,
                          const std::string& structure, const std::string& hu_conversion,
                          double mu_water, const std::string& backend, const std::string& device,
                          std::uint64_t max_memory, std::size_t samples_per_view,
                          const std::string& tolerance_check, std::uint64_t seed) {
    py_request q;
    q.job.check = shell::parse<pipeline::tolerance_check>(tolerance_check);
    q.job.seed = seed;
    q.views.geometry.sad = sad;
    q.views.geometry.sid = sid;
    q.views.geometry.normal = normal;
    q.views.geometry.vup = vup;
    q.views.geometry.resolution = resolution;
    q.views.geometry.size_mm = size;
    if (center) q.views.geometry.center_px = *center;
    q.views.geometry.isocenter = isocenter;
    q.views.angles = angles;
    q.views.start_angle = start_angle;
    if (angle_step) q.views.angle_step = *angle_step;
    q.job.tolerance = tolerance;
    q.job.structure = shell::parse<pipeline::structure_kind>(structure);
    // A volume's Shell is over the lossless BSP, as the planner estimates it (Python names no
    // partition: a Scene is built for that).
    q.job.partitioner = pipeline::partitioner_kind::bsp;
    q.hu = shell::parse<pipeline::hu_conversion>(hu_conversion);
    q.mu_water = mu_water;
    q.backend = shell::parse<shell::backend_kind>(backend);
    q.device = device;
    q.job.max_memory = max_memory;
    if (samples_per_view == 0) throw std::invalid_argument("samples_per_view must be at least 1");
    q.job.samples_per_view = samples_per_view;
    return q;
}

/// The images of every view in one (views, rows, cols) buffer, exp(-integral) if asked.
std::vector<float> stacked(const std::vector<std::vector<float>>& images, bool exponential) {
    std::vector<float> out;
    for (const std::vector<float>& image : images)
        out.insert(out.end(), image.begin(), image.end());
    if (exponential)
        for (float& p : out) p = std::exp(-p);
    return out;
}

nb::dict drr_result(const pipeline::drr_result& t, const py_request& q, bool exponential,
                    const std::string& note) {
    const auto [w, h] = q.views.resolution();
    const pipeline::report& r = t.chosen;
    nb::dict d;
    d["images"] =
        to_numpy(stacked(t.images, exponential), {t.images.size(), std::size_t(h), std::size_t(w)});
    d["structure"] = shell::name(r.structure);
    d["plan"] = r.plan;
    d["explain"] = r.explain;
    d["tolerance"] = r.tolerance;
    d["measured"] = r.measured;
    // Nothing measured (an exact structure): None, not the 0 of an error found to be none.
    if (r.measured) {
        d["error_worst"] = r.error.worst;
        d["error_mean"] = r.error.mean();
        d["body_rays"] = r.error.body_rays;
    } else {
        d["error_worst"] = nb::none();
        d["error_mean"] = nb::none();
        d["body_rays"] = nb::none();
    }
    d["tolerance_check"] = shell::name(r.check);
    // A lossy partition's certified bound: every body pixel within the tolerance (certified
    // check), what retracing cost, and the largest bound a pixel kept; None where there is none.
    if (r.bounded) {
        d["certified_bound"] = r.certificate.worst_bound;
        d["retraced"] = r.certificate.retraced;
        d["retrace_candidates"] = r.certificate.candidates;
        d["retrace_s"] = r.certificate.retrace_s;
    } else {
        d["certified_bound"] = nb::none();
        d["retraced"] = nb::none();
        d["retrace_candidates"] = nb::none();
        d["retrace_s"] = nb::none();
    }
    d["regions"] = r.regions;
    d["build_s"] = r.plan_s + r.build_s;
    d["trace_s"] = r.trace_s;
    d["note"] = note;
    return d;
}

/// A volume planned and built once for DRRs of many poses: a job of the pipeline.
struct py_projector {
    std::shared_ptr<const pipeline::job> planned;
    shell::grid grid;
    std::string backend; ///< what it traces on, as its cost model names it
    std::string note;
};

/// The projector of a volume, planned on the request's views for `expected_drrs` images of
/// their size.
py_projector make_projector(const py_volume& in, const py_request& q, std::size_t expected_drrs) {
    if (expected_drrs == 0) throw std::invalid_argument("expected_drrs must be at least 1");
    pipeline::check_tolerance(q.job, false);
    py_projector out;
    nb::gil_scoped_release unlocked;
    const converted c = convert(in, q.job, q.hu, q.mu_water);
    out.note = c.note;
    out.grid = c.voxels->grid;
    const std::vector<shell::drr_view> views = pipeline::checked_views(q.views, out.grid);
    const auto [w, h] = q.views.resolution();
    shell::backend_choice on = q.open();
    out.backend = pipeline::costs_of(on).backend;
    out.planned = std::make_shared<const pipeline::job>(
        *c.voxels, pipeline::view_sets(views), expected_drrs * std::size_t(w) * std::size_t(h),
        c.job, std::move(on));
    return out;
}

/// Projected masks of a label map, as shellrt drr --labels makes them: per view and label, each
/// ray's chord length through the label, exact; or, with a `density` volume on the same grid
/// (null: none), per-label DRRs, each ray's line integral through the label's voxels. Images
/// (views, labels, rows, cols).
nb::dict drr_labels(const py_volume& in, const py_request& q,
                    const std::vector<std::uint32_t>& asked, const py_volume* density) {
    pipeline::drr_result t;
    std::vector<std::uint32_t> chosen;
    std::string note;
    {
        nb::gil_scoped_release unlocked;
        chosen = shell::chosen_labels(in.voxels, asked);
        const shell::volume<float> channels = shell::label_channels(in.voxels, chosen);
        pipeline::request job = q.job;
        job.channels = std::uint32_t(chosen.size());
        pipeline::check_tolerance(job, false);
        pipeline::check_labels(job, false);
        const std::vector<shell::drr_view> views = pipeline::checked_views(q.views, channels.grid);
        note = "labels " + shell::listed_labels(chosen) + " as channels";
        if (density) {
            const converted c = convert(*density, q.job, q.hu, q.mu_water);
            t = pipeline::label_drrs(channels, job.channels, *c.voxels, views, job, c.job,
                                     q.open());
            note += ", each the line integral through its label's voxels" +
                    (c.note.empty() ? "" : "; " + c.note);
        } else {
            t = pipeline::drrs(channels, views, job, q.open());
        }
    }
    // Ray-major lengths (a pixel's channels together) to one image per label.
    const auto [w, h] = q.views.resolution();
    const std::size_t pixels = std::size_t(w) * std::size_t(h), c = chosen.size();
    std::vector<float> images(t.images.size() * c * pixels);
    for (std::size_t v = 0; v < t.images.size(); ++v)
        for (std::size_t k = 0; k < c; ++k)
            for (std::size_t i = 0; i < pixels; ++i)
                images[(v * c + k) * pixels + i] = t.images[v][i * c + k];
    const std::size_t views = t.images.size();
    t.images.clear();
    nb::dict d = drr_result(t, q, false, note);
    d["images"] = to_numpy(std::move(images), {views, c, std::size_t(h), std::size_t(w)});
    d["labels"] = chosen;
    return d;
}

/// DRRs of a volume: a projector planned on the request's views, traced once.
nb::dict drr_volume(const py_volume& in, const py_request& q, bool exponential) {
    pipeline::drr_result t;
    std::string note;
    {
        const py_projector p = make_projector(in, q, 1);
        nb::gil_scoped_release unlocked;
        note = p.note;
        t = pipeline::trace_views(*p.planned, pipeline::checked_views(q.views, p.grid));
    }
    return drr_result(t, q, exponential, note);
}

/// The DRRs of the request's views (its geometry only) through a projector; a call's build
/// time is none.
nb::dict projector_drr(const py_projector& in, const py_request& q, bool exponential) {
    pipeline::drr_result t;
    {
        nb::gil_scoped_release unlocked;
        t = pipeline::trace_views(*in.planned, pipeline::checked_views(q.views, in.grid));
    }
    t.chosen.plan_s = t.chosen.build_s = 0.0;
    return drr_result(t, q, exponential, in.note);
}

/// The job of a scene: its Shell, or the Kd-rope or the DDA over its regions.
pipeline::job scene_job(const py_scene& in, const pipeline::request& job, const py_request& q) {
    return pipeline::job(in.held, job, q.open());
}

/// DRRs of a saved or built scene, as shellrt drr does with a scene.
nb::dict drr_scene(const py_scene& in, const py_request& q, bool exponential) {
    pipeline::check_tolerance(q.job, true);
    pipeline::check_scene_conversion(q.hu);
    pipeline::drr_result t;
    {
        nb::gil_scoped_release unlocked;
        const shell::grid g = visit(in, [](const auto& s) { return s.parts.grid; });
        const std::vector<shell::drr_view> views = pipeline::checked_views(q.views, g);
        t = pipeline::trace_views(scene_job(in, q.job, q), views);
    }
    return drr_result(t, q, exponential, in.note);
}

/// Integrals (float32, one per ray) or region lists (columns ray, region, t_enter, t_exit,
/// value) of rays through a job.
nb::dict trace_through(const std::function<pipeline::job()>& make, std::span<const shell::ray> rays,
                       pipeline::query_kind query) {
    std::vector<float> integrals;
    std::vector<std::vector<shell::region_segment>> lists;
    {
        nb::gil_scoped_release unlocked;
        shell::require_valid(rays);
        const pipeline::job job = make();
        const pipeline::ray_set set = pipeline::ray_set::of_rays(rays);
        if (query == pipeline::query_kind::integrals)
            integrals = job.trace(set, "the rays").values;
        else
            lists = job.region_lists(set);
    }
    nb::dict d;
    if (query == pipeline::query_kind::integrals) {
        d["integrals"] = to_numpy(std::move(integrals), {rays.size()});
        return d;
    }
    std::size_t total = 0;
    for (const auto& l : lists) total += l.size();
    std::vector<std::int64_t> ray(total);
    std::vector<std::uint32_t> region(total);
    std::vector<double> enter(total), exit(total);
    std::vector<float> value(total);
    std::size_t k = 0;
    for (std::size_t i = 0; i < lists.size(); ++i)
        for (const shell::region_segment& seg : lists[i]) {
            ray[k] = std::int64_t(i);
            region[k] = seg.region;
            enter[k] = seg.t_enter;
            exit[k] = seg.t_exit;
            value[k] = density::decode(seg.attribute);
            ++k;
        }
    d["ray"] = to_numpy(std::move(ray), {total});
    d["region"] = to_numpy(std::move(region), {total});
    d["t_enter"] = to_numpy(std::move(enter), {total});
    d["t_exit"] = to_numpy(std::move(exit), {total});
    d["value"] = to_numpy(std::move(value), {total});
    return d;
}

/// The trace arguments every source takes: the query and the backend.
py_request trace_request(const std::string& query, const std::string& backend,
                         const std::string& device, pipeline::request& job) {
    py_request q;
    job.query = shell::parse<pipeline::query_kind>(query);
    q.backend = shell::parse<shell::backend_kind>(backend);
    q.device = device;
    return q;
}

nb::dict trace_scene(const py_scene& in, const ray_array& a, const std::string& query,
                     const std::string& structure, const std::string& backend,
                     const std::string& device) {
    pipeline::request job;
    const py_request q = trace_request(query, backend, device, job);
    job.structure = shell::parse<pipeline::structure_kind>(structure);
    pipeline::check_trace(job, true);
    const ray_input r = rays_of(a);
    return trace_through([&] { return scene_job(in, job, q); }, r.rays, job.query);
}

/// A volume's rays through the exact 3D-DDA: the reference every structure is checked against.
nb::dict trace_volume(const py_volume& in, const ray_array& a, const std::string& query,
                      const std::string& structure, const std::string& backend,
                      const std::string& device, const std::string& hu_conversion,
                      double mu_water) {
    pipeline::request job;
    const py_request q = trace_request(query, backend, device, job);
    const pipeline::structure_kind asked = shell::parse<pipeline::structure_kind>(structure);
    if (asked != pipeline::structure_kind::automatic && asked != pipeline::structure_kind::dda)
        throw std::invalid_argument("a Volume is traced exactly, through the 3D-DDA: build a "
                                    "Scene to trace its Shell");
    job.structure = pipeline::structure_kind::dda;
    const pipeline::hu_conversion how = shell::parse<pipeline::hu_conversion>(hu_conversion);
    const ray_input r = rays_of(a);
    return trace_through(
        [&] {
            const converted c = convert(in, job, how, mu_water);
            return pipeline::job(*c.voxels, {}, r.rays.size(), c.job, q.open());
        },
        r.rays, job.query);
}

py_scene build_scene(const py_volume& in, const std::string& partitioner,
                     const std::optional<double>& max_deviation,
                     const std::optional<double>& threshold, const std::string& layout,
                     const std::string& hu_conversion, double mu_water, std::uint64_t max_memory,
                     const std::string& device) {
    if (max_deviation && threshold)
        throw std::invalid_argument("--max-deviation and --threshold are two criteria: give one");
    pipeline::request q;
    q.partitioner = shell::parse<pipeline::partitioner_kind>(partitioner);
    q.bounded = !threshold;
    q.criterion = threshold ? *threshold : max_deviation.value_or(0.0);
    q.max_memory = max_memory;
    const pipeline::hu_conversion how = shell::parse<pipeline::hu_conversion>(hu_conversion);
    if (!(q.criterion >= 0.0) || !std::isfinite(q.criterion))
        throw std::invalid_argument("the partition's criterion must be finite and at least 0");
    py_scene out;
    nb::gil_scoped_release unlocked;
    std::optional<shell::opencl::device_info> fit;
    if (!device.empty()) fit = shell::opencl::select_device(device);
    const converted c = convert(in, q, how, mu_water);
    out.note = c.note;
    shell::with_layout(layout, [&](auto tag) {
        out.held = std::make_shared<const pipeline::any_scene>(
            pipeline::build_scene<typename decltype(tag)::type>(c.job, *c.voxels,
                                                                fit ? &*fit : nullptr));
    });
    return out;
}

py_scene load_scene(const std::string& path) {
    nb::gil_scoped_release unlocked;
    return py_scene{pipeline::load_scene(path), {}};
}

nb::ndarray<nb::numpy, std::uint8_t> render(const std::string& mesh, std::array<int, 2> size,
                                            int resolution, const std::optional<vec3>& eye,
                                            const std::optional<vec3>& look_at, const vec3& from,
                                            const vec3& up, double fov, const vec3& light,
                                            const std::string& structure,
                                            const std::string& backend, const std::string& device) {
    rt::render_request q;
    q.mesh = mesh;
    q.width = size[0];
    q.height = size[1];
    q.resolution = resolution;
    q.eye = eye;
    q.look_at = look_at;
    q.from = from;
    q.up = up;
    q.fov = fov;
    q.light = light;
    q.structure = shell::parse<pipeline::structure_kind>(structure);
    q.backend = shell::parse<shell::backend_kind>(backend);
    q.device = device;
    std::vector<std::uint8_t> pixels;
    {
        nb::gil_scoped_release unlocked;
        rt::render_summary summary;
        pixels = rt::render_image(q, summary);
    }
    return to_numpy(std::move(pixels), {std::size_t(q.height), std::size_t(q.width)});
}

} // namespace shellrt_py
