// Sampling GMMs: see gmm_sampling.h.
#include "pipeline/map/gmm_sampling.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

#include "runtime/gmm_sample.h"

namespace gmmx {

std::vector<std::uint32_t> apportion(std::span<const double> masses, std::size_t total) {
  if (total > 0xffffffffu) throw std::invalid_argument("apportion: more than 2^32 - 1 samples");
  double sum = 0.0;
  for (double m : masses) {
    if (!std::isfinite(m) || m < 0.0) throw std::invalid_argument("apportion: masses must be finite and non-negative");
    sum += m;
  }
  std::vector<std::uint32_t> counts(masses.size(), 0);
  if (total == 0) return counts;
  if (!(sum > 0.0)) throw std::invalid_argument("apportion: " + std::to_string(total) + " samples over zero total mass");
  std::vector<double> remainder(masses.size());
  std::size_t assigned = 0;
  for (std::size_t i = 0; i < masses.size(); ++i) {
    const double quota = static_cast<double>(total) * masses[i] / sum;
    const double fl = std::floor(quota);
    counts[i] = static_cast<std::uint32_t>(fl);
    remainder[i] = quota - fl;
    assigned += counts[i];
  }
  // Rounding of the quotas can leave assigned a little off total in either direction.
  std::vector<std::size_t> order(masses.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return remainder[a] > remainder[b]; });
  for (std::size_t k = 0; assigned < total; k = (k + 1) % order.size()) {
    if (masses[order[k]] > 0.0) {
      ++counts[order[k]];
      ++assigned;
    }
  }
  for (std::size_t k = order.size(); assigned > total;) {
    k = (k == 0 ? order.size() : k) - 1;
    if (counts[order[k]] > 0) {
      --counts[order[k]];
      --assigned;
    }
  }
  return counts;
}

std::vector<std::uint32_t> support_proportional_counts(const Gmm& gmm, std::size_t total) {
  std::vector<double> masses;
  masses.reserve(gmm.size());
  for (const auto& c : gmm.components) masses.push_back(c.weight);
  return apportion(masses, total);
}

SamplePlan plan_samples(std::span<const SampleSource> sources, std::span<const std::vector<std::uint32_t>> counts) {
  if (counts.size() != sources.size()) throw std::invalid_argument("sample_gmms: one count vector per source needed");
  SamplePlan plan;
  plan.offsets.push_back(0);
  plan.source_offsets.push_back(0);
  std::uint64_t n = 0;
  for (std::size_t s = 0; s < sources.size(); ++s) {
    const Gmm* g = sources[s].gmm;
    if (!g) throw std::invalid_argument("sample_gmms: null mixture");
    if (counts[s].size() != g->size())
      throw std::invalid_argument("sample_gmms: source " + std::to_string(s) + " has " + std::to_string(g->size()) +
                                  " components but " + std::to_string(counts[s].size()) + " counts");
    for (std::size_t m = 0; m < g->size(); ++m) {
      if (counts[s][m] == 0) continue;  // no factor needed (and a degenerate unused component is fine)
      rt::append_sample_factors(g->components[m].mean, g->components[m].cov, plan.factors);
      plan.keys.push_back((sources[s].stream << 32) | static_cast<std::uint64_t>(m));
      n += counts[s][m];
      if (n > 0xffffffffu) throw std::invalid_argument("sample_gmms: more than 2^32 - 1 samples");
      plan.offsets.push_back(static_cast<std::uint32_t>(n));
      plan.source_of.push_back(static_cast<std::uint32_t>(s));
    }
    plan.source_offsets.push_back(static_cast<std::uint32_t>(n));
  }
  return plan;
}

SampleSet sample_gmms_with_counts(rt::Runtime& runtime, std::span<const SampleSource> sources,
                                  std::span<const std::vector<std::uint32_t>> counts, std::uint64_t seed) {
  SamplePlan plan = plan_samples(sources, counts);
  SampleSet set;
  const std::size_t n = plan.offsets.back();
  set.points.resize(3, static_cast<Eigen::Index>(n));
  rt::gmm_sample(runtime, plan.batch(seed), std::span<float>(set.points.data(), 3 * n));
  set.offsets = std::move(plan.source_offsets);
  return set;
}

SampleSet sample_gmms(rt::Runtime& runtime, std::span<const SampleSource> sources, std::size_t total, std::uint64_t seed,
                      double sample_ratio) {
  std::vector<double> masses;
  double support = 0.0;
  for (const auto& s : sources) {
    if (!s.gmm) throw std::invalid_argument("sample_gmms: null mixture");
    for (const auto& c : s.gmm->components) masses.push_back(static_cast<double>(c.weight) * static_cast<double>(s.gmm->support));
    support += static_cast<double>(s.gmm->support);
  }
  if (total == 0) {
    if (!std::isfinite(sample_ratio) || sample_ratio < 0.0) throw std::invalid_argument("sample_gmms: sample_ratio must be >= 0");
    total = static_cast<std::size_t>(std::llround(support * sample_ratio));
  }
  std::vector<std::uint32_t> flat = masses.empty() ? std::vector<std::uint32_t>{} : apportion(masses, total);
  if (masses.empty() && total > 0) throw std::invalid_argument("sample_gmms: samples requested from no components");
  std::vector<std::vector<std::uint32_t>> counts(sources.size());
  std::size_t k = 0;
  for (std::size_t s = 0; s < sources.size(); ++s) {
    counts[s].assign(flat.begin() + static_cast<std::ptrdiff_t>(k), flat.begin() + static_cast<std::ptrdiff_t>(k + sources[s].gmm->size()));
    k += sources[s].gmm->size();
  }
  return sample_gmms_with_counts(runtime, sources, counts, seed);
}

Points sample_gmm(rt::Runtime& runtime, const Gmm& gmm, std::size_t total, std::uint64_t seed, std::uint64_t stream) {
  const std::vector<std::vector<std::uint32_t>> counts{support_proportional_counts(gmm, total)};
  const SampleSource src{&gmm, stream};
  return sample_gmms_with_counts(runtime, std::span<const SampleSource>(&src, 1), counts, seed).points;
}

}  // namespace gmmx
