#include "pipeline/sim/ray_caster.h"

#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "pipeline/sim/geometry.h"

namespace gmmx::sim {

struct RayCaster::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  bool packet16 = false;  // trace 16-ray packets (Embree's native width here), else 8
  ~Impl() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
};

namespace {

void check(RTCDevice device, const char* what) {
  const RTCError e = rtcGetDeviceError(device);
  if (e != RTC_ERROR_NONE) throw std::runtime_error(std::string("Embree error ") + std::to_string(e) + " in " + what);
}

/// Rays per parallel work item: 16 packets of 16 (32 of 8), large enough to amortise the task overhead of a
/// 28.8k-ray scan on a few threads, small enough to balance (113 items per scan).
constexpr std::size_t kBlockRays = 256;

void trace_single(RTCScene scene, const Eigen::Vector3f& o, const Eigen::Matrix3Xf& dirs, float tn, float tf,
                  float* out, std::size_t begin, std::size_t end, const std::uint32_t* order) {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  for (std::size_t j = begin; j < end; ++j) {
    const std::size_t i = order ? order[j] : j;
    RTCRayHit rh;
    rh.ray.org_x = o.x();
    rh.ray.org_y = o.y();
    rh.ray.org_z = o.z();
    rh.ray.dir_x = dirs(0, static_cast<Eigen::Index>(i));
    rh.ray.dir_y = dirs(1, static_cast<Eigen::Index>(i));
    rh.ray.dir_z = dirs(2, static_cast<Eigen::Index>(i));
    rh.ray.tnear = tn;
    rh.ray.tfar = tf;
    rh.ray.time = 0.0f;
    rh.ray.mask = 0xffffffffu;
    rh.ray.id = 0;
    rh.ray.flags = 0;
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(scene, &ctx, &rh);
    out[i] = rh.hit.geomID != RTC_INVALID_GEOMETRY_ID ? rh.ray.tfar : RayCaster::kNoHit;
  }
}

/// Embree's packet types and entry points by width.
template <int W> struct Packet;
template <> struct Packet<8> {
  using RayHit = RTCRayHit8;
  static void intersect(const int* valid, RTCScene s, RTCIntersectContext* c, RayHit* rh) { rtcIntersect8(valid, s, c, rh); }
};
template <> struct Packet<16> {
  using RayHit = RTCRayHit16;
  static void intersect(const int* valid, RTCScene s, RTCIntersectContext* c, RayHit* rh) { rtcIntersect16(valid, s, c, rh); }
};

template <int W>
void trace_packets(RTCScene scene, const Eigen::Vector3f& o, const Eigen::Matrix3Xf& dirs, float tn, float tf,
                   float* out, std::size_t begin, std::size_t end, const std::uint32_t* order) {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;  // neighbouring beams of one scan
  alignas(64) typename Packet<W>::RayHit rh;
  alignas(64) int valid[W];
  constexpr std::size_t w = W;
  for (std::size_t b = begin; b < end; b += w) {
    const std::size_t n = std::min<std::size_t>(w, end - b);
    for (std::size_t k = 0; k < w; ++k) {
      const std::size_t j = b + std::min(k, n - 1);  // inactive lanes repeat the last ray
      const std::size_t i = order ? order[j] : j;
      valid[k] = k < n ? -1 : 0;
      rh.ray.org_x[k] = o.x();
      rh.ray.org_y[k] = o.y();
      rh.ray.org_z[k] = o.z();
      rh.ray.dir_x[k] = dirs(0, static_cast<Eigen::Index>(i));
      rh.ray.dir_y[k] = dirs(1, static_cast<Eigen::Index>(i));
      rh.ray.dir_z[k] = dirs(2, static_cast<Eigen::Index>(i));
      rh.ray.tnear[k] = tn;
      rh.ray.tfar[k] = tf;
      rh.ray.time[k] = 0.0f;
      rh.ray.mask[k] = 0xffffffffu;
      rh.ray.id[k] = static_cast<unsigned>(k);
      rh.ray.flags[k] = 0;
      rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
      rh.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
    }
    Packet<W>::intersect(valid, scene, &ctx, &rh);
    for (std::size_t k = 0; k < n; ++k)
      out[order ? order[b + k] : b + k] = rh.hit.geomID[k] != RTC_INVALID_GEOMETRY_ID ? rh.ray.tfar[k] : RayCaster::kNoHit;
  }
}

struct ClosestQuery {
  const TriangleMesh* mesh;
  float best_sq;  ///< squared search radius until something is found
  bool found;
};

bool closest_callback(RTCPointQueryFunctionArguments* args) {
  auto* q = static_cast<ClosestQuery*>(args->userPtr);
  const auto& m = *q->mesh;
  const auto t = static_cast<Eigen::Index>(args->primID);
  const Eigen::Vector3f p(args->query->x, args->query->y, args->query->z);
  const Eigen::Vector3f c = closest_point_on_triangle<float>(p, m.vertices.col(m.triangles(0, t)),
                                                            m.vertices.col(m.triangles(1, t)),
                                                            m.vertices.col(m.triangles(2, t)));
  const float d2 = (c - p).squaredNorm();
  if (d2 <= q->best_sq) {
    q->best_sq = d2;
    q->found = true;
    args->query->radius = std::sqrt(d2);  // shrink the search: only closer triangles can matter
    return true;
  }
  return false;
}

}  // namespace

RayCaster::RayCaster(const TriangleMesh& mesh) : mesh_(mesh), impl_(std::make_unique<Impl>()) {
  mesh_.validate("RayCaster mesh");
  impl_->device = rtcNewDevice(nullptr);
  if (!impl_->device) throw std::runtime_error("Embree: rtcNewDevice failed");
  impl_->scene = rtcNewScene(impl_->device);
  // Robust traversal: watertight ray-triangle tests, so rays through shared edges hit.
  rtcSetSceneFlags(impl_->scene, RTC_SCENE_FLAG_ROBUST);
  rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_HIGH);
  if (mesh_.num_triangles() > 0) {
    RTCGeometry g = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
    // Embree's own buffers are padded for its SIMD vertex loads.
    auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                          3 * sizeof(float), mesh_.num_vertices()));
    auto* idx = static_cast<unsigned*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                               3 * sizeof(unsigned), mesh_.num_triangles()));
    check(impl_->device, "rtcSetNewGeometryBuffer");
    if (!v || !idx) throw std::runtime_error("Embree: cannot allocate geometry buffers");
    std::copy(mesh_.vertices.data(), mesh_.vertices.data() + 3 * mesh_.num_vertices(), v);
    std::copy(mesh_.triangles.data(), mesh_.triangles.data() + 3 * mesh_.num_triangles(), idx);
    rtcCommitGeometry(g);
    rtcAttachGeometry(impl_->scene, g);
    rtcReleaseGeometry(g);
  }
  rtcCommitScene(impl_->scene);
  check(impl_->device, "rtcCommitScene");
  // 16-ray packets where Embree traces them natively (AVX-512), else 8 (AVX2 and below, where a
  // 16-ray packet is split by Embree).
  impl_->packet16 = rtcGetDeviceProperty(impl_->device, RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED) != 0;
}

RayCaster::~RayCaster() = default;

float RayCaster::intersect(const Eigen::Vector3f& origin, const Eigen::Vector3f& dir, float t_near_m,
                           float t_far_m) const {
  const Eigen::Matrix3Xf d = dir;
  float out = kNoHit;
  trace_single(impl_->scene, origin, d, t_near_m, t_far_m, &out, 0, 1, nullptr);
  return out;
}

void RayCaster::intersect(const Eigen::Vector3f& origin, const Eigen::Matrix3Xf& dirs, float t_near_m,
                          float t_far_m, float* out, const rt::ThreadBudget* budget, TraceMode mode,
                          const std::uint32_t* order) const {
  const std::size_t n = static_cast<std::size_t>(dirs.cols());
  if (n == 0) return;
  auto body = [&](std::size_t b, std::size_t e) {
    if (mode == TraceMode::Single) trace_single(impl_->scene, origin, dirs, t_near_m, t_far_m, out, b, e, order);
    else if (impl_->packet16) trace_packets<16>(impl_->scene, origin, dirs, t_near_m, t_far_m, out, b, e, order);
    else trace_packets<8>(impl_->scene, origin, dirs, t_near_m, t_far_m, out, b, e, order);
  };
  if (!budget || budget->threads() <= 1 || n <= kBlockRays) {
    body(0, n);
    return;
  }
  const std::size_t blocks = (n + kBlockRays - 1) / kBlockRays;
  budget->run([&] {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t blk = r.begin(); blk != r.end(); ++blk)
        body(blk * kBlockRays, std::min(n, (blk + 1) * kBlockRays));
    });
  });
}

float RayCaster::closest_distance(const Eigen::Vector3f& p, float max_radius_m) const {
  if (mesh_.num_triangles() == 0 || !p.allFinite()) return kNoHit;
  RTCPointQuery q;
  q.x = p.x();
  q.y = p.y();
  q.z = p.z();
  q.time = 0.0f;
  q.radius = max_radius_m;
  RTCPointQueryContext ctx;
  rtcInitPointQueryContext(&ctx);
  ClosestQuery data{&mesh_, max_radius_m == kNoHit ? kNoHit : max_radius_m * max_radius_m, false};
  rtcPointQuery(impl_->scene, &q, &ctx, closest_callback, &data);
  return data.found ? std::sqrt(data.best_sq) : kNoHit;
}

}  // namespace gmmx::sim
