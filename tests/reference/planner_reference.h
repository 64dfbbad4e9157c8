#pragma once
// Plain, slow, obviously correct double-precision references of the planner's pieces
// (pipeline/planner/, kernels/csqmi.h): brute-force distance transforms, frontiers, a Bellman-Ford
// geodesic field, and CSQMI three ways.

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "pipeline/map/grid_view.h"
#include "pipeline/types.h"

namespace gmmx::reference {

/// Squared distance (cells^2) from every cell to the nearest site by checking every site; +inf
/// without sites.
std::vector<double> squared_distance_brute(const std::vector<std::uint8_t>& sites, const Eigen::Vector3i& dims);

/// Frontier cells by definition: known free (log-odds <= threshold), an unknown in-grid 6-neighbour,
/// centre inside bounds.
std::vector<std::uint8_t> frontier_mask_brute(const GridView& grid, const Box& bounds);

/// Geodesic distance (m) from free site cells through free cells with 26-neighbour steps of
/// res * sqrt(1|2|3), by Bellman-Ford relaxation sweeps until nothing changes; +inf elsewhere.
std::vector<double> geodesic_bellman_ford(const GridView& grid, const std::vector<std::uint8_t>& sites);

/// The closed form of the issue, term by term, O(n^2), no truncation, no scaling:
/// I = log(N(0,2s^2) sum_l w_l) + log(C sum_j sum_l p(e_j) p(e_l) N(mu_j - mu_l, 2s^2))
///     - 2 log(sum_j sum_l p(e_j) w_l N(mu_j - mu_l, 2s^2)), e_0 (no hit) at r_max.
/// o: occupancy of cells 1..n along the beam, mu: their ranges.
double csqmi_closed_form(const std::vector<double>& o, const std::vector<double>& mu, double r_max, double sigma);

/// Cauchy-Schwarz quadratic mutual information I_CS(M; Z) = log( (int sum_m p(m,z)^2 dz)
/// (sum_m p(m)^2 int p(z)^2 dz) / (int sum_m p(m) p(z) p(m,z) dz)^2 ) by enumerating all 2^n
/// occupancy configurations m of independent cells, with z | m ~ N(mu_first occupied, s^2) or
/// N(r_max, s^2) when no cell is occupied, integrated over z with composite Simpson. n <= 16.
double csqmi_enumerated(const std::vector<double>& o, const std::vector<double>& mu, double r_max, double sigma);

}  // namespace gmmx::reference
