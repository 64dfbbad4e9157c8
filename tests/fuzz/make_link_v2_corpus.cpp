// Writes the seed corpus of fuzz_link_v2 (tests/fuzz/corpus/link_v2/): v2 keyframe messages from the
// real encoder (a range-coded stream cannot be written by hand), each exercising another branch:
// empty mixtures, one component, default, fine and floored steps, thin and rotated covariances.
//   build/fuzz/make_link_v2_corpus tests/fuzz/corpus/link_v2
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "pipeline/map/link.h"

namespace {

gmmx::Keyframe keyframe(int mo, int mf, std::uint64_t id) {
  gmmx::Keyframe k;
  k.id = id;
  k.t = 12.5 * static_cast<double>(id);
  k.T_W_S.translate(Eigen::Vector3d(3.0, -2.0, 1.0));
  k.T_W_S.rotate(Eigen::AngleAxisd(0.3 * static_cast<double>(id), Eigen::Vector3d::UnitZ()));
  for (gmmx::Gmm* g : {&k.occupied, &k.free}) {
    const int m = g == &k.occupied ? mo : mf;
    for (int i = 0; i < m; ++i) {
      const double a = 0.7 * i, thin = 0.01 + 0.02 * (i % 3);
      const Eigen::Matrix3d R = Eigen::AngleAxisd(a, Eigen::Vector3d(1.0, 0.5, 0.2).normalized()).toRotationMatrix();
      const Eigen::Matrix3d S = R * Eigen::Vector3d(0.3, 0.1, thin * thin).asDiagonal() * R.transpose();
      gmmx::GaussianComponent c{};
      c.set_cov(S.cast<float>());
      c.set_mean(Eigen::Vector3f(3.0f + std::cos(static_cast<float>(a)) * 4.0f, -2.0f + std::sin(static_cast<float>(a)) * 4.0f,
                                 1.0f + 0.1f * static_cast<float>(i % 5)));
      c.weight = 1.0f / static_cast<float>(m);
      g->components.push_back(c);
    }
    g->support = static_cast<std::uint64_t>(m) * 100;
  }
  return k;
}

void put(const std::string& dir, const std::string& name, const std::vector<std::uint8_t>& bytes) {
  const std::string path = dir + "/" + name;
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f || std::fwrite(bytes.data(), 1, bytes.size(), f) != bytes.size() || std::fclose(f) != 0) {
    std::fprintf(stderr, "cannot write %s\n", path.c_str());
    std::exit(1);
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s DIR\n", argv[0]);
    return 2;
  }
  using gmmx::link::encode_keyframe_v2;
  gmmx::link::KeyframeCoding fine;
  fine.occupied = {0.001, 0.01, 0.01, 20};
  fine.free = {0.5, 0.5, 0.5, 4};
  put(argv[1], "empty.msg", encode_keyframe_v2(keyframe(0, 0, 1)));
  put(argv[1], "one.msg", encode_keyframe_v2(keyframe(1, 0, 2)));
  put(argv[1], "default.msg", encode_keyframe_v2(keyframe(20, 10, 3)));
  put(argv[1], "fine.msg", encode_keyframe_v2(keyframe(30, 30, 4), fine));
  gmmx::link::KeyframeCoding floored;  // off-diagonals relative to a floor on the thin sides
  floored.occupied = {0.05, 0.2, 0.2, 8, 0.05};
  floored.free = {0.1, 0.3, 0.3, 6, 0.1};
  put(argv[1], "floor.msg", encode_keyframe_v2(keyframe(40, 20, 5), floored));
  return 0;
}
