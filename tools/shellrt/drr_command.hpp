/// `shellrt build` and `shellrt drr`: a saved scene of a CT, and DRRs of a CT or a scene with
/// plastimatch's geometry (docs/design.md §9) through the pipeline (shell/pipeline/job.hpp).
/// What is here is the front end's own: reading the input, refusing a request before any work,
/// writing the images. Kept apart from main.cpp so that the tests run the commands themselves.
#pragma once

#include "shell/backends/choice.hpp"
#include "shell/drr.hpp"
#include "shell/io/camera_file.hpp"
#include "shell/io/image_output.hpp"
#include "shell/io/scene_file.hpp"
#include "shell/io/volume.hpp"
#include "shell/pipeline/job.hpp"
#include "shell/pipeline/label_drrs.hpp"
#include "shell/pipeline/simd_dispatch.hpp"
#include "shell/pipeline/values.hpp"
#include "shell/pipeline/views.hpp"
#include "shell/shell.hpp"

#include "request_size.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <variant>
#include <vector>

namespace shell::rt {

using pipeline::progress_report;
using pipeline::structure_kind;

/// What makes a scene: the volume, its value conversion, and the pipeline's request (its
/// criterion in the input's units: HU for a CT).
struct scene_request : pipeline::request {
    std::string volume; ///< a volume, or (drr, trace) a saved scene
    pipeline::hu_conversion hu_conversion = pipeline::hu_conversion::automatic;
    double mu_water = shell::mu_water; ///< per mm, for linear
    std::string device;                ///< OpenCL device request (build: the device to fit)
    /// The backend: simd by default (its exact DDA ~8x the scalar one's, docs/benchmarks.md);
    /// the scalar backend stays the double-precision reference.
    backend_kind backend = backend_kind::simd;
    /// A label map: alone (`volume` empty), each ray's chord length through each label
    /// (projected masks) instead of line integrals; with a volume, per-label DRRs: each ray's
    /// line integral through each label's voxels.
    std::string labels;
    std::vector<std::uint32_t> label_values; ///< the labels, one channel each; empty: all present
};

struct drr_request : scene_request, pipeline::view_request {
    std::string prefix = "out";
    pipeline::image_format format = pipeline::image_format::mha;
    bool force = false;
    bool exponential = false;     ///< write exp(-integral)
    double intensity_scale = 1.0; ///< the integrals times this, before exp (plastimatch's -s)
    /// raw, mha: each image's values mapped linearly from their own range onto this one
    /// (plastimatch's --autoscale), after the scale and exp.
    std::optional<std::array<double, 2>> autoscale;
    /// PNG: the integrals spread over the grey levels (with -e too); unset: the 1st to 99th
    /// percentile of the view's body pixels.
    std::optional<std::array<double, 2>> window;
    /// Beside each image, its camera as plastimatch's projection-matrix text file, PREFIX0000.txt.
    bool projection_matrices = false;
    bool geometry_only = false; ///< the camera files alone, nothing traced (plastimatch's -G)
};

/// What a run chose, built and measured (the pipeline's report), and what it read.
struct run_summary : pipeline::report {
    std::string note;                  ///< what was recognised in the input (HU converted)
    std::vector<std::uint32_t> labels; ///< the channels' labels, for a label map
    double read_s = 0.0;               ///< reading the volume or the scene, converting its values
    std::string device;                ///< what a float backend runs on
};

struct drr_summary : run_summary {
    std::vector<std::string> files;        ///< the images (none with geometry_only)
    std::vector<std::string> camera_files; ///< the projection-matrix files, if asked for
};

namespace detail {

using pipeline::seconds_since;
using clock = pipeline::clock;

/// Whether `path` is a saved scene (by its first bytes).
inline bool is_scene(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    char magic[8] = {};
    return in.read(magic, 8) && std::memcmp(magic, io::scene_magic, 8) == 0;
}

/// Refuses a missing input before anything else is looked at.
inline void require_input(const std::string& path) {
    io::require_exists(path);
}

/// A request's volume with its values converted, and the pipeline's request in their units.
struct converted_volume {
    io::loaded_volume in;
    pipeline::request job;
    std::string note; ///< what --hu-conversion auto recognised, if it converted
};

inline converted_volume read_converted(const scene_request& q) {
    io::loaded_volume in = io::read_volume(q.volume);
    pipeline::conversion how = pipeline::conversion_of(
        {in.info.voxel_type, in.info.min, in.info.max}, q.hu_conversion, q.mu_water, q);
    if (how.linear) to_attenuation(in.voxels, q.mu_water);
    return {std::move(in), std::move(how.job), std::move(how.note)};
}

/// The bytes of a volume's voxels at their stored width.
inline std::size_t stored_bytes(const io::loaded_volume& v) {
    const std::string& type = v.info.voxel_type;
    const std::size_t width = type == "uint8" || type == "int8"                        ? 1
                              : type == "float" || type == "int32" || type == "uint32" ? 4
                              : type == "float64"                                      ? 8
                                                                                       : 2;
    return v.voxels.grid.voxel_count() * width;
}

/// A label map's channel volume for the request's labels (all present, ascending, by default);
/// refuses a label the map does not hold, naming those it does.
struct label_input {
    volume<float> channels;
    std::vector<std::uint32_t> labels;
    std::size_t stored_bytes = 0; ///< the map's voxels at their stored width
};

/// "3 label channels (0, 85, 127)"
inline std::string channels_note(std::span<const std::uint32_t> labels) {
    return std::to_string(labels.size()) + " label channel" + (labels.size() == 1 ? "" : "s") +
           " (" + listed_labels(labels) + ")";
}

inline label_input read_labels(const scene_request& q) {
    const io::loaded_volume in = io::read_volume(q.labels);
    if (in.info.voxel_type == "float")
        throw std::invalid_argument(q.labels + ": a label map holds integers; this one holds "
                                               "floats");
    std::vector<std::uint32_t> chosen = chosen_labels(in.voxels, q.label_values);
    return {label_channels(in.voxels, chosen), std::move(chosen), stored_bytes(in)};
}

/// The grid of a request's input (a volume, a label map or a saved scene), for work that needs
/// the geometry alone.
inline grid input_grid(const scene_request& q, bool scene_input) {
    const auto grid_of = [](const auto& s) { return s.parts.grid; };
    if (scene_input && io::holds_labels(q.volume))
        return std::visit(grid_of, *pipeline::load_label_scene(q.volume));
    if (scene_input) return std::visit(grid_of, *pipeline::load_scene(q.volume));
    return io::read_volume(q.labels.empty() ? q.volume : q.labels).voxels.grid;
}

/// Refuses an explicit --layout that a scene's own does not match.
template <class AnyScene>
void require_scene_layout(const scene_request& q, const AnyScene& scene) {
    const std::string held = std::visit(
        [](const auto& s) {
            return std::string(std::decay_t<decltype(s.shell)>::layout_type::name);
        },
        scene);
    if (!q.layout.empty() && q.layout != held)
        throw std::invalid_argument("the scene holds the " + held +
                                    " layout; rebuild it with --layout " + q.layout);
}

/// The backend a request names, opened (its OpenCL devices), the simd backend on the widest
/// instruction set this CPU has.
inline backend_choice open_backend(const scene_request& q) {
    return backend_choice(q.backend, q.device, nullptr, pipeline::widest_packet_walks());
}

/// The pipeline's job on a request's input: a saved scene, or a volume read and converted and
/// planned on `sets` (`sets_of` makes them once the volume's grid is known) for `rays` rays.
template <class SetsOf>
pipeline::job input_job(const scene_request& q, bool scene_input, run_summary& summary,
                        SetsOf&& sets_of, const progress_report& progress) {
    if (scene_input) pipeline::check_scene_conversion(q.hu_conversion);
    const auto start = clock::now();
    pipeline::report_phase(progress, "reading " + (q.labels.empty() ? q.volume : q.labels));
    backend_choice on = open_backend(q);
    // A float backend names what it runs on (the devices, the simd backend's instruction set).
    if (on.kind() != backend_kind::scalar) summary.device = on.description();
    if (!q.labels.empty()) {
        label_input in = read_labels(q);
        summary.labels = in.labels;
        summary.note = channels_note(in.labels) + ", chord lengths in mm";
        pipeline::request job = q;
        job.channels = std::uint32_t(in.labels.size());
        const auto [sets, rays] = sets_of(in.channels.grid);
        summary.read_s = seconds_since(start);
        return pipeline::job(in.channels, sets, rays, job, std::move(on), progress);
    }
    if (scene_input && io::holds_labels(q.volume)) {
        std::shared_ptr<const pipeline::any_label_scene> scene =
            pipeline::load_label_scene(q.volume);
        require_scene_layout(q, *scene);
        const grid g = std::visit(
            [&](const auto& s) {
                summary.labels = s.labels;
                return s.parts.grid;
            },
            *scene);
        summary.note = channels_note(summary.labels) + ", chord lengths in mm";
        sets_of(g);
        summary.read_s = seconds_since(start);
        return pipeline::job(std::move(scene), q, std::move(on), progress);
    }
    if (scene_input) {
        std::shared_ptr<const pipeline::any_scene> scene = pipeline::load_scene(q.volume);
        require_scene_layout(q, *scene);
        const grid g = std::visit([](const auto& s) { return s.parts.grid; }, *scene);
        sets_of(g);
        summary.read_s = seconds_since(start);
        return pipeline::job(std::move(scene), q, std::move(on), progress);
    }
    converted_volume c = read_converted(q);
    summary.note = c.note;
    const auto [sets, rays] = sets_of(c.in.voxels.grid);
    summary.read_s = seconds_since(start);
    return pipeline::job(c.in.voxels, sets, rays, c.job, std::move(on), progress);
}

/// Per-label DRRs: the label map and the volume (read and converted) on one grid, each planned on
/// `sets` (made once the grid is known) for `rays` rays.
template <class SetsOf>
pipeline::label_drr_job label_drr_job(const scene_request& q, run_summary& summary,
                                      SetsOf&& sets_of, const progress_report& progress) {
    const auto start = clock::now();
    pipeline::report_phase(progress, "reading " + q.labels + " and " + q.volume);
    backend_choice on = open_backend(q);
    if (on.kind() != backend_kind::scalar) summary.device = on.description();
    const label_input in = read_labels(q);
    const converted_volume c = read_converted(q);
    summary.labels = in.labels;
    const auto [sets, rays] = sets_of(in.channels.grid);
    summary.read_s = seconds_since(start);
    pipeline::label_drr_job job(in.channels, std::uint32_t(in.labels.size()), c.in.voxels, sets,
                                rays, q, c.job, on, progress);
    summary.note = channels_note(in.labels) +
                   ", each the line integral through its label's voxels; " + job.labels_walk() +
                   (c.note.empty() ? "" : "; " + c.note);
    return job;
}

} // namespace detail

struct build_summary {
    std::vector<std::uint32_t> labels; ///< a label scene's channels
    std::string layout;
    std::string note; ///< what was recognised in the input (HU converted)
    std::size_t regions = 0;
    double voxels_per_region = 0.0;
    std::size_t structure_bytes = 0;
    std::size_t volume_bytes = 0; ///< the input's voxels at their stored width
    /// The scene file's: the Shell, and the partition's boxes, values and split tree beside it.
    std::uintmax_t file_bytes = 0;
    double max_deviation = 0.0; ///< the largest |voxel - region value|, in the traced values' units
    double build_s = 0.0;
};

namespace detail {

/// `shellrt build --labels`: the label map's lossless partition (BSP unless --partitioner names
/// another) and Shell, saved with the label of each channel.
inline build_summary run_label_build(const scene_request& q, const std::string& output, bool force,
                                     const progress_report& progress) {
    require_input(q.labels);
    pipeline::request asked = q;
    asked.channels = 1;
    pipeline::check_labels(asked, is_scene(q.labels));
    io::check_writable(output, force);
    const std::string layout = q.layout.empty() ? std::string(paper_layout::name) : q.layout;
    std::optional<opencl::device_info> device;
    if (!q.device.empty()) device = opencl::select_device(q.device);
    const auto start = clock::now();
    pipeline::report_phase(progress, "reading " + q.labels);
    label_input in = read_labels(q);
    build_summary out;
    out.layout = layout;
    out.labels = in.labels;
    out.note = channels_note(in.labels);
    with_layout(layout, [&](auto tag) {
        using L = typename decltype(tag)::type;
        const io::saved_scene<label, L> s = pipeline::build_label_scene<L>(
            q, in.channels, in.labels, device ? &*device : nullptr, progress);
        pipeline::report_phase(progress, "writing " + output);
        io::save_scene(output, s.parts, s.tree, s.shell, force, {}, s.labels);
        out.regions = s.parts.regions();
        out.voxels_per_region = s.parts.mean_voxels_per_region();
        out.structure_bytes = s.shell.bytes();
    });
    out.volume_bytes = in.stored_bytes;
    out.file_bytes = std::filesystem::file_size(output);
    out.build_s = seconds_since(start);
    return out;
}

} // namespace detail

/// `shellrt build`: partitions the volume, plans its Shell (refused beyond --max-memory or the
/// chosen device), builds it and saves the scene to `output`.
inline build_summary run_build(const scene_request& q, const std::string& output, bool force,
                               const progress_report& progress = {}) {
    if (q.volume.empty() == q.labels.empty())
        throw std::invalid_argument("build needs one input: VOLUME, or --labels LABELS");
    if (q.labels.empty() && !q.label_values.empty())
        throw std::invalid_argument("--label-values chooses labels of --labels LABELS");
    if (!q.labels.empty()) return detail::run_label_build(q, output, force, progress);
    detail::require_input(q.volume);
    io::check_writable(output, force);
    const std::string layout = q.layout.empty() ? std::string(paper_layout::name) : q.layout;
    std::optional<opencl::device_info> device;
    if (!q.device.empty()) device = opencl::select_device(q.device);
    const auto start = detail::clock::now();
    pipeline::report_phase(progress, "reading " + q.volume);
    const detail::converted_volume c = detail::read_converted(q);
    const volume<float>& v = c.in.voxels;
    build_summary out;
    out.note = c.note;
    out.layout = layout;
    with_layout(layout, [&](auto tag) {
        using L = typename decltype(tag)::type;
        const io::saved_scene<density, L> s =
            pipeline::build_scene<L>(c.job, v, device ? &*device : nullptr, progress);
        pipeline::report_phase(progress, "writing " + output);
        io::save_scene(output, s.parts, s.tree, s.shell, force, s.deviations);
        out.regions = s.parts.regions();
        out.voxels_per_region = s.parts.mean_voxels_per_region();
        out.structure_bytes = s.shell.bytes();
        out.max_deviation = pipeline::max_deviation(s);
    });
    out.volume_bytes = detail::stored_bytes(c.in);
    out.file_bytes = std::filesystem::file_size(output);
    out.build_s = detail::seconds_since(start);
    return out;
}

/// What `shellrt info` says of a saved scene.
struct scene_info {
    shell::grid grid;
    std::string layout;
    std::size_t regions = 0;
    double voxels_per_region = 0.0;
    std::size_t structure_bytes = 0;
    std::uintmax_t file_bytes = 0; ///< the Shell, and the partition and tree beside it
    float min = 0.0f, max = 0.0f;  ///< of the region values
    /// The largest |voxel - region value| of the volume it was built from; NaN: not recorded.
    double max_deviation = 0.0;
    bool holds_labels = false;
    std::vector<std::uint32_t> labels; ///< a label scene's channels
};

inline scene_info read_scene_info(const std::string& path) {
    scene_info out;
    const auto common = [&](const auto& s) {
        out.layout = std::decay_t<decltype(s.shell)>::layout_type::name;
        out.grid = s.parts.grid;
        out.regions = s.parts.regions();
        out.voxels_per_region = s.parts.mean_voxels_per_region();
        out.structure_bytes = s.shell.bytes();
    };
    if (io::holds_labels(path)) {
        out.holds_labels = true;
        std::visit(
            [&](const auto& s) {
                common(s);
                out.labels = s.labels;
            },
            *pipeline::load_label_scene(path));
    } else {
        std::visit(
            [&](const auto& s) {
                common(s);
                const auto [lo, hi] =
                    std::minmax_element(s.parts.values.begin(), s.parts.values.end());
                out.min = *lo;
                out.max = *hi;
                out.max_deviation = pipeline::max_deviation(s);
            },
            *pipeline::load_scene(path));
    }
    out.file_bytes = std::filesystem::file_size(path);
    return out;
}

/// PREFIX0000: a view's outputs' common stem.
inline std::string view_stem(const drr_request& q, std::size_t view) {
    char index[24];
    std::snprintf(index, sizeof index, "%04zu", view);
    return q.prefix + index;
}

/// PREFIX0000.EXT; with labels, one file per view and label: PREFIX0000-label85.EXT.
inline std::string output_name(const drr_request& q, std::size_t view,
                               std::optional<std::uint32_t> label = {}) {
    const std::string channel = label ? "-label" + std::to_string(*label) : "";
    return view_stem(q, view) + channel + "." + name(q.format);
}

/// PREFIX0000.txt: a view's projection-matrix file, named as plastimatch names it.
inline std::string camera_name(const drr_request& q, std::size_t view) {
    return view_stem(q, view) + ".txt";
}

namespace detail {

/// A view's line integrals as a PNG shows them: exp(-integral) back to the integral, so that
/// grey is linear in log transmission, as a film's density is in log exposure. Linear in
/// exp(-integral) itself, the body is crowded into the brightest levels (the most attenuated
/// rays differ by thousandths of the transmission): 60 % of the head CT's body pixels came out
/// at 250 or more of 255.
inline std::vector<float> shown_integrals(const std::vector<float>& image, bool exponential) {
    std::vector<float> out = image;
    if (exponential)
        for (float& p : out) p = -std::log(p);
    return out;
}

/// The integrals a view's PNG spreads over its grey levels when --window does not fix them: the
/// 1st to the 99th percentile of its body pixels (integral at least a tenth of the view's
/// largest, as for --tolerance), so that neither the air nor a few extreme pixels take up the
/// levels. A view without such a body (raw HU, whose integrals through air are negative), or
/// with a body of one value, is windowed over its range.
inline std::array<double, 2> auto_window(const std::vector<float>& integrals) {
    std::vector<float> values;
    values.reserve(integrals.size());
    for (float p : integrals)
        if (std::isfinite(p)) values.push_back(p);
    if (values.empty()) return {0.0, 0.0};
    const auto [lo, hi] = std::minmax_element(values.begin(), values.end());
    const std::array<double, 2> range{*lo, *hi};
    if (!(*hi > 0.0f)) return range;
    const float edge = 0.1f * *hi;
    values.erase(std::remove_if(values.begin(), values.end(), [&](float p) { return p < edge; }),
                 values.end());
    const auto percentile = [&](double fraction) {
        const auto at = values.begin() + std::ptrdiff_t(fraction * double(values.size() - 1));
        std::nth_element(values.begin(), at, values.end());
        return double(*at);
    };
    const std::array<double, 2> body{percentile(0.01), percentile(0.99)};
    return body[1] > body[0] ? body : range;
}

/// A view's PNG: its integrals (shown_integrals) from window[0] to window[1] (auto_window
/// without one) linearly over 0..255, clamped beyond: air dark, bone bright, with -e or without.
inline std::vector<std::uint8_t>
png_pixels(const std::vector<float>& image, bool exponential,
           const std::optional<std::array<double, 2>>& window = {}) {
    const std::vector<float> integrals = shown_integrals(image, exponential);
    const std::array<double, 2> w = window ? *window : auto_window(integrals);
    return io::windowed(integrals, float(w[0]), float(w[1]));
}

/// Writes one view's image in the request's format.
inline void write_image(const drr_request& q, const drr_view& view, const std::string& file,
                        std::vector<float>& image) {
    if (q.intensity_scale != 1.0)
        for (float& p : image) p = float(p * q.intensity_scale);
    if (q.exponential)
        for (float& p : image) p = std::exp(-p);
    if (q.autoscale) {
        const auto [lo, hi] = std::minmax_element(image.begin(), image.end());
        const double from = *lo, span = *hi - *lo;
        const double to = (*q.autoscale)[0], scale = (*q.autoscale)[1] - (*q.autoscale)[0];
        for (float& p : image) p = float(to + (span > 0.0 ? (p - from) / span : 0.0) * scale);
    }
    const int w = view.resolution[0], h = view.resolution[1];
    switch (q.format) {
    case pipeline::image_format::raw:
        io::write_raw(file, w, h, image.data());
        return;
    case pipeline::image_format::mha: {
        const double du =
            std::sqrt(view.u[0] * view.u[0] + view.u[1] * view.u[1] + view.u[2] * view.u[2]);
        const double dv =
            std::sqrt(view.v[0] * view.v[0] + view.v[1] * view.v[1] + view.v[2] * view.v[2]);
        io::write_mha_2d(file, w, h, {du, dv}, image.data());
        return;
    }
    case pipeline::image_format::png:
        io::write_png(file, w, h, png_pixels(image, q.exponential, q.window));
        return;
    case pipeline::image_format::pfm:
        io::write_pfm(file, w, h, image.data());
        return;
    case pipeline::image_format::pgm:
        io::write_pgm(file, w, h, image.data());
        return;
    }
}

/// Refuses, before anything is read, what a request would hold at once beyond --max-memory or
/// this machine's memory (request_size.hpp).
inline void check_request_fits(const std::string& what, double bytes, const scene_request& q) {
    check_fits_memory(what, bytes, q.max_memory);
}

/// Bytes a DRR request holds at once, from its options alone: for every view its geometry, its
/// file name and at most samples_per_view exact samples (ray, index, integral), and for the view
/// in flight its rays, the backend's records of them (the float backends take rays to the grid's
/// index space), its image and, for a PNG, its 8-bit pixels, its integrals and the window's
/// copy of its body values. In double: pixel counts multiply past 2^64.
inline double drr_request_bytes(const drr_request& q, std::size_t views) {
    const auto [w, h] = q.resolution();
    const double pixels = double(std::max(w, 0)) * double(std::max(h, 0));
    double per_pixel = sizeof(ray) + sizeof(float);
    if (q.backend != backend_kind::scalar) per_pixel += sizeof(shell_ray_record);
    if (q.format == pipeline::image_format::png)
        per_pixel += sizeof(std::uint8_t) + 2 * sizeof(float);
    const double samples = std::min(pixels, double(q.samples_per_view));
    const double name = double(output_name(q, 0).size());
    const double per_view = sizeof(drr_view) + sizeof(std::string) + name +
                            samples * (sizeof(ray) + sizeof(std::uint32_t) + sizeof(float));
    return pixels * per_pixel + double(views) * per_view;
}

} // namespace detail

/// Runs the whole command.
inline drr_summary run_drr(const drr_request& q, const progress_report& progress = {}) {
    const bool labelled = !q.labels.empty();
    // Per-label DRRs: a label map and the CT it segments.
    const bool weighted = labelled && !q.volume.empty();
    if (!labelled && !q.label_values.empty())
        throw std::invalid_argument("--label-values chooses labels of --labels LABELS");
    detail::require_input(labelled ? q.labels : q.volume);
    if (weighted) detail::require_input(q.volume);
    const bool scene_input = !labelled && detail::is_scene(q.volume);
    // A label scene (shellrt build --labels) projects its labels' masks, as --labels does.
    const bool label_scene = scene_input && io::holds_labels(q.volume);
    const bool channelled = labelled || label_scene;
    if (weighted && detail::is_scene(q.volume))
        throw std::invalid_argument("per-label DRRs need the CT itself, not a saved scene: " +
                                    q.volume);
    pipeline::check_tolerance(q, scene_input);
    if (labelled) {
        pipeline::request labels = q;
        labels.channels = 1;
        pipeline::check_labels(labels, detail::is_scene(q.labels));
    }
    if (q.exponential && channelled && !weighted)
        throw std::invalid_argument(std::string("-e makes transmission of line integrals; ") +
                                    (labelled ? "--labels alone" : "a label scene") +
                                    " writes chord lengths");
    if (q.window && q.format != pipeline::image_format::png)
        throw std::invalid_argument("--window sets a PNG's grey levels: add -t png");
    if (q.window && !((*q.window)[0] < (*q.window)[1] && std::isfinite((*q.window)[0]) &&
                      std::isfinite((*q.window)[1])))
        throw std::invalid_argument("--window needs LO below HI, both finite");
    if (!(std::isfinite(q.intensity_scale) && q.intensity_scale > 0.0))
        throw std::invalid_argument("-s: the intensity scale must be positive");
    if (q.autoscale && q.format == pipeline::image_format::png)
        throw std::invalid_argument("--autoscale rescales raw, mha, pfm and pgm images; a PNG's "
                                    "grey levels are set by --window");
    if (q.autoscale && !((*q.autoscale)[0] < (*q.autoscale)[1] &&
                         std::isfinite((*q.autoscale)[0]) && std::isfinite((*q.autoscale)[1])))
        throw std::invalid_argument("--autoscale-range needs LO below HI, both finite");
    const bool cameras = q.projection_matrices || q.geometry_only;
    if (cameras && q.explicit_view)
        throw std::invalid_argument("projection-matrix files hold plastimatch's geometry (an "
                                    "isocenter at --sad); an explicit view has none");
    if (q.geometry_only && channelled && !weighted)
        throw std::invalid_argument("-G writes the views' geometry of a CT: give the CT as INPUT");
    if (q.prefix.empty())
        throw std::invalid_argument("-O: the output prefix is empty (outputs are PREFIX0000.EXT; "
                                    "-O views/drr- writes views/drr-0000." +
                                    std::string(name(q.format)) + ")");

    // The request's size next, then the outputs: nothing is read or computed for a run that
    // could not hold or write its images.
    const std::size_t count = std::size_t(std::max(q.views(), 1));
    const auto [w, h] = q.resolution();
    detail::check_request_fits(std::to_string(count) + (count == 1 ? " view" : " views") + " of " +
                                   std::to_string(w) + " x " + std::to_string(h) + " pixels",
                               detail::drr_request_bytes(q, count), q);
    drr_summary summary;
    // A missing output folder is made, as plastimatch makes it.
    if (const std::filesystem::path folder = std::filesystem::path(q.prefix).parent_path();
        !folder.empty() && !std::filesystem::is_directory(folder)) {
        std::error_code made;
        if (std::filesystem::exists(folder))
            made = std::make_error_code(std::errc::not_a_directory);
        else
            std::filesystem::create_directories(folder, made);
        if (made)
            throw io::output_error(folder.string() + ": the output folder cannot be made (" +
                                   made.message() + ")");
    }
    // A view's files: one, or one per label (known once the label map is read, before any
    // structure is built).
    auto name_outputs = [&] {
        for (std::size_t k = 0; k < count; ++k) {
            if (!channelled) summary.files.push_back(output_name(q, k));
            for (std::uint32_t label : summary.labels)
                summary.files.push_back(output_name(q, k, label));
        }
        for (const std::string& file : summary.files) io::check_writable(file, q.force);
    };
    if (cameras)
        for (std::size_t k = 0; k < count; ++k) {
            summary.camera_files.push_back(camera_name(q, k));
            io::check_writable(summary.camera_files.back(), q.force);
        }
    std::vector<drr_view> all;
    if (q.geometry_only) {
        pipeline::report_phase(progress, "reading " + q.volume);
        all = pipeline::checked_views(q, detail::input_grid(q, scene_input));
        for (std::size_t k = 0; k < all.size(); ++k)
            io::write_camera(summary.camera_files[k], camera_of(all[k], q.geometry.sad));
        return summary;
    }
    if (!channelled) name_outputs();
    std::vector<pipeline::ray_set> sets;
    auto sets_of = [&](const grid& g) {
        if (channelled) name_outputs();
        all = pipeline::checked_views(q, g);
        sets = pipeline::view_sets(all);
        std::size_t rays = 0;
        for (const pipeline::ray_set& s : sets) rays += s.size();
        return std::pair{std::span<const pipeline::ray_set>(sets), rays};
    };
    auto trace_all = [&](const auto& job) {
        static_cast<pipeline::report&>(summary) = job.chosen();
        pipeline::report_count(progress, 0, all.size());
        const std::size_t channels = summary.labels.size();
        for (std::size_t k = 0; k < sets.size(); ++k) {
            pipeline::traced t = job.trace(sets[k], "view " + std::to_string(k));
            pipeline::add(summary, t, sets[k].size());
            if (!channelled) detail::write_image(q, all[k], summary.files[k], t.values);
            // Channels come ray-major (a pixel's channels together): one image per label.
            for (std::size_t c = 0; c < channels; ++c) {
                std::vector<float> image(sets[k].size());
                for (std::size_t i = 0; i < image.size(); ++i)
                    image[i] = t.values[i * channels + c];
                detail::write_image(q, all[k], summary.files[k * channels + c], image);
            }
            if (cameras)
                io::write_camera(summary.camera_files[k], camera_of(all[k], q.geometry.sad));
            pipeline::report_count(progress, k + 1, all.size());
        }
    };
    if (weighted)
        trace_all(detail::label_drr_job(q, summary, sets_of, progress));
    else
        trace_all(detail::input_job(q, scene_input, summary, sets_of, progress));
    return summary;
}

} // namespace shell::rt
