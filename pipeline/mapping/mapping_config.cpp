#include "pipeline/mapping/mapping_config.h"

#include "pipeline/field_check.h"

namespace gmmx::mapping {

void EmConfig::validate(const std::string& path) const {
  const FieldCheck f(path);
  f.integer("max_iter", max_iter, 1);
  f.non_negative("tol", tol);
  f.non_negative("reg_covar", reg_covar);
  f.integer("kmeans_iter", kmeans_iter, 0);
  // 0: no cap. At most 2^32, so that the cap times a window's components cannot overflow.
  f.integer("max_points_per_component", max_points_per_component, 0, std::size_t{1} << 32);
  // seed: every value is valid.
}

void MappingConfig::validate(const std::string& path) const {
  const FieldCheck f(path);
  f.integer("windows", windows, 1);
  f.integer("components", components, 1);
  f.non_negative("min_range_m", min_range_m);
  em.validate(f.key("em"));
}

void validate_with_r_max(const MappingConfig& config, double r_max_m, const std::string& mapping_path) {
  config.validate(mapping_path);
  FieldCheck(mapping_path).in("min_range_m", config.min_range_m, 0.0, {"r_max_m", r_max_m}, "[)");
}

}  // namespace gmmx::mapping
