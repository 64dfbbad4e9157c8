// The novelty filter (link_novelty.h).
#include "pipeline/map/link_novelty.h"

#include "pipeline/field_check.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/Dense>

namespace gmmx::link {

void NoveltyConfig::validate(const std::string& path) const {
  const FieldCheck f(path);
  f.in("max_hellinger", max_hellinger, 0.0, 1.0);
  f.non_negative("overlap_radius_m", overlap_radius_m);
}

double hellinger(const GaussianComponent& a, const GaussianComponent& b) {
  const Eigen::Matrix3d Sa = a.cov_mat().cast<double>(), Sb = b.cov_mat().cast<double>();
  const Eigen::Matrix3d S = 0.5 * (Sa + Sb);
  const Eigen::Vector3d d = (a.mean_vec() - b.mean_vec()).cast<double>();
  const Eigen::LLT<Eigen::Matrix3d> llt(S);
  const double mahalanobis = d.dot(llt.solve(d));
  const double bc = std::pow(Sa.determinant() * Sb.determinant(), 0.25) / std::sqrt(S.determinant()) * std::exp(-mahalanobis / 8.0);
  return std::sqrt(std::max(0.0, 1.0 - bc));
}

NoveltyFilter::NoveltyFilter(const NoveltyConfig& config) : config_(config) { config_.validate(); }

Keyframe NoveltyFilter::filter(const Keyframe& k) {
  Keyframe out = k;
  if (config_.max_hellinger > 0.0) {
    std::vector<const Keyframe*> near;
    for (const auto& s : sent_)
      if ((s.T_W_S.translation() - k.T_W_S.translation()).norm() <= config_.overlap_radius_m) near.push_back(&s);
    for (bool free : {false, true}) {
      const Gmm& in = free ? k.free : k.occupied;
      Gmm& kept = free ? out.free : out.occupied;
      kept.components.clear();
      double mass = 0.0;
      for (const auto& c : in.components) {
        bool explained = false;
        for (const Keyframe* s : near) {
          for (const auto& o : (free ? s->free : s->occupied).components)
            if (hellinger(c, o) < config_.max_hellinger) {
              explained = true;
              break;
            }
          if (explained) break;
        }
        if (explained) {
          ++dropped_;
          continue;
        }
        kept.components.push_back(c);
        mass += static_cast<double>(c.weight);
      }
      if (kept.components.empty()) {
        kept.support = 0;
        continue;
      }
      for (auto& c : kept.components) c.weight = static_cast<float>(static_cast<double>(c.weight) / mass);
      kept.support = std::max<std::uint64_t>(1, static_cast<std::uint64_t>(std::llround(static_cast<double>(in.support) * mass)));
    }
  }
  kept_ += out.occupied.size() + out.free.size();
  sent_.push_back(out);
  return out;
}

}  // namespace gmmx::link
