/// Embree 3 as the CPU peer of the first-hit benchmarks: the same triangle mesh in Embree's own
/// BVH, queried for closest and any hits on the same rays, spread over every core the way the
/// scalar backend spreads its walks (shell::parallel_for), so that the two compare like for like.
///
/// The scene is built once, at the highest build quality and in robust mode (watertight, like our
/// triangle test), from float vertices: Embree has no double-precision triangles, so the mesh's
/// points are rounded once to float. Rays go to Embree in streams of 64 (rtcIntersect1M,
/// rtcOccluded1M), which leave the packet width to Embree (the machine's own: 8 for AVX2, 16 for
/// AVX-512). On the bunny at 1024 x 1024 on two AVX2 cores, closest hits ran 1.55 times as fast
/// as one rtcIntersect1 a ray, as fast as the best fixed packet (rtcIntersect8), and any hits
/// 1.6 times as fast as rtcOccluded1 and faster than any packet width; see coherent() for the
/// one hint the streams are given.
#pragma once

#include "shell/mesh.hpp"
#include "shell/parallel.hpp"
#include "shell/ray.hpp"

#include <embree3/rtcore.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <mutex>
#include <span>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

namespace shell::bench {

// Embree may be built with its API in a namespace; an empty macro otherwise.
RTC_NAMESPACE_USE

namespace embree_detail {

struct release_device {
    void operator()(RTCDevice d) const { rtcReleaseDevice(d); }
};
struct release_scene {
    void operator()(RTCScene s) const { rtcReleaseScene(s); }
};
struct release_geometry {
    void operator()(RTCGeometry g) const { rtcReleaseGeometry(g); }
};

using device_ptr = std::unique_ptr<std::remove_pointer_t<RTCDevice>, release_device>;
using scene_ptr = std::unique_ptr<std::remove_pointer_t<RTCScene>, release_scene>;
using geometry_ptr = std::unique_ptr<std::remove_pointer_t<RTCGeometry>, release_geometry>;

/// Embree 3 has no function naming its error codes; these are the enumerators' own names.
inline const char* error_name(RTCError e) {
    switch (e) {
    case RTC_ERROR_NONE:
        return "RTC_ERROR_NONE";
    case RTC_ERROR_UNKNOWN:
        return "RTC_ERROR_UNKNOWN";
    case RTC_ERROR_INVALID_ARGUMENT:
        return "RTC_ERROR_INVALID_ARGUMENT";
    case RTC_ERROR_INVALID_OPERATION:
        return "RTC_ERROR_INVALID_OPERATION";
    case RTC_ERROR_OUT_OF_MEMORY:
        return "RTC_ERROR_OUT_OF_MEMORY";
    case RTC_ERROR_UNSUPPORTED_CPU:
        return "RTC_ERROR_UNSUPPORTED_CPU";
    case RTC_ERROR_CANCELLED:
        return "RTC_ERROR_CANCELLED";
    }
    return "an unknown Embree error";
}

/// The text Embree's error callback last gave. The callback may run on one of Embree's build
/// threads, hence the lock.
struct error_log {
    std::mutex lock;
    std::string text;

    static void record(void* self, RTCError, const char* text) {
        auto* log = static_cast<error_log*>(self);
        const std::lock_guard guard(log->lock);
        log->text = text ? text : "";
        // One line, whatever Embree wrote.
        std::replace(log->text.begin(), log->text.end(), '\n', ' ');
    }
};

/// Rays per Embree call: streams of 16 were a little slower, of 256 no faster.
constexpr std::size_t stream_size = 64;

/// Streams per task of shell::parallel_for: 256 rays a grab, the scalar backend's chunk.
constexpr std::size_t streams_per_task = 4;

/// Whether Embree can serve the ray: one require_valid accepts, with t_min >= 0 (Embree leaves
/// rays that start behind their origin undefined, and this build does not ignore invalid rays).
/// Checked as each ray is converted, on every core (5% of the closest query's time): a serial pass
/// of require_valid before the query took a fifth of it.
inline bool servable(const ray& r) {
    bool finite = true, zero = true;
    for (int a = 0; a < 3; ++a) {
        finite &= std::isfinite(r.origin[a]) && std::isfinite(r.direction[a]);
        zero &= r.direction[a] == 0.0f;
    }
    // Also false for a NaN bound.
    return finite && !zero && r.t_min >= 0.0f && r.t_min <= r.t_max;
}

/// Throws invalid_ray naming the stream's first ray that Embree cannot serve (rays[k] is ray
/// first + k): the slow path, taken once servable has said that there is one.
[[noreturn]] inline void reject(std::span<const ray> rays, std::size_t first) {
    for (std::size_t k = 0; k < rays.size(); ++k) {
        const std::string name = "ray " + std::to_string(first + k);
        if (const char* problem = ray_problem(rays[k]))
            throw invalid_ray(name + " is invalid: " + problem);
        if (!servable(rays[k])) throw invalid_ray(name + " is invalid for Embree: t_min < 0");
    }
    throw std::logic_error("embree_scene: no ray to reject");
}

/// Whether a stream's rays leave one point within a narrow cone (neighbouring pixels of a pinhole
/// camera): only then is Embree's coherent traversal worth asking for. It made such rays 1.4
/// times faster, but the same rays in random order 3 times slower, and shadow rays (one
/// direction, many origins) slower even in image order. Five rays across the stream decide:
/// checking all 64 cost 7% of the query's time, and a wrong guess costs only speed.
inline bool coherent(std::span<const ray> rays) {
    const ray& r0 = rays[0];
    const auto& d0 = r0.direction;
    const float l0 = d0[0] * d0[0] + d0[1] * d0[1] + d0[2] * d0[2];
    const std::size_t n = rays.size() - 1;
    for (std::size_t k : {n / 4, n / 2, 3 * n / 4, n}) {
        const ray& r = rays[k];
        const auto& d = r.direction;
        const float dot = d[0] * d0[0] + d[1] * d0[1] + d[2] * d0[2];
        const float l = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        // Within about 8 degrees of the first ray's direction.
        if (!(r.origin == r0.origin && dot > 0.0f && dot * dot >= 0.98f * l * l0)) return false;
    }
    return true;
}

/// The ray in Embree's form: all of its mask bits set, no flags, time 0.
inline void set_ray(RTCRay& e, const ray& r) {
    e.org_x = r.origin[0];
    e.org_y = r.origin[1];
    e.org_z = r.origin[2];
    e.tnear = r.t_min;
    e.dir_x = r.direction[0];
    e.dir_y = r.direction[1];
    e.dir_z = r.direction[2];
    e.time = 0.0f;
    e.tfar = r.t_max;
    e.mask = ~0u;
    e.id = 0;
    e.flags = 0;
}

} // namespace embree_detail

/// Embree 3 over a triangle mesh: the scene built once (RTC_BUILD_QUALITY_HIGH, robust mode
/// RTC_SCENE_FLAG_ROBUST so that it is watertight like ours), queried per ray. Not copyable:
/// Embree holds a pointer to the object for its error messages.
class embree_scene {
  public:
    /// Throws std::invalid_argument for a mesh mesh_bounds rejects or with a point beyond float
    /// range, std::runtime_error (one line: the step, Embree's error code and message) when
    /// Embree fails.
    explicit embree_scene(const triangle_mesh& m) {
        mesh_bounds(m);
        device_.reset(rtcNewDevice(nullptr));
        if (!device_)
            throw std::runtime_error(std::string("Embree: cannot create a device: ") +
                                     embree_detail::error_name(rtcGetDeviceError(nullptr)));
        rtcSetDeviceErrorFunction(device_.get(), &embree_detail::error_log::record, &log_);

        embree_detail::geometry_ptr geometry(
            rtcNewGeometry(device_.get(), RTC_GEOMETRY_TYPE_TRIANGLE));
        check("rtcNewGeometry", geometry.get());
        // x, y, z and a pad: Embree reads vertices 16 bytes at a time.
        auto* vertices = static_cast<float*>(
            rtcSetNewGeometryBuffer(geometry.get(), RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                    4 * sizeof(float), m.points.size()));
        check("rtcSetNewGeometryBuffer (vertices)", vertices);
        for (std::size_t i = 0; i < m.points.size(); ++i) {
            for (int a = 0; a < 3; ++a) {
                const float x = float(m.points[i][a]);
                if (!std::isfinite(x))
                    throw std::invalid_argument("a mesh point is beyond float range");
                vertices[4 * i + a] = x;
            }
            vertices[4 * i + 3] = 0.0f;
        }
        auto* indices = static_cast<std::uint32_t*>(
            rtcSetNewGeometryBuffer(geometry.get(), RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                    3 * sizeof(std::uint32_t), m.triangles.size()));
        check("rtcSetNewGeometryBuffer (indices)", indices);
        for (std::size_t i = 0; i < m.triangles.size(); ++i)
            for (int k = 0; k < 3; ++k) indices[3 * i + k] = m.triangles[i][k];
        rtcCommitGeometry(geometry.get());
        check("rtcCommitGeometry", geometry.get());

        scene_.reset(rtcNewScene(device_.get()));
        check("rtcNewScene", scene_.get());
        rtcSetSceneFlags(scene_.get(), RTC_SCENE_FLAG_ROBUST);
        rtcSetSceneBuildQuality(scene_.get(), RTC_BUILD_QUALITY_HIGH);
        // The only geometry, so Embree's geomID of a hit is 0 and its primID our triangle.
        rtcAttachGeometry(scene_.get(), geometry.get());
        check("rtcAttachGeometry", scene_.get());
        rtcCommitScene(scene_.get());
        check("rtcCommitScene", scene_.get());
    }

    // The scene before the device that owns it; the log outlives both.
    ~embree_scene() = default;
    embree_scene(const embree_scene&) = delete;
    embree_scene& operator=(const embree_scene&) = delete;

    /// The closest hit of every ray with t in [t_min, t_max] (Embree's tnear and tfar): t,
    /// triangle = Embree's primID, and u, v = Embree's barycentrics (the weights of the
    /// triangle's second and third vertices, as ours); hit{} for a miss. Of two hits at the same
    /// t Embree may report either, where ours reports the lower id. Throws invalid_ray naming a
    /// ray that require_valid rejects or that has t_min < 0, which Embree does not serve (the
    /// streams are checked on every core, so not necessarily the first such ray).
    std::vector<hit> closest(std::span<const ray> rays) const {
        std::vector<hit> hits(rays.size());
        for_streams(rays.size(), [&](std::size_t first, std::size_t count) {
            const std::span<const ray> some = rays.subspan(first, count);
            std::array<RTCRayHit, embree_detail::stream_size> stream;
            bool servable = true;
            for (std::size_t k = 0; k < count; ++k) {
                servable &= embree_detail::servable(some[k]);
                embree_detail::set_ray(stream[k].ray, some[k]);
                stream[k].hit.geomID = RTC_INVALID_GEOMETRY_ID;
                stream[k].hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
            }
            if (!servable) embree_detail::reject(some, first);
            RTCIntersectContext context;
            rtcInitIntersectContext(&context);
            if (embree_detail::coherent(some)) context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
            rtcIntersect1M(scene_.get(), &context, stream.data(), unsigned(count),
                           sizeof(RTCRayHit));
            for (std::size_t k = 0; k < count; ++k) {
                const RTCRayHit& e = stream[k];
                if (e.hit.geomID != RTC_INVALID_GEOMETRY_ID)
                    hits[first + k] = {e.ray.tfar, e.hit.primID, e.hit.u, e.hit.v};
            }
        });
        return hits;
    }

    /// Whether each ray hits anything with t in [t_min, t_max]: Embree's occlusion query, which
    /// stops at the first hit it finds and says nothing of it. An occluded ray gets t = 0 and
    /// triangle = 0, a stand-in for "some triangle" that only found() should read; a ray that
    /// hits nothing gets hit{}. Throws as closest does.
    std::vector<hit> any(std::span<const ray> rays) const {
        std::vector<hit> hits(rays.size());
        for_streams(rays.size(), [&](std::size_t first, std::size_t count) {
            const std::span<const ray> some = rays.subspan(first, count);
            std::array<RTCRay, embree_detail::stream_size> stream;
            bool servable = true;
            for (std::size_t k = 0; k < count; ++k) {
                servable &= embree_detail::servable(some[k]);
                embree_detail::set_ray(stream[k], some[k]);
            }
            if (!servable) embree_detail::reject(some, first);
            // The default, incoherent hint: the coherent one measured slower for shadow rays.
            RTCIntersectContext context;
            rtcInitIntersectContext(&context);
            rtcOccluded1M(scene_.get(), &context, stream.data(), unsigned(count), sizeof(RTCRay));
            // Embree marks an occluded ray by setting its tfar to -infinity.
            for (std::size_t k = 0; k < count; ++k)
                if (stream[k].tfar < 0.0f) hits[first + k] = {0.0f, 0, 0.0f, 0.0f};
        });
        return hits;
    }

    /// The library's version as it reports itself at run time, e.g. "Embree 3.13.5".
    std::string version() const {
        const auto part = [&](RTCDeviceProperty p) {
            return std::to_string(rtcGetDeviceProperty(device_.get(), p));
        };
        return "Embree " + part(RTC_DEVICE_PROPERTY_VERSION_MAJOR) + "." +
               part(RTC_DEVICE_PROPERTY_VERSION_MINOR) + "." +
               part(RTC_DEVICE_PROPERTY_VERSION_PATCH);
    }

  private:
    /// Throws if Embree reports an error for `step` or handed back no object.
    void check(const char* step, const void* made) {
        const RTCError e = rtcGetDeviceError(device_.get());
        if (e == RTC_ERROR_NONE && made) return;
        std::string text = std::string("Embree: ") + step + " failed: " +
                           embree_detail::error_name(e == RTC_ERROR_NONE ? RTC_ERROR_UNKNOWN : e);
        const std::lock_guard guard(log_.lock);
        if (!log_.text.empty()) text += " (" + log_.text + ")";
        throw std::runtime_error(text);
    }

    /// f(first, count) for the streams of stream_size rays that cover [0, n), on every core.
    template <class F>
    static void for_streams(std::size_t n, F&& f) {
        const std::size_t size = embree_detail::stream_size;
        parallel_for((n + size - 1) / size,
                     [&](std::size_t s) { f(s * size, std::min(size, n - s * size)); },
                     embree_detail::streams_per_task);
    }

    embree_detail::error_log log_;
    embree_detail::device_ptr device_;
    embree_detail::scene_ptr scene_;
};

} // namespace shell::bench
