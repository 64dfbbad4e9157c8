// gmmx._gmmx: the Python bindings (pybind11). Arrays cross as numpy float32/float64 arrays: inputs
// need no conversion when they already have the right dtype and layout (an N x 3 C-order float32
// array has the bytes of gmmx's 3 x N column-major Points and is memcpy'd into the scan), outputs
// are numpy arrays that own their data or, for a mixture's fields and a reconstruction's grid,
// read-only views into the C++ object. Long calls release the
// GIL. C++ exceptions become Python exceptions with the same message (std::invalid_argument:
// ValueError, std::runtime_error and io::FormatError: RuntimeError).
#include <cstring>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "pipeline/config/config_fields.h"
#include "pipeline/explore/explorer.h"
#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/gmm_map.h"
#include "pipeline/map/gmm_sampling.h"
#include "pipeline/map/link.h"
#include "pipeline/map/local_grid.h"
#include "pipeline/map/octomap_export.h"
#include "pipeline/map/reconstruction.h"
#include "pipeline/mapping/fit_scan.h"
#include "pipeline/mapping/gmm_ops.h"
#include "pipeline/sim/lidar.h"
#include "pipeline/sim/ray_caster.h"
#include "pipeline/sim/world.h"
#include "pipeline/version.h"
#include "runtime/build_info.h"
#include "runtime/runtime.h"

namespace py = pybind11;
using namespace gmmx;

namespace {

using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;
using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

/// The runtime used when a call gets none: created on first use with the environment's options
/// (GMMX_BACKEND, GMMX_THREADS, ...), quiet.
std::shared_ptr<rt::Runtime> default_runtime() {
  static std::shared_ptr<rt::Runtime> runtime = [] {
    rt::RuntimeOptions o = rt::options_from_environment();
    o.quiet = true;
    return std::make_shared<rt::Runtime>(o);
  }();
  return runtime;
}
rt::Runtime& runtime_or_default(const std::shared_ptr<rt::Runtime>& r) { return r ? *r : *default_runtime(); }

/// An N x 3 float array as Points (3 x N column-major: the same bytes).
Points to_points(const FloatArray& a, const char* what) {
  if (a.ndim() != 2 || a.shape(1) != 3)
    throw std::invalid_argument(std::string(what) + ": expected an N x 3 array, got shape " +
                                py::str(py::tuple(py::cast(std::vector<py::ssize_t>(a.shape(), a.shape() + a.ndim())))).cast<std::string>());
  Points p(3, a.shape(0));
  if (a.shape(0) > 0) std::memcpy(p.data(), a.data(), static_cast<std::size_t>(a.size()) * sizeof(float));
  return p;
}

/// Points as a new N x 3 float32 array.
py::array_t<float> from_points(const Points& p) {
  py::array_t<float> out({static_cast<py::ssize_t>(p.cols()), py::ssize_t{3}});
  if (p.cols() > 0) std::memcpy(out.mutable_data(), p.data(), static_cast<std::size_t>(p.size()) * sizeof(float));
  return out;
}

Pose to_pose(const std::optional<DoubleArray>& a) {
  Pose T = Pose::Identity();
  if (!a) return T;
  if (a->ndim() != 2 || a->shape(0) != 4 || a->shape(1) != 4) throw std::invalid_argument("pose: expected a 4 x 4 matrix");
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = a->at(r, c);
  if (!m.allFinite()) throw std::invalid_argument("pose: non-finite entry");
  const Eigen::Matrix3d R = m.topLeftCorner<3, 3>();
  if (!(R.transpose() * R).isApprox(Eigen::Matrix3d::Identity(), 1e-6) || !(R.determinant() > 0.0) ||
      !m.row(3).isApprox(Eigen::RowVector4d(0, 0, 0, 1)))
    throw std::invalid_argument("pose: the top-left 3 x 3 block must be a rotation and the last row 0 0 0 1");
  T.linear() = R;
  T.translation() = m.topRightCorner<3, 1>();
  return T;
}

py::array_t<double> from_pose(const Pose& T) {
  py::array_t<double> out({4, 4});
  auto v = out.mutable_unchecked<2>();
  const Eigen::Matrix4d m = T.matrix();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) v(r, c) = m(r, c);
  return out;
}

/// Marks a view read-only: the mixture or grid behind it is not changed through numpy.
py::array read_only(py::array a) {
  a.attr("setflags")(py::arg("write") = false);
  return a;
}

/// A strided view of one float field of every component (offset in floats, `cols` consecutive
/// floats), kept alive by `owner`.
py::array component_view(const Gmm& g, py::handle owner, std::size_t offset, std::size_t cols) {
  constexpr auto stride = static_cast<py::ssize_t>(sizeof(GaussianComponent));
  const auto m = static_cast<py::ssize_t>(g.size());
  const float* base = g.components.empty() ? nullptr : g.components.front().cov + offset;
  py::array a = cols == 1 ? py::array_t<float>({m}, {stride}, base, owner)
                          : py::array_t<float>({m, static_cast<py::ssize_t>(cols)},
                                               {stride, static_cast<py::ssize_t>(sizeof(float))}, base, owner);
  return read_only(a);
}

Gmm make_gmm(const FloatArray& weights, const FloatArray& means, const FloatArray& covariances, std::uint64_t support) {
  if (weights.ndim() != 1) throw std::invalid_argument("weights: expected a 1-D array");
  const auto m = weights.shape(0);
  if (means.ndim() != 2 || means.shape(0) != m || means.shape(1) != 3)
    throw std::invalid_argument("means: expected an M x 3 array with M = len(weights)");
  if (covariances.ndim() != 3 || covariances.shape(0) != m || covariances.shape(1) != 3 || covariances.shape(2) != 3)
    throw std::invalid_argument("covariances: expected an M x 3 x 3 array with M = len(weights)");
  Gmm g;
  g.support = support;
  g.components.resize(static_cast<std::size_t>(m));
  auto w = weights.unchecked<1>();
  auto mu = means.unchecked<2>();
  auto c = covariances.unchecked<3>();
  for (py::ssize_t i = 0; i < m; ++i) {
    GaussianComponent& k = g.components[static_cast<std::size_t>(i)];
    k.weight = w(i);
    for (int d = 0; d < 3; ++d) k.mean[d] = mu(i, d);
    Eigen::Matrix3f C;
    for (int r = 0; r < 3; ++r)
      for (int s = 0; s < 3; ++s) C(r, s) = c(i, r, s);
    k.set_cov(C);
  }
  mapping::validate_gmm(g, "Gmm");
  return g;
}

py::array_t<float> covariances_of(const Gmm& g) {
  py::array_t<float> out({static_cast<py::ssize_t>(g.size()), py::ssize_t{3}, py::ssize_t{3}});
  auto v = out.mutable_unchecked<3>();
  for (std::size_t i = 0; i < g.size(); ++i) {
    const Eigen::Matrix3f C = g.components[i].cov_mat();
    for (int r = 0; r < 3; ++r)
      for (int s = 0; s < 3; ++s) v(static_cast<py::ssize_t>(i), r, s) = C(r, s);
  }
  return out;
}

template <class T>
T config_from(const std::string& json_text, const char* what) {
  T c;
  if (json_text.empty()) return c;
  try {
    config::from_json(nlohmann::json::parse(json_text), c);
  } catch (const nlohmann::json::parse_error& e) {
    throw std::invalid_argument(std::string(what) + ": " + e.what());
  }
  return c;
}

/// A reconstructed box: the LocalGrid's arrays as (nx, ny, nz) numpy arrays (x fastest in memory,
/// so the arrays are Fortran-ordered views of the grid, kept alive by this object).
/// The keyframe map with the sensor model its reconstructions use.
struct PyMap {
  GmmMap map;
  SensorModel sensor;
};

struct Occupancy {
  LocalGrid grid;
  ReconstructionStats stats;
};

py::array grid_array(const Occupancy& o, py::handle owner, bool observed) {
  const GridSpec& s = o.grid.spec();
  const std::vector<py::ssize_t> shape{s.dims.x(), s.dims.y(), s.dims.z()};
  if (observed) {
    const std::vector<py::ssize_t> strides{1, s.dims.x(), static_cast<py::ssize_t>(s.dims.x()) * s.dims.y()};
    return read_only(py::array_t<std::uint8_t>(shape, strides, o.grid.observed().data(), owner));
  }
  const auto f = static_cast<py::ssize_t>(sizeof(float));
  const std::vector<py::ssize_t> strides{f, f * s.dims.x(), f * s.dims.x() * s.dims.y()};
  return read_only(py::array_t<float>(shape, strides, o.grid.log_odds().data(), owner));
}

Box make_box(const std::vector<double>& lo, const std::vector<double>& hi) {
  if (lo.size() != 3 || hi.size() != 3) throw std::invalid_argument("box: min and max need 3 coordinates each");
  Box b;
  b.min = Eigen::Vector3d(lo[0], lo[1], lo[2]).cast<float>();
  b.max = Eigen::Vector3d(hi[0], hi[1], hi[2]).cast<float>();
  if (!b.min.allFinite() || !b.max.allFinite() || b.empty()) throw std::invalid_argument("box: every max must exceed its min");
  return b;
}

}  // namespace

PYBIND11_MODULE(_gmmx, m) {
  m.doc() = "gmmx: Gaussian mixture model maps for communication-efficient 3D exploration (C++ core).";

  py::class_<rt::Runtime, std::shared_ptr<rt::Runtime>>(m, "Runtime",
                                                        "Compute backend and thread budget shared by the calls that take one.")
      .def(py::init([](const std::string& backend, int device, int threads, bool strict) {
             rt::RuntimeOptions o = rt::options_from_environment();
             o.backend = rt::parse_backend(backend);
             if (device >= 0) o.device = device;
             if (threads > 0) o.threads = threads;
             o.strict = strict;
             o.quiet = true;
             return std::make_shared<rt::Runtime>(o);
           }),
           py::arg("backend") = "auto", py::arg("device") = -1, py::arg("threads") = 0, py::arg("strict") = false,
           "backend: 'auto', 'cpu' or 'opencl'; device: OpenCL device index (-1: the default); threads: thread "
           "budget (0: min(4, hardware threads)); strict: raise instead of falling back to the CPU.")
      .def("describe", &rt::Runtime::describe, "The backend in use, e.g. 'cpu (4 threads)'.")
      .def_property_readonly("fallback_reason", &rt::Runtime::fallback_reason,
                             "Why the runtime is on the CPU although OpenCL was asked for; empty otherwise.");

  py::class_<Gmm>(m, "Gmm",
                  "A 3-D Gaussian mixture. `means` and `weights` are read-only views into the mixture (no copy); "
                  "`covariances` is a new M x 3 x 3 array (the mixture stores the upper triangle).")
      .def(py::init(&make_gmm), py::arg("weights"), py::arg("means"), py::arg("covariances"), py::arg("support") = 0,
           "From M weights (summing to 1), M x 3 means and M x 3 x 3 symmetric positive definite covariances; support "
           "is the number of points the mixture stands for. Raises ValueError for an invalid mixture.")
      .def("__len__", &Gmm::size)
      .def_readonly("support", &Gmm::support, "Number of points the mixture was fitted on (N of Eq. 5).")
      .def_property_readonly(
          "weights", [](py::object self) { return component_view(self.cast<const Gmm&>(), self, 9, 1); },
          "Mixing weights, shape (M,), float32, a view.")
      .def_property_readonly(
          "means", [](py::object self) { return component_view(self.cast<const Gmm&>(), self, 6, 3); },
          "Component means in metres, shape (M, 3), float32, a view.")
      .def_property_readonly("covariances", &covariances_of, "Component covariances in m^2, shape (M, 3, 3), float32.")
      .def_property_readonly(
          "packed", [](py::object self) { return component_view(self.cast<const Gmm&>(), self, 0, 10); },
          "The wire layout, shape (M, 10): covariance xx, xy, xz, yy, yz, zz, mean x, y, z, weight; a view.")
      .def("__repr__", [](const Gmm& g) {
        return "<gmmx.Gmm with " + std::to_string(g.size()) + " components, support " + std::to_string(g.support) + ">";
      });

  py::class_<Keyframe>(m, "Keyframe", "The occupied and free GMMs of one scan and the sensor pose they were seen from.")
      .def(py::init([](const Gmm& occupied, const Gmm& free, const std::optional<DoubleArray>& pose, std::uint64_t id,
                       double t) {
             Keyframe k;
             k.occupied = occupied;
             k.free = free;
             k.T_W_S = to_pose(pose);
             k.id = id;
             k.t = t;
             return k;
           }),
           py::arg("occupied"), py::arg("free"), py::arg("pose") = py::none(), py::arg("id") = 0, py::arg("t") = 0.0)
      .def_readwrite("id", &Keyframe::id)
      .def_readwrite("t", &Keyframe::t, "Time of the scan in seconds.")
      .def_property_readonly("pose", [](const Keyframe& k) { return from_pose(k.T_W_S); },
                             "Sensor to world transform T_W_S as a 4 x 4 float64 array (a copy).")
      .def_property_readonly(
          "occupied", [](py::object self) -> const Gmm& { return self.cast<const Keyframe&>().occupied; },
          py::return_value_policy::reference_internal, "G: the occupied-space mixture (world frame).")
      .def_property_readonly(
          "free", [](py::object self) -> const Gmm& { return self.cast<const Keyframe&>().free; },
          py::return_value_policy::reference_internal, "F: the free-space mixture (world frame).")
      .def("__repr__", [](const Keyframe& k) {
        return "<gmmx.Keyframe " + std::to_string(k.id) + ": " + std::to_string(k.occupied.size()) + " occupied, " +
               std::to_string(k.free.size()) + " free components>";
      });

  m.def(
      "_fit_scan",
      [](const FloatArray& points, const std::optional<DoubleArray>& pose, const std::string& config_json,
         std::shared_ptr<rt::Runtime> runtime, std::uint64_t id, double t) {
        Frame frame;
        frame.points = to_points(points, "points");
        frame.T_W_S = to_pose(pose);
        frame.t = t;
        const auto cfg = config_from<config::FitConfig>(config_json, "config");
        py::gil_scoped_release release;
        const auto r = mapping::fit_scan(runtime_or_default(runtime), frame, cfg.sensor, cfg.mapping);
        return r.keyframe(frame, id);
      },
      py::arg("points"), py::arg("pose"), py::arg("config_json"), py::arg("runtime"), py::arg("id"), py::arg("t"));

  py::class_<PyMap>(m, "_Map")
      .def(py::init([](const std::string& config_json) {
             const auto cfg = config_from<onboard::OnboardConfig>(config_json, "config");
             return std::make_unique<PyMap>(PyMap{GmmMap(cfg.map, cfg.sensor), cfg.sensor});
           }),
           py::arg("config_json"))
      .def("add", [](PyMap& pm, const Keyframe& k) { return pm.map.add(k); }, py::arg("keyframe"))
      .def("__len__", [](const PyMap& pm) { return pm.map.size(); })
      .def_property_readonly("component_count", [](const PyMap& pm) { return pm.map.component_count(); })
      .def_property_readonly("keyframes", [](const PyMap& pm) { return pm.map.keyframes(); })
      .def(
          "is_new_keyframe",
          [](const PyMap& pm, const std::vector<double>& p) {
            if (p.size() != 3) throw std::invalid_argument("position: expected 3 coordinates");
            return pm.map.is_new_keyframe(Eigen::Vector3d(p[0], p[1], p[2]));
          },
          py::arg("position"), "Whether a scan from this position lies outside every keyframe's box (Sec. IV-B).")
      .def(
          "_submap",
          [](const PyMap& pm, const std::vector<double>& lo, const std::vector<double>& hi,
             std::shared_ptr<rt::Runtime> runtime) {
            const Box box = make_box(lo, hi);
            Submap s;
            {
              py::gil_scoped_release release;
              s = pm.map.submap(runtime_or_default(runtime), std::span<const Box>(&box, 1));
            }
            py::list out;
            for (const auto& k : s.keyframes)
              out.append(py::make_tuple(k.keyframe_index, k.id, py::cast(k.occupied), py::cast(k.free),
                                        py::array_t<std::uint32_t>(static_cast<py::ssize_t>(k.occupied_index.size()), k.occupied_index.data()),
                                        py::array_t<std::uint32_t>(static_cast<py::ssize_t>(k.free_index.size()), k.free_index.data())));
            return out;
          },
          py::arg("min"), py::arg("max"), py::arg("runtime"));

  m.def(
      "load_map", [](const std::string& path) { return link::load_map(path); }, py::arg("path"),
      "The keyframes of a .gmmx map file (link format), as a list.");
  m.def(
      "save_map", [](const std::string& path, const std::vector<Keyframe>& keyframes) { link::save_map(path, keyframes); },
      py::arg("path"), py::arg("keyframes"), "Writes keyframes as a .gmmx map file (link format).");
  m.def(
      "encode_keyframe", [](const Keyframe& k) {
        const auto bytes = link::encode_keyframe(k);
        return py::bytes(reinterpret_cast<const char*>(bytes.data()), bytes.size());
      },
      py::arg("keyframe"), "One link message holding the keyframe (header, components, CRC).");
  m.def(
      "decode_keyframe", [](const py::bytes& b) {
        const std::string s = b;
        return link::decode_keyframe(std::span<const std::uint8_t>(reinterpret_cast<const std::uint8_t*>(s.data()), s.size()));
      },
      py::arg("message"), "The keyframe of one link message; raises RuntimeError (gmmx.LinkError's message) if it is invalid.");

  m.def(
      "sample",
      [](const Gmm& g, std::size_t n, std::uint64_t seed, std::shared_ptr<rt::Runtime> runtime) {
        Points p;
        {
          py::gil_scoped_release release;
          p = sample_gmm(runtime_or_default(runtime), g, n, seed);
        }
        return from_points(p);
      },
      py::arg("gmm"), py::arg("n"), py::arg("seed") = 0, py::arg("runtime") = nullptr,
      "n points drawn from the mixture (counts per component by support-proportional apportionment, Philox "
      "stream of the seed), shape (n, 3), float32.");

  py::class_<Occupancy>(m, "Occupancy", "A reconstructed box of the map: a dense log-odds grid.")
      .def_property_readonly("log_odds", [](py::object self) { return grid_array(self.cast<const Occupancy&>(), self, false); },
                             "Log-odds per cell, shape (nx, ny, nz), float32, a view (meaningful where observed).")
      .def_property_readonly("observed", [](py::object self) { return grid_array(self.cast<const Occupancy&>(), self, true); },
                             "1 where the cell was observed, shape (nx, ny, nz), uint8, a view.")
      .def_property_readonly("origin", [](const Occupancy& o) {
        const auto& s = o.grid.spec();
        return std::vector<float>{s.origin_m.x(), s.origin_m.y(), s.origin_m.z()};
      }, "World position of the min corner of cell (0, 0, 0), metres.")
      .def_property_readonly("resolution", [](const Occupancy& o) { return o.grid.spec().resolution_m; }, "Cell edge, metres.")
      .def_property_readonly("occupied_threshold_log_odds", [](const Occupancy& o) { return o.grid.occupied_threshold_log_odds(); })
      .def_property_readonly("samples", [](const Occupancy& o) { return o.stats.samples_occupied + o.stats.samples_free; },
                             "Samples drawn from the GMMs for this reconstruction.")
      .def(
          "write_octomap",
          [](const Occupancy& o, const std::string& path) { return write_octomap(path, o.grid.view(), o.grid.sensor()); },
          py::arg("path"), "Writes the known cells as an OctoMap .ot (log-odds) or .bt file; returns the leaves written.");

  m.def(
      "_reconstruct",
      [](const PyMap& pm, const std::vector<double>& lo, const std::vector<double>& hi, float resolution,
         const std::string& options_json, std::shared_ptr<rt::Runtime> runtime) {
        const Box box = make_box(lo, hi);
        LocalGridConfig gc;
        gc.resolution_m = resolution;
        const auto opts = config_from<ReconstructionOptions>(options_json, "options");
        auto o = std::make_unique<Occupancy>(Occupancy{LocalGrid::covering(box, gc, pm.sensor), {}});
        py::gil_scoped_release release;
        o->stats = reconstruct_region(runtime_or_default(runtime), pm.map, o->grid, opts);
        return o;
      },
      py::arg("map"), py::arg("min"), py::arg("max"), py::arg("resolution"), py::arg("options_json"), py::arg("runtime"));

  m.def(
      "_simulate_scan",
      [](const std::string& world, const std::optional<DoubleArray>& pose, int start, std::uint64_t seed,
         const std::string& lidar_json, std::shared_ptr<rt::Runtime> runtime) {
        auto lidar_cfg = config_from<sim::LidarConfig>(lidar_json, "lidar");
        lidar_cfg.seed = seed;
        Frame frame;
        Pose T = to_pose(pose);
        {
          py::gil_scoped_release release;
          const sim::World w = sim::load_world(world, seed);
          if (!pose) {
            if (start < 0 || static_cast<std::size_t>(start) >= w.starts.size())
              throw std::invalid_argument("start: world " + w.name + " has " + std::to_string(w.starts.size()) + " start poses");
            T = w.starts[static_cast<std::size_t>(start)].pose();
          }
          const sim::RayCaster caster(w.mesh);
          frame = sim::Lidar(lidar_cfg).scan(caster, T, 0.0, 0, &runtime_or_default(runtime).threads());
        }
        return py::make_tuple(from_points(frame.points), from_pose(frame.T_W_S));
      },
      py::arg("world"), py::arg("pose"), py::arg("start"), py::arg("seed"), py::arg("lidar_json"), py::arg("runtime"));

  m.def(
      "_explore",
      [](const std::string& world_name, int start, const std::string& config_json, const std::string& out,
         std::shared_ptr<rt::Runtime> runtime) {
        const auto cfg = config_from<explore::ExplorerConfig>(config_json, "config");
        py::gil_scoped_release release;
        const sim::World world = sim::load_world(world_name, cfg.seed);
        if (start < 0 || static_cast<std::size_t>(start) >= world.starts.size())
          throw std::invalid_argument("start: world " + world.name + " has " + std::to_string(world.starts.size()) + " start poses");
        explore::ExplorerConfig c = cfg;
        c.start_index = start;
        explore::Explorer explorer(runtime_or_default(runtime), world, world.starts[static_cast<std::size_t>(start)], c);
        std::unique_ptr<RunRecorder> recorder;
        if (!out.empty()) recorder = std::make_unique<RunRecorder>(out);
        const RunSummary summary = explorer.run(recorder.get());
        return to_json(summary).dump();
      },
      py::arg("world"), py::arg("start"), py::arg("config_json"), py::arg("out"), py::arg("runtime"));

  m.def("_default_config", [](const std::string& which) -> std::string {
    if (which == "fit") return config::to_json(config::FitConfig{}).dump();
    if (which == "explore") return config::to_json(explore::ExplorerConfig{}).dump();
    if (which == "onboard") return config::to_json(onboard::OnboardConfig{}).dump();
    if (which == "lidar") return config::to_json(sim::LidarConfig{}).dump();
    if (which == "reconstruction") return config::to_json(ReconstructionOptions{}).dump();
    throw std::invalid_argument("unknown config \"" + which + "\" (fit, explore, onboard, lidar, reconstruction)");
  });

  m.def("read_point_cloud", [](const std::string& path) { return from_points(io::read_point_cloud(path).points); },
        py::arg("path"), "The points of a .pcd, .ply, .xyz/.txt or KITTI .bin file (non-finite rows dropped), (N, 3) float32.");

  m.def("_build_info", [] {
    const rt::BuildInfo& b = rt::build_info();
    py::dict d;
    d["version"] = std::string(b.version);
    d["git_describe"] = std::string(b.git_describe);
    d["build_type"] = std::string(b.build_type);
    d["arch"] = std::string(b.arch);
    d["compiled_isas"] = b.compiled_isas;
    d["isa"] = b.active_isa;
    d["isa_simd"] = b.active_simd;
    d["native"] = b.native;
    d["opencl"] = b.opencl;
    d["cpu_features"] = rt::cpu_features();
    return d;
  });
  m.attr("__version__") = std::string(gmmx::version());
}
