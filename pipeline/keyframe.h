#pragma once
// A keyframe of the GMM map: the occupied and free mixtures of one scan and the sensor pose they
// were observed from (Section IV-B). The link format (pipeline/map/link.h) transmits exactly this.

#include <cstdint>

#include "pipeline/gmm.h"
#include "pipeline/types.h"

namespace gmmx {

struct Keyframe {
  std::uint64_t id = 0;
  double t = 0.0;                 ///< s
  Pose T_W_S = Pose::Identity();  ///< sensor origin and orientation when the scan was taken
  Gmm occupied;                   ///< G, world frame; occupied.support = N_o
  Gmm free;                       ///< F, world frame; free.support = N_f
};

}  // namespace gmmx
