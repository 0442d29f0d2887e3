// Discretised peridynamic grain: reference node set and bond families (docs/design.md §3.1).
//
// Node sets: `shells` puts concentric shells at radii (k - 1/2) h, k = 1..n/2, nodes spread by a
// Fibonacci spiral and node volume = shell volume / nodes on the shell, so the surface sits at
// R - h/2 on every direction; `cubic` is the simple cubic lattice x = h (i, j, k), |x| <= R,
// node volume h^3 (the LAMMPS comparison lattice). Nodes are stored in Morton order; families
// are CSR arrays with neighbours sorted by index, so every loop over them has a fixed order.
#pragma once

#include <algorithm>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace mpdem::calibrate::pd {

enum class NodeSet { kShells, kCubic };
enum class Influence { kOne, kInverseLength };  // omega(|xi|) = 1 or 1/|xi| (LAMMPS)

std::string ToString(NodeSet set);
std::string ToString(Influence influence);
std::optional<NodeSet> NodeSetFromString(const std::string& name);
std::optional<Influence> InfluenceFromString(const std::string& name);

struct GrainOptions {
  double radius_m = 5e-4;
  NodeSet node_set = NodeSet::kShells;
  int nodes_across = 24;         // n; h = 2R/n. Even for shells. 24: data/pd/convergence.md
  double horizon_factor = 3.0;   // delta = horizon_factor * h
  Influence influence = Influence::kOne;
  bool partial_volume = false;   // V_j *= (delta + h/2 - |xi|)/h for |xi| > delta - h/2
  double lattice_perturbation = 0.0;  // each coordinate moved by U(-p, p) * h
  bool random_rotation = false;       // rotate the node set by a seeded random rotation
  std::uint64_t seed = 1;

  // Empty when valid, else "field: value ... why".
  std::optional<std::string> Validate() const;
};

struct Grain {
  double radius_m = 0.0;
  double spacing_m = 0.0;        // h
  double horizon_m = 0.0;        // delta
  double surface_radius_m = 0.0; // R for shells (first contact of a plate), 0 when not defined
  Influence influence = Influence::kOne;
  bool partial_volume = false;   // taper V_j near the horizon (see Taper)
  int nodes = 0;
  std::vector<double> position_m;  // [3n] reference positions, interleaved (gathered per bond)
  std::vector<double> volume_m3;   // [n]
  // Families (CSR). bond b of node i: b in [offset[i], offset[i+1]).
  std::vector<std::int64_t> offset;     // [n + 1]
  std::vector<std::int32_t> neighbor;   // [bonds]
  std::vector<double> bond_length_m;    // [bonds] |xi|
  std::vector<double> weighted_volume;  // [n] m_i = sum_j omega |xi|^2 taper V_j
  // The bond weight omega(|xi|) taper(|xi|) V_j is not stored: it follows from |xi| and the
  // node volume, which keeps the force evaluation at 20 bytes per bond.

  std::int64_t bonds() const { return static_cast<std::int64_t>(neighbor.size()); }
  double Omega(double length_m) const {
    return influence == Influence::kOne ? 1.0 : 1.0 / length_m;
  }
  // Partial-volume factor (docs/design.md §3.1): (delta + h/2 - |xi|)/h for |xi| > delta - h/2,
  // else 1.
  double Taper(double length_m) const {
    if (!partial_volume || length_m <= horizon_m - 0.5 * spacing_m) return 1.0;
    return std::clamp((horizon_m + 0.5 * spacing_m - length_m) / spacing_m, 0.0, 1.0);
  }
  // omega(|xi|) * taper * V_j (m^3 for omega = 1, m^2 for 1/|xi|) of bond b.
  double BondWeight(std::int64_t b) const {
    const double len = bond_length_m[b];
    return Omega(len) * Taper(len) * volume_m3[neighbor[b]];
  }
};

// Builds the sphere of `options` (validated by the caller).
Grain BuildGrain(const GrainOptions& options);

// Builds families for an arbitrary node set (used for the sphere and for test blocks):
// bonds |xi| <= delta (<= delta + h/2 with partial volumes), nodes reordered along a Morton
// curve when `morton_order` is true.
Grain BuildFamilies(std::vector<double> position_m, std::vector<double> volume_m3,
                    double spacing_m, double horizon_m, Influence influence, bool partial_volume,
                    bool morton_order = true);

// Analytic weighted volume of a full horizon, m = 4 pi int_0^delta omega(r) r^4 dr.
double AnalyticWeightedVolume(Influence influence, double horizon_m);

}  // namespace mpdem::calibrate::pd
