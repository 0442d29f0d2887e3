#include "mpdem/calibrate/pd/grain.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <sstream>
#include <unordered_map>

#include "mpdem/engine/error.h"
#include "mpdem/engine/random.h"

namespace mpdem::calibrate::pd {

namespace {

constexpr double kPi = 3.14159265358979323846;

// Spreads bits of a 21-bit integer three apart (Morton interleave).
std::uint64_t Spread3(std::uint64_t v) {
  v &= 0x1FFFFF;
  v = (v | v << 32) & 0x1F00000000FFFFULL;
  v = (v | v << 16) & 0x1F0000FF0000FFULL;
  v = (v | v << 8) & 0x100F00F00F00F00FULL;
  v = (v | v << 4) & 0x10C30C30C30C30C3ULL;
  v = (v | v << 2) & 0x1249249249249249ULL;
  return v;
}

// Uniformly distributed random rotation (Shoemake's quaternion method) from our own RNG.
std::array<double, 9> RandomRotation(std::uint64_t seed) {
  Random rng(seed, 0x524F54ULL);
  const double u1 = rng.Uniform(), u2 = rng.Uniform(), u3 = rng.Uniform();
  const double a = std::sqrt(1 - u1), b = std::sqrt(u1);
  const double w = a * std::sin(2 * kPi * u2), x = a * std::cos(2 * kPi * u2);
  const double y = b * std::sin(2 * kPi * u3), z = b * std::cos(2 * kPi * u3);
  return {1 - 2 * (y * y + z * z), 2 * (x * y - z * w),     2 * (x * z + y * w),
          2 * (x * y + z * w),     1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
          2 * (x * z - y * w),     2 * (y * z + x * w),     1 - 2 * (x * x + y * y)};
}

}  // namespace

std::string ToString(NodeSet set) { return set == NodeSet::kShells ? "shells" : "cubic"; }
std::string ToString(Influence influence) {
  return influence == Influence::kOne ? "one" : "inverse_length";
}
std::optional<NodeSet> NodeSetFromString(const std::string& name) {
  if (name == "shells") return NodeSet::kShells;
  if (name == "cubic") return NodeSet::kCubic;
  return std::nullopt;
}
std::optional<Influence> InfluenceFromString(const std::string& name) {
  if (name == "one") return Influence::kOne;
  if (name == "inverse_length") return Influence::kInverseLength;
  return std::nullopt;
}

std::optional<std::string> GrainOptions::Validate() const {
  std::ostringstream m;
  if (!(radius_m > 0) || !std::isfinite(radius_m))
    m << "radius_m: " << radius_m << " must be a positive finite length";
  else if (nodes_across < 4)
    m << "nodes_across: " << nodes_across << " must be >= 4";
  else if (node_set == NodeSet::kShells && nodes_across % 2 != 0)
    m << "nodes_across: " << nodes_across << " must be even for node_set \"shells\" (n/2 shells)";
  else if (!(horizon_factor >= 1.0) || !(horizon_factor <= 6.0))
    m << "horizon_factor: " << horizon_factor << " must be in [1, 6] (delta = factor * h)";
  else if (!(lattice_perturbation >= 0.0) || !(lattice_perturbation < 0.5))
    m << "lattice_perturbation: " << lattice_perturbation
      << " must be in [0, 0.5) (fraction of the spacing)";
  else
    return std::nullopt;
  return m.str();
}

double AnalyticWeightedVolume(Influence influence, double horizon_m) {
  // m = 4 pi int_0^delta omega r^4 dr: 4 pi delta^5 / 5 for omega = 1, pi delta^4 for 1/r.
  return influence == Influence::kOne ? 4.0 * kPi * std::pow(horizon_m, 5) / 5.0
                                      : kPi * std::pow(horizon_m, 4);
}

Grain BuildFamilies(std::vector<double> position_m, std::vector<double> volume_m3,
                    double spacing_m, double horizon_m, Influence influence, bool partial_volume,
                    bool morton_order) {
  const int n = static_cast<int>(volume_m3.size());
  MPDEM_ASSERT(position_m.size() == 3 * volume_m3.size(), "positions must be [3n]");
  Grain g;
  g.spacing_m = spacing_m;
  g.horizon_m = horizon_m;
  g.influence = influence;
  g.partial_volume = partial_volume;
  g.nodes = n;

  double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
  for (int i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) {
      lo[c] = std::min(lo[c], position_m[3 * i + c]);
      hi[c] = std::max(hi[c], position_m[3 * i + c]);
    }

  // Morton order of the reference positions: neighbours in space are near in memory, so the
  // gathers of the bond loop hit cache.
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  if (morton_order) {
    std::vector<std::uint64_t> code(n);
    const double span = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1e-300});
    for (int i = 0; i < n; ++i) {
      std::uint64_t q[3];
      for (int c = 0; c < 3; ++c)
        q[c] = static_cast<std::uint64_t>((position_m[3 * i + c] - lo[c]) / span * 2097151.0);
      code[i] = Spread3(q[0]) | Spread3(q[1]) << 1 | Spread3(q[2]) << 2;
    }
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return code[a] < code[b]; });
  }
  g.position_m.resize(3 * n);
  g.volume_m3.resize(n);
  for (int k = 0; k < n; ++k) {
    for (int c = 0; c < 3; ++c) g.position_m[3 * k + c] = position_m[3 * order[k] + c];
    g.volume_m3[k] = volume_m3[order[k]];
  }

  // Cell list with cells of the bond cutoff; a tiny relative tolerance keeps lattice bonds of
  // length exactly delta (e.g. (3,0,0) h for delta = 3h) whatever the rounding.
  const double cutoff = (partial_volume ? horizon_m + 0.5 * spacing_m : horizon_m) * (1 + 1e-9);
  const double cutoff2 = cutoff * cutoff;
  int dims[3];
  for (int c = 0; c < 3; ++c) dims[c] = std::max(1, static_cast<int>((hi[c] - lo[c]) / cutoff) + 1);
  auto cell_of = [&](const double* x, int c) {
    return std::min(dims[c] - 1, static_cast<int>((x[c] - lo[c]) / cutoff));
  };
  const std::int64_t cells = static_cast<std::int64_t>(dims[0]) * dims[1] * dims[2];
  std::vector<std::int64_t> cell_start(cells + 1, 0);
  std::vector<int> cell_node(n);
  std::vector<std::int64_t> node_cell(n);
  for (int i = 0; i < n; ++i) {
    const double* x = &g.position_m[3 * i];
    node_cell[i] = (static_cast<std::int64_t>(cell_of(x, 2)) * dims[1] + cell_of(x, 1)) * dims[0] +
                   cell_of(x, 0);
    ++cell_start[node_cell[i] + 1];
  }
  for (std::int64_t c = 0; c < cells; ++c) cell_start[c + 1] += cell_start[c];
  {
    std::vector<std::int64_t> fill(cell_start.begin(), cell_start.end() - 1);
    for (int i = 0; i < n; ++i) cell_node[fill[node_cell[i]]++] = i;
  }

  std::vector<std::vector<std::int32_t>> family(n);
#pragma omp parallel for schedule(static)
  for (int i = 0; i < n; ++i) {
    const double* xi = &g.position_m[3 * i];
    const int ci[3] = {cell_of(xi, 0), cell_of(xi, 1), cell_of(xi, 2)};
    auto& fam = family[i];
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int cx = ci[0] + dx, cy = ci[1] + dy, cz = ci[2] + dz;
          if (cx < 0 || cy < 0 || cz < 0 || cx >= dims[0] || cy >= dims[1] || cz >= dims[2])
            continue;
          const std::int64_t c = (static_cast<std::int64_t>(cz) * dims[1] + cy) * dims[0] + cx;
          for (std::int64_t k = cell_start[c]; k < cell_start[c + 1]; ++k) {
            const int j = cell_node[k];
            if (j == i) continue;
            const double* xj = &g.position_m[3 * j];
            const double r2 = (xj[0] - xi[0]) * (xj[0] - xi[0]) + (xj[1] - xi[1]) * (xj[1] - xi[1]) +
                              (xj[2] - xi[2]) * (xj[2] - xi[2]);
            if (r2 <= cutoff2) fam.push_back(j);
          }
        }
    std::sort(fam.begin(), fam.end());
  }

  g.offset.assign(n + 1, 0);
  for (int i = 0; i < n; ++i) g.offset[i + 1] = g.offset[i] + static_cast<std::int64_t>(family[i].size());
  const std::int64_t bonds = g.offset[n];
  MPDEM_ASSERT(bonds < (std::int64_t{1} << 40), "bond count out of range");
  g.neighbor.resize(bonds);
  g.bond_length_m.resize(bonds);
  g.weighted_volume.assign(n, 0.0);
#pragma omp parallel for schedule(static)
  for (int i = 0; i < n; ++i) {
    const double* xi = &g.position_m[3 * i];
    double m = 0.0;
    std::int64_t b = g.offset[i];
    for (const int j : family[i]) {
      const double* xj = &g.position_m[3 * j];
      const double len = std::sqrt((xj[0] - xi[0]) * (xj[0] - xi[0]) +
                                   (xj[1] - xi[1]) * (xj[1] - xi[1]) +
                                   (xj[2] - xi[2]) * (xj[2] - xi[2]));
      g.neighbor[b] = j;
      g.bond_length_m[b] = len;
      m += g.BondWeight(b) * len * len;
      ++b;
    }
    g.weighted_volume[i] = m;
  }
  return g;
}

Grain BuildGrain(const GrainOptions& o) {
  const double R = o.radius_m;
  const double h = 2.0 * R / o.nodes_across;
  std::vector<double> x, v;
  if (o.node_set == NodeSet::kCubic) {
    // Lattice points h (i, j, k) with |x| <= R (integer test, so the set is exact).
    const int half = o.nodes_across / 2 + 1;
    const double lim = 0.25 * o.nodes_across * o.nodes_across * (1 + 1e-12);
    for (int k = -half; k <= half; ++k)
      for (int j = -half; j <= half; ++j)
        for (int i = -half; i <= half; ++i) {
          if (i * i + j * j + k * k > lim) continue;
          x.insert(x.end(), {i * h, j * h, k * h});
          v.push_back(h * h * h);
        }
  } else {
    // Shell k between radii (k-1)h and kh, nodes on radius (k - 1/2) h; the count makes the
    // node volume close to h^3. A Fibonacci spiral spreads them; each shell's spiral is turned
    // by a different angle so that the shells' poles do not line up.
    const double golden = kPi * (3.0 - std::sqrt(5.0));
    for (int k = 1; k <= o.nodes_across / 2; ++k) {
      const double shell_volume = 4.0 / 3.0 * kPi * (std::pow(k * h, 3) - std::pow((k - 1) * h, 3));
      const int count = std::max(1, static_cast<int>(std::lround(shell_volume / (h * h * h))));
      const double r = (k - 0.5) * h;
      for (int p = 0; p < count; ++p) {
        const double z = 1.0 - (2.0 * p + 1.0) / count;
        const double s = std::sqrt(std::max(0.0, 1.0 - z * z));
        const double phi = golden * p + 0.7 * k;
        x.insert(x.end(), {r * s * std::cos(phi), r * s * std::sin(phi), r * z});
        v.push_back(shell_volume / count);
      }
    }
  }
  const int n = static_cast<int>(v.size());
  if (o.random_rotation) {
    const auto q = RandomRotation(o.seed);
    for (int i = 0; i < n; ++i) {
      const double a = x[3 * i], b = x[3 * i + 1], c = x[3 * i + 2];
      for (int r = 0; r < 3; ++r) x[3 * i + r] = q[3 * r] * a + q[3 * r + 1] * b + q[3 * r + 2] * c;
    }
  }
  if (o.lattice_perturbation > 0) {
    // One stream per node (in generation order), so the perturbation is independent of threads.
    for (int i = 0; i < n; ++i) {
      Random rng(o.seed, static_cast<std::uint64_t>(i) + 1);
      for (int c = 0; c < 3; ++c) x[3 * i + c] += o.lattice_perturbation * h * rng.Uniform(-1.0, 1.0);
    }
  }
  Grain g = BuildFamilies(std::move(x), std::move(v), h, o.horizon_factor * h, o.influence,
                          o.partial_volume);
  g.radius_m = R;
  g.surface_radius_m = o.node_set == NodeSet::kShells ? R : 0.0;
  return g;
}

}  // namespace mpdem::calibrate::pd
