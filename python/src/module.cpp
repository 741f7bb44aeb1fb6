// shellrt._core: the C++ side of the Python package (python/shellrt). It drives the same headers
// as the CLI, and the CLI's own checks (tools/shellrt), so that a call and the matching shellrt
// command give the same images and the same one-line messages.
#include "drr_command.hpp"
#include "render_command.hpp"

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
#include <string>
#include <variant>
#include <vector>

namespace nb = nanobind;
using namespace nb::literals;

namespace {

namespace rt = shell::rt;
using shell::density;
using shell::vec3;

// (N, 8) float32 rows are the library's rays in memory: traced in place, not copied.
static_assert(sizeof(shell::ray) == 8 * sizeof(float));
static_assert(offsetof(shell::ray, direction) == 3 * sizeof(float));
static_assert(offsetof(shell::ray, t_min) == 6 * sizeof(float));
static_assert(offsetof(shell::ray, t_max) == 7 * sizeof(float));

/// A volume as the library holds it (x fastest) and what was known of its storage, which the
/// HU detection of `hu_conversion='auto'` reads.
struct py_volume {
    shell::volume<float> voxels;
    shell::io::volume_info info;
};

void set_range(py_volume& v) {
    const auto [lo, hi] = std::minmax_element(v.voxels.values.begin(), v.voxels.values.end());
    v.info.min = *lo;
    v.info.max = *hi;
}

template <class T>
void copy_strided(const nb::ndarray<nb::device::cpu>& a, std::vector<float>& out) {
    const T* data = static_cast<const T*>(a.data());
    std::size_t i = 0;
    for (std::size_t z = 0; z < a.shape(0); ++z)
        for (std::size_t y = 0; y < a.shape(1); ++y)
            for (std::size_t x = 0; x < a.shape(2); ++x)
                out[i++] =
                    float(data[std::int64_t(z) * a.stride(0) + std::int64_t(y) * a.stride(1) +
                               std::int64_t(x) * a.stride(2)]);
}

/// Takes an array of any shape, so that a wrong one is refused in one line of ours rather than
/// in nanobind's list of the signatures it tried.
py_volume volume_from_array(const nb::ndarray<nb::device::cpu>& a, const vec3& spacing,
                            const vec3& origin) {
    if (a.ndim() != 3) {
        std::string shape;
        for (std::size_t d = 0; d < a.ndim(); ++d)
            shape += (d ? ", " : "") + std::to_string(a.shape(d));
        throw std::invalid_argument("the volume array must be 3-D, indexed [z, y, x]; got " +
                                    std::to_string(a.ndim()) + "-D, shape (" + shape +
                                    (a.ndim() == 1 ? ",)" : ")"));
    }
    py_volume v;
    shell::grid g;
    // numpy's (z, y, x), as SimpleITK's GetArrayFromImage gives it; the grid is (x, y, z).
    for (int axis = 0; axis < 3; ++axis) {
        const std::size_t n = a.shape(2 - axis);
        if (n == 0 || n > std::size_t(std::numeric_limits<int>::max()))
            throw std::invalid_argument("the volume array must have at least one voxel on each "
                                        "axis");
        g.dims[axis] = int(n);
    }
    g.spacing = spacing;
    g.origin = origin;
    v.voxels = shell::volume<float>(g);
    v.info.format = "array";
    v.info.dims = g.dims;
    v.info.spacing = spacing;
    v.info.origin = origin;
    const nb::dlpack::dtype t = a.dtype();
    auto is = [&](auto sample) { return t == nb::dtype<decltype(sample)>(); };
    std::vector<float>& out = v.voxels.values;
    if (is(float{}))
        copy_strided<float>(a, out), v.info.voxel_type = "float";
    else if (is(double{}))
        copy_strided<double>(a, out), v.info.voxel_type = "float64";
    else if (is(std::int16_t{}))
        copy_strided<std::int16_t>(a, out), v.info.voxel_type = "int16";
    else if (is(std::uint16_t{}))
        copy_strided<std::uint16_t>(a, out), v.info.voxel_type = "uint16";
    else if (is(std::uint8_t{}))
        copy_strided<std::uint8_t>(a, out), v.info.voxel_type = "uint8";
    else if (is(std::int8_t{}))
        copy_strided<std::int8_t>(a, out), v.info.voxel_type = "int8";
    else if (is(std::int32_t{}))
        copy_strided<std::int32_t>(a, out), v.info.voxel_type = "int32";
    else if (is(std::uint32_t{}))
        copy_strided<std::uint32_t>(a, out), v.info.voxel_type = "uint32";
    else if (is(std::int64_t{}))
        copy_strided<std::int64_t>(a, out), v.info.voxel_type = "int64";
    else
        throw std::invalid_argument("the volume array must hold integers or floats (int8 to "
                                    "int64, uint8 to uint32, float32 or float64)");
    shell::require_finite(v.voxels);
    set_range(v);
    return v;
}

/// Whether `v` holds CT numbers, by the CLI's rule (rt::detail::holds_hounsfield_units); any
/// signed numpy type counts as signed there, since numpy makes int64 of a list of HU.
bool holds_hu(const py_volume& v) {
    shell::io::volume_info i = v.info;
    const bool is_signed = i.voxel_type.starts_with("int") || i.voxel_type.starts_with("float");
    i.voxel_type = is_signed ? "float" : "uint8";
    return rt::detail::holds_hounsfield_units(i);
}

/// A volume's values as a run integrates them (read_converted's rule and messages): converted
/// to attenuation, or the caller's own when no conversion applies.
struct converted {
    std::optional<shell::volume<float>> owned;
    const shell::volume<float>* voxels = nullptr;
    double criterion = 0.0;
    std::string note;
};

converted convert(const py_volume& in, const rt::scene_request& q) {
    if (q.hu_conversion != "auto" && q.hu_conversion != "none" && q.hu_conversion != "linear")
        throw std::invalid_argument("--hu-conversion must be auto, none or linear");
    if (!(q.mu_water > 0.0) || !std::isfinite(q.mu_water))
        throw std::invalid_argument("--mu-water must be a positive attenuation per mm");
    converted c;
    c.voxels = &in.voxels;
    c.criterion = q.criterion;
    const bool linear = q.hu_conversion == "linear" || (q.hu_conversion == "auto" && holds_hu(in));
    if (!linear) return c;
    c.owned = in.voxels;
    shell::to_attenuation(*c.owned, q.mu_water);
    c.voxels = &*c.owned;
    c.criterion = shell::attenuation_difference(q.criterion, q.mu_water);
    if (q.hu_conversion == "auto")
        c.note = "values in HU (" + in.info.voxel_type + ", minimum " +
                 std::to_string(int(in.info.min)) +
                 "): converted to attenuation, mu = mu_water (1 + HU/1000); "
                 "--hu-conversion none keeps them";
    return c;
}

template <shell::shell_layout L>
using scene_of = shell::io::saved_scene<density, L>;

/// A partitioned volume with its split tree and its Shell, in one of the four unit layouts.
struct py_scene {
    std::variant<scene_of<shell::paper_layout>, scene_of<shell::faces_layout>,
                 scene_of<shell::compressed_layout>, scene_of<shell::narrow_layout>>
        held;
    std::string note; ///< what was recognised in the volume it was built from
};

template <class F>
decltype(auto) visit(const py_scene& s, F&& f) {
    return std::visit(std::forward<F>(f), s.held);
}

/// Owns a buffer of T for a numpy array that refers to it.
template <class T>
nb::ndarray<nb::numpy, T> to_numpy(std::vector<T>&& values,
                                   std::initializer_list<std::size_t> shape) {
    auto* held = new std::vector<T>(std::move(values));
    nb::capsule owner(held, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
    return nb::ndarray<nb::numpy, T>(held->data(), shape, owner);
}

rt::drr_request drr_request_of(
    double sad, double sid, const vec3& normal, const vec3& vup,
    const std::array<int, 2>& resolution, const std::array<double, 2>& size,
    const std::optional<std::array<double, 2>>& center, const std::optional<vec3>& isocenter,
    int angles, double start_angle, const std::optional<double>& angle_step, double tolerance,
    const std::string& structure, const std::string& hu_conversion, double mu_water,
    const std::string& backend, const std::string& device, std::uint64_t max_memory,
    std::size_t samples_per_view, const std::string& tolerance_check, std::uint64_t seed) {
    rt::drr_request q;
    if (tolerance_check != "certified" && tolerance_check != "sampled")
        throw std::invalid_argument("tolerance_check must be 'certified' or 'sampled', not '" +
                                    tolerance_check + "'");
    q.check = tolerance_check == "sampled" ? shell::planner::tolerance_check::sampled
                                           : shell::planner::tolerance_check::certified;
    q.seed = seed;
    q.geometry.sad = sad;
    q.geometry.sid = sid;
    q.geometry.normal = normal;
    q.geometry.vup = vup;
    q.geometry.resolution = resolution;
    q.geometry.size_mm = size;
    if (center) q.geometry.center_px = *center;
    q.geometry.isocenter = isocenter;
    q.angles = angles;
    q.start_angle = start_angle;
    if (angle_step) q.angle_step = *angle_step;
    q.tolerance = tolerance;
    q.structure = structure;
    q.hu_conversion = hu_conversion;
    q.mu_water = mu_water;
    q.backend = backend;
    q.device = device;
    q.max_memory = max_memory;
    if (samples_per_view == 0) throw std::invalid_argument("samples_per_view must be at least 1");
    q.samples_per_view = samples_per_view;
    return q;
}

std::vector<shell::drr_view> checked_views(const rt::drr_request& q, const shell::grid& g) {
    std::vector<shell::drr_view> views = rt::views(q, g);
    for (const shell::drr_view& v : views) rt::detail::require_outside(g, v);
    return views;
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

nb::dict drr_result(std::vector<float>&& pixels, const rt::drr_request& q, std::size_t views,
                    const rt::accuracy_report& report, std::size_t regions, double build_s,
                    double trace_s, const std::string& note) {
    const auto [w, h] = q.geometry.resolution;
    nb::dict d;
    d["images"] = to_numpy(std::move(pixels), {views, std::size_t(h), std::size_t(w)});
    d["structure"] = report.structure;
    d["plan"] = report.plan;
    d["explain"] = report.explain;
    d["tolerance"] = report.tolerance;
    d["measured"] = report.measured;
    // Nothing measured (an exact structure): None, not the 0 of an error found to be none.
    if (report.measured) {
        d["error_worst"] = report.error.worst;
        d["error_mean"] = report.error.mean();
        d["body_rays"] = report.error.body_rays;
    } else {
        d["error_worst"] = nb::none();
        d["error_mean"] = nb::none();
        d["body_rays"] = nb::none();
    }
    d["tolerance_check"] = shell::planner::name(report.check);
    // A lossy partition's certified bound: every body pixel within the tolerance (certified
    // check), what retracing cost, and the largest bound a pixel kept; None where there is none.
    if (report.bounded) {
        const shell::planner::certification& c = report.certificate;
        d["certified_bound"] = c.worst_bound;
        d["retraced"] = c.retraced;
        d["retrace_candidates"] = c.candidates;
        d["retrace_s"] = c.retrace_s;
    } else {
        d["certified_bound"] = nb::none();
        d["retraced"] = nb::none();
        d["retrace_candidates"] = nb::none();
        d["retrace_s"] = nb::none();
    }
    d["regions"] = regions;
    d["build_s"] = build_s;
    d["trace_s"] = trace_s;
    d["note"] = note;
    return d;
}

/// What the planner is asked for a volume's DRRs.
shell::planner::request planner_request(const rt::drr_request& q) {
    shell::planner::request p = rt::detail::planner_request(q);
    p.structure = q.structure;
    return p;
}

/// What planned DRRs chose and measured; refuses images whose sampled body rays are beyond the
/// tolerance (0: none), as shellrt drr refuses a view.
rt::accuracy_report planned_report(const shell::planner::drr_result& r, double tolerance,
                                   const std::string& backend,
                                   const shell::planner::request& asked) {
    // A certified image holds on every body pixel; a sampled one is refused as shellrt drr
    // refuses a view.
    if (tolerance > 0.0 && !r.certified && r.error.worst > tolerance) {
        char text[200];
        std::snprintf(text, sizeof text,
                      "the views: sampled body rays up to %.3g%% off, beyond the tolerance %.3g%%",
                      100.0 * r.error.worst, 100.0 * tolerance);
        throw std::runtime_error(text);
    }
    rt::accuracy_report report;
    report.structure = r.chosen.structure;
    report.plan = r.chosen.why;
    report.explain = rt::detail::explained(r.chosen, backend);
    report.tolerance = tolerance;
    report.measured = r.chosen.structure != "dda";
    report.error = r.error;
    report.bounded = r.certified;
    report.check = asked.check;
    report.seed = asked.seed;
    report.certificate = r.certificate;
    return report;
}

/// The backend a volume's DRRs are traced on: the request's, each structure the planner builds
/// placed on it, with its cost model.
struct planned_backend {
    explicit planned_backend(const rt::drr_request& q)
        : chosen(shell::parse_backend(q.backend), q.device, nullptr,
                 shellrt::widest_packet_walks()),
          costs(rt::detail::costs_of(chosen)) {}

    /// shell::planner::projector's `place`.
    auto place() const {
        return [this](auto s) { return chosen.place(std::move(s)); };
    }

    shell::backend_choice chosen;
    shell::planner::cost_model costs;
};

/// DRRs of a volume: the planner's one call (shell::planner::drrs) on the request's backend.
nb::dict drr_volume(const py_volume& in, const rt::drr_request& q, bool exponential) {
    if (q.structure != "auto" && q.structure != "shell" && q.structure != "dda")
        throw std::invalid_argument("unknown structure " + q.structure + " (auto, shell or dda)");
    rt::detail::check_tolerance(q, false);
    std::vector<float> pixels;
    std::size_t count = 0;
    rt::accuracy_report report;
    shell::planner::drr_result r;
    std::string note;
    {
        nb::gil_scoped_release unlocked;
        const converted c = convert(in, q);
        note = c.note;
        const std::vector<shell::drr_view> views = checked_views(q, c.voxels->grid);
        count = views.size();
        const planned_backend on(q);
        r = shell::planner::drrs(*c.voxels, views, planner_request(q), on.costs, on.place());
        report = planned_report(r, q.tolerance, on.costs.backend, planner_request(q));
        pixels = stacked(r.images, exponential);
    }
    return drr_result(std::move(pixels), q, count, report, r.regions, r.build_s, r.trace_s, note);
}

/// A volume planned and built once for DRRs of many poses (shell::planner::projector).
struct py_projector {
    std::shared_ptr<const shell::planner::projector> planned;
    shell::grid grid;
    double tolerance = 0.0;
    shell::planner::request asked; ///< what it was planned for: its check and seed
    std::string backend;           ///< what it traces on, as its cost model names it
    std::string note;
};

/// The projector of a volume, planned on the request's views for `expected_drrs` images of
/// their size; checked as drr_volume checks a request.
py_projector make_projector(const py_volume& in, const rt::drr_request& q,
                            std::size_t expected_drrs) {
    if (q.structure != "auto" && q.structure != "shell" && q.structure != "dda")
        throw std::invalid_argument("unknown structure " + q.structure + " (auto, shell or dda)");
    if (expected_drrs == 0) throw std::invalid_argument("expected_drrs must be at least 1");
    rt::detail::check_tolerance(q, false);
    py_projector out;
    out.tolerance = q.tolerance;
    out.asked = planner_request(q);
    nb::gil_scoped_release unlocked;
    const converted c = convert(in, q);
    out.note = c.note;
    out.grid = c.voxels->grid;
    const std::vector<shell::drr_view> views = checked_views(q, out.grid);
    const auto [w, h] = q.geometry.resolution;
    const planned_backend on(q);
    out.backend = on.costs.backend;
    out.planned = std::make_shared<const shell::planner::projector>(
        *c.voxels, views, planner_request(q), expected_drrs * std::size_t(w) * std::size_t(h),
        on.costs, on.place());
    return out;
}

/// The DRRs of the request's views (its geometry only) through a projector, refused beyond
/// its tolerance as shellrt drr refuses a view.
nb::dict projector_drr(const py_projector& in, const rt::drr_request& q, bool exponential) {
    std::vector<float> pixels;
    std::size_t count = 0;
    rt::accuracy_report report;
    shell::planner::drr_result r;
    {
        nb::gil_scoped_release unlocked;
        const std::vector<shell::drr_view> views = checked_views(q, in.grid);
        count = views.size();
        r = in.planned->drrs(views);
        report = planned_report(r, in.tolerance, in.backend, in.asked);
        pixels = stacked(r.images, exponential);
    }
    return drr_result(std::move(pixels), q, count, report, r.regions, 0.0, r.trace_s, in.note);
}

/// The path integrals of `rays` through `s` on the request's backend (the whole pool of devices
/// `device` names, as shellrt drr spreads a view).
/// The structure, lent to a backend for one call: the placed backend lives only inside the call
/// that places it, so it need not own what it traces (a copy would double a scene's memory).
template <class Structure>
std::shared_ptr<const Structure> borrowed(const Structure& s) {
    return std::shared_ptr<const Structure>(std::shared_ptr<const Structure>(), &s);
}

template <class Structure>
std::vector<std::vector<float>> trace_views(const Structure& s,
                                            const std::vector<shell::drr_view>& views,
                                            const std::string& backend, const std::string& device) {
    const shell::backend_choice chosen(shell::parse_backend(backend), device, nullptr,
                                       shellrt::widest_packet_walks());
    auto on = chosen.place(borrowed(s));
    std::vector<std::vector<float>> images;
    for (const shell::drr_view& v : views) images.push_back(on.path_integrals(shell::drr_rays(v)));
    return images;
}

/// DRRs of a saved or built scene through its Shell (or the Kd-rope over its tree, or the DDA
/// over its region values), as shellrt drr does with a scene.
nb::dict drr_scene(const py_scene& in, const rt::drr_request& q, bool exponential) {
    if (q.structure != "auto" && q.structure != "shell" && q.structure != "kdrope" &&
        q.structure != "dda")
        throw std::invalid_argument("unknown structure " + q.structure +
                                    " (auto, shell, kdrope or dda)");
    shell::parse_backend(q.backend);
    rt::detail::check_tolerance(q, true);
    if (q.hu_conversion == "linear")
        throw std::invalid_argument("a scene's values were converted when it was built: drop "
                                    "--hu-conversion with a scene");
    std::vector<float> pixels;
    std::size_t count = 0, regions = 0;
    rt::accuracy_report report;
    report.structure = q.structure == "auto" ? "shell" : q.structure;
    report.plan = q.structure == "auto" ? "the scene's Shell" : "asked for";
    double build_s = 0.0, trace_s = 0.0;
    {
        nb::gil_scoped_release unlocked;
        visit(in, [&](const auto& s) {
            const std::vector<shell::drr_view> views = checked_views(q, s.parts.grid);
            count = views.size();
            regions = s.parts.regions();
            std::vector<std::vector<float>> images;
            auto start = rt::detail::clock::now();
            if (report.structure == "shell") {
                images = trace_views(s.shell, views, q.backend, q.device);
            } else if (report.structure == "kdrope") {
                const auto kd = shell::build_kdrope(s.parts, s.tree);
                build_s = rt::detail::seconds_since(start);
                start = rt::detail::clock::now();
                images = trace_views(kd, views, q.backend, q.device);
            } else {
                shell::volume<float> v(s.parts.grid);
                for (std::size_t id = 0; id < s.parts.boxes.size(); ++id)
                    shell::for_each_voxel(s.parts.boxes[id], [&](const shell::index3& p) {
                        v.at(p) = s.parts.values[id];
                    });
                const auto dda = shell::build_dda(v);
                regions = v.grid.voxel_count();
                build_s = rt::detail::seconds_since(start);
                start = rt::detail::clock::now();
                images = trace_views(dda, views, q.backend, q.device);
            }
            trace_s = rt::detail::seconds_since(start);
            pixels = stacked(images, exponential);
        });
    }
    return drr_result(std::move(pixels), q, count, report, regions, build_s, trace_s, in.note);
}

/// The caller's rays: an (N, 8) float32 C-contiguous array is used in place; (N, 6) gets
/// t in [0, inf) as a ray file's six columns do.
struct ray_input {
    std::vector<shell::ray> owned;
    std::span<const shell::ray> rays;
};

using ray_array = nb::ndarray<const float, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

ray_input rays_of(const ray_array& a) {
    ray_input in;
    const std::size_t n = a.shape(0);
    if (a.shape(1) == 8) {
        in.rays = {reinterpret_cast<const shell::ray*>(a.data()), n};
        return in;
    }
    if (a.shape(1) != 6)
        throw std::invalid_argument("rays must be an (N, 6) array of ox,oy,oz,dx,dy,dz or an "
                                    "(N, 8) array with t_min,t_max; got " +
                                    std::to_string(a.shape(1)) + " columns");
    in.owned.resize(n);
    const float* p = a.data();
    for (std::size_t i = 0; i < n; ++i, p += 6) {
        std::copy(p, p + 3, in.owned[i].origin.begin());
        std::copy(p + 3, p + 6, in.owned[i].direction.begin());
    }
    in.rays = in.owned;
    return in;
}

/// Integrals (float32, one per ray) or region lists (columns ray, region, t_enter, t_exit,
/// value) of rays through one structure on a backend.
template <class Structure>
nb::dict trace_through(const Structure& s, std::span<const shell::ray> rays,
                       const std::string& query, const std::string& backend,
                       const std::string& device) {
    std::vector<float> integrals;
    std::vector<std::vector<shell::region_segment>> lists;
    {
        nb::gil_scoped_release unlocked;
        shell::require_valid(rays);
        const shell::backend_choice chosen(shell::parse_backend(backend), device, nullptr,
                                           shellrt::widest_packet_walks());
        auto on = chosen.place(borrowed(s));
        if (query == "integrals")
            integrals = on.path_integrals(rays);
        else
            lists = on.region_lists(rays);
    }
    nb::dict d;
    if (query == "integrals") {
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

void check_trace(const std::string& query, const std::string& backend) {
    if (query != "integrals" && query != "regions")
        throw std::invalid_argument("--query must be integrals or regions");
    shell::parse_backend(backend);
}

nb::dict trace_scene(const py_scene& in, const ray_array& a, const std::string& query,
                     const std::string& structure, const std::string& backend,
                     const std::string& device) {
    check_trace(query, backend);
    if (structure == "dda")
        throw std::invalid_argument("a saved scene holds no voxels for the DDA: give the CT");
    if (structure != "auto" && structure != "shell")
        throw std::invalid_argument("unknown structure " + structure + " (auto, shell or dda)");
    const ray_input r = rays_of(a);
    return visit(
        in, [&](const auto& s) { return trace_through(s.shell, r.rays, query, backend, device); });
}

/// A volume's rays through the exact 3D-DDA: the reference every structure is checked against.
nb::dict trace_volume(const py_volume& in, const ray_array& a, const std::string& query,
                      const std::string& structure, const std::string& backend,
                      const std::string& device, const std::string& hu_conversion,
                      double mu_water) {
    check_trace(query, backend);
    if (structure != "auto" && structure != "dda")
        throw std::invalid_argument("a Volume is traced exactly, through the 3D-DDA: build a "
                                    "Scene to trace its Shell");
    rt::scene_request q;
    q.hu_conversion = hu_conversion;
    q.mu_water = mu_water;
    const ray_input r = rays_of(a);
    std::optional<shell::dda_structure<density>> dda;
    {
        nb::gil_scoped_release unlocked;
        dda.emplace(shell::build_dda(*convert(in, q).voxels));
    }
    return trace_through(*dda, r.rays, query, backend, device);
}

py_scene build_scene(const py_volume& in, const std::string& partitioner,
                     const std::optional<double>& max_deviation,
                     const std::optional<double>& threshold, const std::string& layout,
                     const std::string& hu_conversion, double mu_water, std::uint64_t max_memory,
                     const std::string& device) {
    if (max_deviation && threshold)
        throw std::invalid_argument("--max-deviation and --threshold are two criteria: give one");
    rt::scene_request q;
    q.partitioner = partitioner;
    q.bounded = !threshold;
    q.criterion = threshold ? *threshold : max_deviation.value_or(0.0);
    q.criterion_given = true;
    q.layout = layout;
    q.hu_conversion = hu_conversion;
    q.mu_water = mu_water;
    q.max_memory = max_memory;
    q.device = device;
    if (!(q.criterion >= 0.0) || !std::isfinite(q.criterion))
        throw std::invalid_argument("the partition's criterion must be finite and at least 0");
    const std::string chosen = rt::detail::layout_for(q, false);
    py_scene out;
    nb::gil_scoped_release unlocked;
    std::optional<shell::opencl::device_info> fit;
    if (!q.device.empty()) fit = shell::opencl::select_device(q.device);
    const converted c = convert(in, q);
    out.note = c.note;
    rt::detail::with_layout(chosen, [&](auto tag) {
        using L = typename decltype(tag)::type;
        out.held = rt::detail::build_scene<L>(q, *c.voxels, c.criterion, {}, fit ? &*fit : nullptr);
    });
    return out;
}

py_scene load_scene(const std::string& path) {
    nb::gil_scoped_release unlocked;
    rt::detail::require_input(path);
    py_scene out;
    rt::detail::with_layout(shell::io::layout_name(shell::io::scene_layout(path)), [&](auto tag) {
        out.held = shell::io::load_scene<density, typename decltype(tag)::type>(path);
    });
    return out;
}

py_volume read_volume(const std::string& path) {
    nb::gil_scoped_release unlocked;
    rt::detail::require_input(path);
    shell::io::loaded_volume in = shell::io::read_volume(path);
    return py_volume{std::move(in.voxels), std::move(in.info)};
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
    q.structure = structure;
    q.backend = backend;
    q.device = device;
    if (q.structure != "shell" && q.structure != "kdrope")
        throw std::invalid_argument("unknown structure " + q.structure + " (shell or kdrope)");
    shell::parse_backend(q.backend);
    if (q.width < 1 || q.height < 1 || q.resolution < 1)
        throw std::invalid_argument("the image size and the resolution must be at least 1");
    std::vector<std::uint8_t> pixels;
    {
        nb::gil_scoped_release unlocked;
        shell::detail::unit(q.light); // a zero light is refused before any work
        const shell::triangle_mesh m = shell::io::read_mesh(q.mesh);
        const auto bounds = shell::mesh_bounds(m);
        shell::camera cam = shell::framing(bounds, q.from, q.up, q.width, q.height, q.fov);
        if (q.look_at) cam.look_at = *q.look_at;
        if (q.eye) cam.eye = *q.eye;
        const std::vector<shell::ray> primary = shell::primary_rays(cam);
        const shell::partitioners::voxelized_mesh vm =
            shell::partitioners::voxelize_mesh(m, q.resolution);
        const double diagonal = std::hypot(bounds[1][0] - bounds[0][0], bounds[1][1] - bounds[0][1],
                                           bounds[1][2] - bounds[0][2]);
        const double offset = 1e-4 * diagonal; // shadow rays start this far off their surface
        std::vector<shell::hit> hits, shadow_hits;
        std::vector<shell::ray> shadow;
        rt::render_summary summary;
        if (q.structure == "shell")
            rt::detail::trace_render(q, shell::build_shell(vm.parts), vm.scene, primary, hits,
                                     shadow, shadow_hits, offset, summary);
        else
            rt::detail::trace_render(q, shell::build_kdrope(vm.parts, vm.tree), vm.scene, primary,
                                     hits, shadow, shadow_hits, offset, summary);
        pixels = shell::shade(vm.scene, primary, hits, shadow_hits, q.light);
    }
    return to_numpy(std::move(pixels), {std::size_t(q.height), std::size_t(q.width)});
}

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
                    shell::io::save_scene(path, held.parts, held.tree, held.shell, overwrite);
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
          "file.");
    m.def(
        "phantom",
        [](const shell::index3& dims, const vec3& spacing, double noise_hu) {
            py_volume v{shell::thorax_phantom({dims[2], dims[1], dims[0]}, spacing, noise_hu), {}};
            v.info.format = "phantom";
            v.info.voxel_type = "int16";
            v.info.dims = v.voxels.grid.dims;
            v.info.spacing = v.voxels.grid.spacing;
            v.info.origin = v.voxels.grid.origin;
            set_range(v);
            return v;
        },
        "shape"_a = shell::index3{64, 96, 96}, "spacing"_a = vec3{1.953, 1.953, 2.5},
        "noise_hu"_a = 20.0,
        "The embedded thorax phantom in HU (integers, as an int16 CT), shape (z, y, x), "
        "spacing (x, y, z) mm, centred on the world origin.");

    nb::class_<rt::drr_request>(m, "_DrrRequest");
    m.def("_drr_request", &drr_request_of, "sad"_a, "sid"_a, "normal"_a, "vup"_a, "resolution"_a,
          "size"_a, "center"_a.none(), "isocenter"_a.none(), "angles"_a, "start_angle"_a,
          "angle_step"_a.none(), "tolerance"_a, "structure"_a, "hu_conversion"_a, "mu_water"_a,
          "backend"_a, "device"_a, "max_memory"_a, "samples_per_view"_a, "tolerance_check"_a,
          "seed"_a);
    m.def("_drr_volume", &drr_volume, "volume"_a, "request"_a, "exponential"_a);
    m.def("_drr_scene", &drr_scene, "scene"_a, "request"_a, "exponential"_a);
    nb::class_<py_projector>(m, "_Projector")
        .def_prop_ro("structure",
                     [](const py_projector& p) { return p.planned->chosen().structure; })
        .def_prop_ro("plan", [](const py_projector& p) { return p.planned->chosen().why; })
        .def_prop_ro("explain",
                     [](const py_projector& p) {
                         return rt::detail::explained(p.planned->chosen(), p.backend);
                     })
        .def_prop_ro("backend", [](const py_projector& p) { return p.backend; })
        .def_prop_ro("regions", [](const py_projector& p) { return p.planned->regions(); })
        .def_prop_ro("bytes", [](const py_projector& p) { return p.planned->bytes(); })
        .def_prop_ro("build_s", [](const py_projector& p) { return p.planned->build_seconds(); })
        .def_prop_ro("tolerance", [](const py_projector& p) { return p.tolerance; })
        .def_prop_ro("note", [](const py_projector& p) { return p.note; });
    m.def("_projector", &make_projector, "volume"_a, "request"_a, "expected_drrs"_a);
    m.def("_projector_drr", &projector_drr, "projector"_a, "request"_a, "exponential"_a);
    m.def("_trace_volume", &trace_volume, "volume"_a, "rays"_a, "query"_a, "structure"_a,
          "backend"_a, "device"_a, "hu_conversion"_a, "mu_water"_a);
    m.def("_trace_scene", &trace_scene, "scene"_a, "rays"_a, "query"_a, "structure"_a, "backend"_a,
          "device"_a);
    m.def("_render", &render, "mesh"_a, "size"_a, "resolution"_a, "eye"_a.none(),
          "look_at"_a.none(), "view_from"_a, "up"_a, "fov"_a, "light"_a, "structure"_a, "backend"_a,
          "device"_a);
    m.def("devices", &devices,
          "The OpenCL devices, in the order a numeric device request indexes them (empty "
          "without an OpenCL platform).");
}
