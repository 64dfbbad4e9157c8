#include "pipeline/sim/file_source.h"

#include "pipeline/io/text_fields.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string_view>

namespace gmmx::sim {
namespace {

namespace fs = std::filesystem;
using io::FormatError;

[[noreturn]] void fail(const std::string& file, const std::string& what) { throw FormatError(file + ": " + what); }

/// A finite number filling the whole field (pose files and times have no NaN).
bool parse_double(std::string_view s, double* v) { return io::parse_double(s, v) && std::isfinite(*v); }

void check_translation(const Pose& T, const std::string& name, const std::string& where) {
  for (int a = 0; a < 3; ++a)
    if (!io::is_coordinate(T.translation()[a]))
      fail(name, where + "translation beyond +-" + io::short_number(io::input_limits().max_coordinate_m) +
                     " m (the input limit max_coordinate_m)");
}

/// Calls fn(line_no, fields) for every non-blank, non-comment line.
template <class F>
void for_each_line(const std::string& data, F&& fn) {
  io::LineReader lines(data);
  std::string_view line;
  while (lines.next(&line)) {
    const auto tok = io::split_fields(io::strip_comment(line), /*commas=*/true);
    if (!tok.empty()) fn(lines.line_no(), tok);
  }
}

bool has_cloud_extension(const fs::path& p) {
  try {
    io::format_from_path(p.string());
    return true;
  } catch (const FormatError&) {
    return false;
  }
}

}  // namespace

PoseFormat parse_pose_format(std::string_view text) {
  if (text == "auto") return PoseFormat::Auto;
  if (text == "kitti") return PoseFormat::Kitti;
  if (text == "tum") return PoseFormat::Tum;
  throw std::invalid_argument("pose format must be auto, kitti or tum, got '" + io::printable(text) + "'");
}

std::vector<StampedPose> parse_poses(const std::string& data, const std::string& name, const PoseFileOptions& opt) {
  if (!(opt.rate_hz > 0.0) || !(opt.rotation_tolerance > 0.0))
    throw std::invalid_argument("PoseFileOptions: rate_hz and rotation_tolerance must be positive");
  std::vector<StampedPose> out;
  PoseFormat fmt = opt.format;
  for_each_line(data, [&](std::size_t line_no, const std::vector<std::string_view>& tok) {
    const std::string where = "line " + std::to_string(line_no) + ": ";
    if (fmt == PoseFormat::Auto) {
      if (tok.size() == 12) fmt = PoseFormat::Kitti;
      else if (tok.size() == 8) fmt = PoseFormat::Tum;
      else
        fail(name, where + std::to_string(tok.size()) +
                       " numbers; expected 12 (KITTI: 3x4 row-major [R|t]) or 8 (TUM: t x y z qx qy qz qw)");
    }
    const std::size_t want = fmt == PoseFormat::Kitti ? 12 : 8;
    if (tok.size() != want)
      fail(name, where + std::to_string(tok.size()) + " numbers, expected " + std::to_string(want) +
                     (fmt == PoseFormat::Kitti ? " (KITTI: 3x4 row-major [R|t])" : " (TUM: t x y z qx qy qz qw)"));
    double v[12];
    for (std::size_t i = 0; i < want; ++i)
      if (!parse_double(tok[i], &v[i]))
        fail(name, where + "field " + std::to_string(i + 1) + " '" + io::printable(tok[i]) + "' is not a finite number");
    StampedPose p;
    if (fmt == PoseFormat::Kitti) {
      Eigen::Matrix3d R;
      R << v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10];
      const double err = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
      if (err > opt.rotation_tolerance || R.determinant() < 0.0)
        fail(name, where + "the 3x3 block is not a rotation (|R^T R - I| = " + std::to_string(err) +
                       ", det = " + std::to_string(R.determinant()) + ")");
      // Re-orthonormalise the rounding the text left (nearest rotation via the SVD).
      const Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
      p.T_W_S.linear() = svd.matrixU() * svd.matrixV().transpose();
      p.T_W_S.translation() << v[3], v[7], v[11];
      check_translation(p.T_W_S, name, where);
      p.t_s = static_cast<double>(out.size()) / opt.rate_hz;
    } else {
      Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);  // w, x, y, z
      if (std::abs(q.norm() - 1.0) > opt.rotation_tolerance)
        fail(name, where + "quaternion norm " + std::to_string(q.norm()) + " is not 1");
      q.normalize();
      p.T_W_S.linear() = q.toRotationMatrix();
      p.T_W_S.translation() << v[1], v[2], v[3];
      check_translation(p.T_W_S, name, where);
      p.t_s = v[0];
      if (!out.empty() && p.t_s < out.back().t_s)
        fail(name, where + "time " + std::to_string(p.t_s) + " is before the previous line's " +
                       std::to_string(out.back().t_s));
    }
    out.push_back(p);
  });
  if (out.empty()) fail(name, "no poses");
  if (fmt == PoseFormat::Kitti && !opt.times_path.empty()) {
    std::vector<double> times;
    const std::string tdata = io::read_file_bytes(opt.times_path);
    for_each_line(tdata, [&](std::size_t line_no, const std::vector<std::string_view>& tok) {
      double t = 0.0;
      if (tok.size() != 1 || !parse_double(tok[0], &t))
        fail(opt.times_path, "line " + std::to_string(line_no) + ": expected one time in seconds");
      if (!times.empty() && t < times.back())
        fail(opt.times_path, "line " + std::to_string(line_no) + ": time goes backwards");
      times.push_back(t);
    });
    if (times.size() != out.size())
      fail(opt.times_path, std::to_string(times.size()) + " times for " + std::to_string(out.size()) + " poses in " + name);
    for (std::size_t i = 0; i < out.size(); ++i) out[i].t_s = times[i];
  }
  return out;
}

std::vector<StampedPose> read_poses(const std::string& path, const PoseFileOptions& options) {
  return parse_poses(io::read_file_bytes(path), path, options);
}

void write_poses(const std::string& path, const std::vector<StampedPose>& poses, PoseFormat format) {
  if (format == PoseFormat::Auto) throw std::invalid_argument("write_poses: choose Kitti or Tum");
  std::string out;
  char buf[64];
  auto num = [&](double v, bool space) {
    const int n = std::snprintf(buf, sizeof(buf), "%.17g", v);
    if (space) out += ' ';
    out.append(buf, static_cast<std::size_t>(n));
  };
  for (const auto& p : poses) {
    const Eigen::Matrix3d R = p.T_W_S.linear();
    const Eigen::Vector3d t = p.T_W_S.translation();
    if (format == PoseFormat::Kitti) {
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) num(R(r, c), r + c > 0);
        num(t[r], true);
      }
    } else {
      const Eigen::Quaterniond q(R);
      num(p.t_s, false);
      for (int k = 0; k < 3; ++k) num(t[k], true);
      num(q.x(), true);
      num(q.y(), true);
      num(q.z(), true);
      num(q.w(), true);
    }
    out += '\n';
  }
  io::write_file_bytes(path, out);
}

std::vector<std::string> list_scans(const std::string& dir_or_list) {
  std::error_code ec;
  std::vector<std::string> files;
  if (fs::is_directory(dir_or_list, ec)) {
    for (const auto& e : fs::directory_iterator(dir_or_list, ec))
      if (e.is_regular_file(ec) && has_cloud_extension(e.path())) files.push_back(e.path().string());
    if (ec) fail(dir_or_list, "cannot list directory (" + ec.message() + ")");
    std::sort(files.begin(), files.end());
    if (files.empty()) fail(dir_or_list, "no point cloud files (.pcd, .ply, .xyz/.txt/.asc/.dat, .bin) in the directory");
    return files;
  }
  const std::string data = io::read_file_bytes(dir_or_list);
  const fs::path base = fs::path(dir_or_list).parent_path();
  io::LineReader lines(data);
  std::string_view text;
  while (lines.next(&text)) {
    const std::size_t line_no = lines.line_no();
    std::string line(io::strip_comment(text));
    while (!line.empty() && std::isspace(static_cast<unsigned char>(line.back()))) line.pop_back();
    std::size_t s = 0;
    while (s < line.size() && std::isspace(static_cast<unsigned char>(line[s]))) ++s;
    line = line.substr(s);
    if (line.empty()) continue;
    fs::path p(line);
    if (p.is_relative()) p = base / p;
    if (!has_cloud_extension(p))
      fail(dir_or_list, "line " + std::to_string(line_no) + ": '" + io::printable(line) + "' is not a point cloud file name");
    if (!fs::is_regular_file(p, ec)) fail(dir_or_list, "line " + std::to_string(line_no) + ": '" + io::printable(p.string()) + "' does not exist");
    files.push_back(p.string());
  }
  if (files.empty()) fail(dir_or_list, "the scan list is empty");
  return files;
}

FileSource::FileSource(const std::string& scans, const std::string& poses, const PoseFileOptions& options)
    : scans_(scans), pose_path_(poses), files_(list_scans(scans)), poses_(read_poses(poses, options)) {
  if (files_.size() != poses_.size())
    fail(poses, std::to_string(poses_.size()) + " poses for " + std::to_string(files_.size()) + " scans in " + scans);
}

std::optional<Frame> FileSource::next() {
  if (k_ >= files_.size()) return std::nullopt;
  io::PointCloud c = io::read_point_cloud(files_[k_]);
  Frame f;
  f.t = poses_[k_].t_s;
  f.T_W_S = poses_[k_].T_W_S;
  f.points = std::move(c.points);
  f.sequence = k_;
  dropped_ += c.dropped_non_finite;
  ++k_;
  return f;
}

std::string FileSource::describe() const {
  return std::to_string(files_.size()) + " scans from " + scans_ + " with poses " + pose_path_;
}

}  // namespace gmmx::sim
