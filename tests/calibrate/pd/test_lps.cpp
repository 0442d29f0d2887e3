// Closed forms of the linear peridynamic solid (docs/design.md §3.2) and Mitchell plasticity
// (docs/design.md §3.3) at interior nodes of a cubic block: nodes at least 2 delta from every
// face.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <tuple>

#include "lps_block.h"
#include "mpdem/calibrate/pd/lps.h"

namespace mpdem::calibrate::pd {
namespace {

using namespace test_block;

class LpsInfluence : public ::testing::TestWithParam<Influence> {};

TEST_P(LpsInfluence, UniformDilationGivesThreeEpsilonAndBulkEnergy) {
  Block b = MakeBlock(GetParam(), false);
  const double eps = 1e-3;
  LpsKernel kernel(b.grain, Material());
  const auto y = Deform(b.grain, {eps, 0, 0, 0, eps, 0, 0, 0, eps});
  std::vector<double> f(y.size()), w;
  kernel.ComputeForce(y, f, 1);
  kernel.Energies(y, 1, &w);
  ASSERT_GT(b.interior.size(), 20u);
  for (int n : b.interior) {
    EXPECT_NEAR(kernel.theta()[n], 3 * eps, 1e-9 * eps);
    EXPECT_NEAR(w[n], 4.5 * kK * eps * eps, 1e-6 * 4.5 * kK * eps * eps);
    // Interior of a homogeneous deformation: zero net force density.
    const double scale = kK * eps / kH;
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(f[3 * n + c], 0.0, 1e-8 * scale);
  }
}

TEST_P(LpsInfluence, RigidMotionGivesZeroForceEverywhere) {
  Block b = MakeBlock(GetParam(), false);
  LpsKernel kernel(b.grain, Material());
  // Finite rotation of 10 degrees about (1,2,3)/|.| plus a translation of 3 h.
  const double th = 10.0 * 3.14159265358979 / 180, s = std::sin(th), c = std::cos(th);
  const double ax[3] = {1 / std::sqrt(14.0), 2 / std::sqrt(14.0), 3 / std::sqrt(14.0)};
  std::vector<double> y(b.grain.position_m);
  for (int n = 0; n < b.grain.nodes; ++n) {
    const double* p = &b.grain.position_m[3 * n];
    const double dot = ax[0] * p[0] + ax[1] * p[1] + ax[2] * p[2];
    const double cr[3] = {ax[1] * p[2] - ax[2] * p[1], ax[2] * p[0] - ax[0] * p[2], ax[0] * p[1] - ax[1] * p[0]};
    for (int k = 0; k < 3; ++k) y[3 * n + k] = p[k] * c + cr[k] * s + ax[k] * dot * (1 - c) + 3 * kH;
  }
  std::vector<double> f(y.size());
  kernel.ComputeForce(y, f, 1);
  // Scale: the force density of a 1e-3 strain at a surface node.
  const double scale = kK * 1e-3 / kH;
  double worst = 0.0;
  for (double v : f) worst = std::max(worst, std::abs(v));
  EXPECT_LT(worst, 1e-6 * scale);
  const LpsEnergies e = kernel.Energies(y, 1);
  EXPECT_LT(e.strain_J, 1e-20);
}

// Simple shear u = gamma (x . t) n, n perpendicular to t: W = mu gamma^2 / 2 with partial
// volumes, for the shear along the lattice axes and along a diagonal (isotropy).
//
// Why not with the analytic weighted volume: for a homogeneous deformation theta = 0 and
// W_i = (15 mu / 2 m_i) S_i gamma^2 with S_i = sum_j omega (xi.n)^2 (xi.t)^2 / |xi|^2 V_j (linear
// in gamma). On the plain cubic lattice with delta = 3h the fourth moments are anisotropic
// (S_xxxx / 3 S_xxyy = 0.83 for omega = 1), so no scalar m gives mu gamma^2/2 for every
// orientation: the discrete m gives 1.110 (axes) / 0.835 (diagonal) x classical (the
// prototype's "W 1.11x"), the analytic m gives 1.287 / 0.968 (omega = 1) and 1.218 / 0.976
// (1/|xi|). With the taper the moments are nearly isotropic (0.989 / 1.017 with the discrete m).
// Without a taper we therefore check the kernel against the exact lattice sum above.
std::array<double, 9> ShearGradient(double gamma, bool diagonal) {
  const double r = 1.0 / std::sqrt(2.0);
  const double n[3] = {diagonal ? r : 1.0, diagonal ? r : 0.0, 0.0};
  const double t[3] = {diagonal ? -r : 0.0, diagonal ? r : 1.0, 0.0};
  std::array<double, 9> g{};
  for (int a = 0; a < 3; ++a)
    for (int c = 0; c < 3; ++c) g[3 * a + c] = gamma * n[a] * t[c];
  return g;
}

TEST_P(LpsInfluence, SimpleShearGivesClassicalEnergy) {
  const double gamma = 1e-3, classical = 0.5 * kMu * gamma * gamma;
  for (const bool diagonal : {false, true}) {
    Block b = MakeBlock(GetParam(), true);
    LpsKernel kernel(b.grain, Material());
    const auto y = Deform(b.grain, ShearGradient(gamma, diagonal));
    std::vector<double> w;
    kernel.Energies(y, 1, &w);
    ASSERT_GT(b.interior.size(), 20u);
    for (int n : b.interior)
      EXPECT_NEAR(w[n] / classical, 1.0, 0.03) << "partial volumes, diagonal " << diagonal << ", node " << n;
  }
  {
    Block b = MakeBlock(GetParam(), false);
    const double m_analytic = AnalyticWeightedVolume(GetParam(), b.grain.horizon_m);
    // Without a remedy the discrete m is larger than the analytic one (prototype: 1.16x).
    EXPECT_GT(b.grain.weighted_volume[b.interior[0]] / m_analytic, 1.05);
    LpsKernel kernel(b.grain, Material());
    for (const bool diagonal : {false, true}) {
      const auto grad = ShearGradient(gamma, diagonal);
      const auto y = Deform(b.grain, grad);
      std::vector<double> w;
      kernel.Energies(y, 1, &w);
      for (int n : b.interior) {
        double s = 0.0;  // S_i, linearised bond extension xi . G xi / |xi|
        for (std::int64_t k = b.grain.offset[n]; k < b.grain.offset[n + 1]; ++k) {
          const int j = b.grain.neighbor[k];
          double xi[3], e = 0.0;
          for (int c = 0; c < 3; ++c) xi[c] = b.grain.position_m[3 * j + c] - b.grain.position_m[3 * n + c];
          for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) e += xi[r] * grad[3 * r + c] * xi[c];
          e /= b.grain.bond_length_m[k];
          s += b.grain.BondWeight(k) * e * e;
        }
        const double lattice = 7.5 * kMu / b.grain.weighted_volume[n] * s;
        EXPECT_NEAR(w[n] / lattice, 1.0, 5 * gamma) << "lattice sum, diagonal " << diagonal << ", node " << n;
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Omega, LpsInfluence, ::testing::Values(Influence::kOne, Influence::kInverseLength),
                         [](const auto& info) { return ToString(info.param); });

// Mitchell's closed form is for the linear dilatation: with the finite one, the bond force of the
// pressure carries c^4 = (|xi|/|Y|)^4, so under the shear below (9% strain, 70 MPa pressure)
// the reference-configuration stress summed from the force state gains a deviatoric part of
// about 4 p gamma (the nominal, not the Cauchy, stress), 10% of the yield stress.
TEST(LpsPlasticity, BeyondYieldInteriorNodesSitOnTheYieldSurface) {
  for (const Influence infl : {Influence::kOne, Influence::kInverseLength}) {
    Block b = MakeBlock(infl, true);
    const double yield = 190e6;
    LpsMaterial linear = Material(yield);
    linear.dilatation = Dilatation::kLinear;
    LpsKernel kernel(b.grain, linear);
    // Pure shear E_xy = gamma/2; elastic von Mises would be sqrt(3) mu gamma.
    const double gamma_yield = yield / (std::sqrt(3.0) * kMu);
    for (const double factor : {0.5, 3.0}) {
      const double g = factor * gamma_yield;
      const auto y = Deform(b.grain, {0, g / 2, 0, g / 2, 0, 0, 0, 0, 0});
      std::vector<double> f(y.size());
      kernel.ComputeForce(y, f, 1);
      for (int n : b.interior) {
        const double vm = VonMises(Stress(b.grain, kernel, y, n));
        if (factor < 1)
          EXPECT_NEAR(vm / (std::sqrt(3.0) * kMu * g), 1.0, 0.03) << "elastic, " << ToString(infl);
        else
          EXPECT_NEAR(vm / yield, 1.0, 0.03) << "plastic, " << ToString(infl) << " node " << n;
      }
    }
    // Committing the plastic state dissipates energy; unloading to zero leaves a residual
    // plastic extension, so the elastic energy there is not zero.
    const double g = 3.0 * gamma_yield;
    const auto y = Deform(b.grain, {0, g / 2, 0, g / 2, 0, 0, 0, 0, 0});
    std::vector<double> f(y.size());
    kernel.ComputeForce(y, f, 1);
    EXPECT_GT(kernel.CommitPlastic(y, 1), 0.0);
    kernel.ComputeForce(y, f, 1);
    for (int n : b.interior) EXPECT_NEAR(VonMises(Stress(b.grain, kernel, y, n)) / yield, 1.0, 0.03);
    EXPECT_GT(kernel.Energies(b.grain.position_m, 1).strain_J, 0.0);
  }
}

// The one-pass plastic return expands the trial norm in sums over bonds; it must equal the
// direct sum_j omega w (e^d - e^dp)^2 to rounding, also with a committed plastic state.
TEST(LpsPlasticity, ExpandedTrialNormMatchesTheDirectSum) {
  for (const Influence infl : {Influence::kOne, Influence::kInverseLength}) {
    GrainOptions o;
    o.nodes_across = 10;
    o.influence = infl;
    o.partial_volume = true;
    o.lattice_perturbation = 0.1;
    const Grain g = BuildGrain(o);
    // Linear dilatation, no stabilisation: the volumetric part subtracted below is then exactly
    // 3k theta/m omega |xi| (the trial-norm sums of pass 1 are the same code either way).
    LpsMaterial linear = Material(190e6);
    linear.dilatation = Dilatation::kLinear;
    linear.stabilization = 0.0;
    LpsKernel kernel(g, linear);
    std::vector<double> y(g.position_m), f(y.size());
    for (std::size_t k = 0; k < y.size(); ++k) y[k] *= 1.0 - 0.02 * std::sin(5e3 * y[k] + static_cast<double>(k % 3));
    kernel.ComputeForce(y, f, 1);
    kernel.CommitPlastic(y, 1);
    for (std::size_t k = 0; k < y.size(); ++k) y[k] += 2e-6 * std::cos(2e4 * y[k]);
    kernel.ComputeForce(y, f, 1);
    const auto& edp = kernel.plastic_extension();
    int yielded = 0;
    for (int i = 0; i < g.nodes; ++i) {
      const double th3 = kernel.theta()[i] / 3.0;
      double norm2 = 0.0;
      for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) {
        const int j = g.neighbor[b];
        double r2 = 0.0;
        for (int c = 0; c < 3; ++c) r2 += (y[3 * j + c] - y[3 * i + c]) * (y[3 * j + c] - y[3 * i + c]);
        const double len = g.bond_length_m[b];
        const double ed = std::sqrt(r2) - len - th3 * len - edp[b];
        norm2 += g.Omega(len) * g.BondWeight(b) * ed * ed;
      }
      // Deviatoric force state of the kernel, t^d = t - (3k theta/m) omega |xi|, and its state
      // norm |t^d|^2 = sum (t^d)^2 taper V_j, which the return sets to min(trial, sqrt(2 psi0)).
      const auto t = kernel.ForceState(i, y);
      double td2 = 0.0;
      for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) {
        const double len = g.bond_length_m[b];
        const double tvol = 3.0 * kK * kernel.theta()[i] / g.weighted_volume[i] * g.Omega(len) * len;
        const double td = t[b - g.offset[i]] - tvol;
        td2 += td * td * g.Taper(len) * g.volume_m3[g.neighbor[b]];
      }
      const double alpha = 15.0 * kMu / g.weighted_volume[i];
      const double trial = alpha * std::sqrt(norm2);
      double m2 = 0.0;
      for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) {
        const double len = g.bond_length_m[b];
        m2 += g.Omega(len) * g.BondWeight(b) * len * len;
      }
      const double limit = std::sqrt(5.0 * 190e6 * 190e6 * m2) / g.weighted_volume[i];  // sqrt(2 psi0)
      // Elastic nodes carry the trial state, yielded ones sit on the yield surface.
      const double expected = std::min(trial, limit);
      EXPECT_NEAR(std::sqrt(td2), expected, 1e-9 * limit) << ToString(infl) << " node " << i;
      if (trial > limit) ++yielded;
    }
    std::printf("[ expanded norm %s ] %d of %d nodes yielded\n", ToString(infl).c_str(), yielded, g.nodes);
    EXPECT_GT(yielded, 10) << ToString(infl);
    EXPECT_LT(yielded, g.nodes) << ToString(infl);
  }
}

TEST(LpsKernel, ForcesAreBitwiseIdenticalForAnyThreadCount) {
  GrainOptions o;
  o.nodes_across = 12;
  o.lattice_perturbation = 0.1;
  const Grain g = BuildGrain(o);
  LpsKernel a(g, Material(190e6)), b(g, Material(190e6));
  std::vector<double> y(g.position_m);
  for (std::size_t k = 0; k < y.size(); ++k) y[k] *= 1.0 - 0.02 * std::sin(1e4 * y[k]);
  std::vector<double> f1(y.size()), f2(y.size());
  a.ComputeForce(y, f1, 1);
  b.ComputeForce(y, f2, 2);
  EXPECT_EQ(f1, f2);
}

TEST(Grain, ShellsFillTheSphereAndCubicMatchesLammps) {
  GrainOptions o;
  o.nodes_across = 16;
  const Grain shells = BuildGrain(o);
  double volume = 0.0, rmax = 0.0;
  for (int n = 0; n < shells.nodes; ++n) {
    volume += shells.volume_m3[n];
    const double* p = &shells.position_m[3 * n];
    rmax = std::max(rmax, std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]));
  }
  const double R = o.radius_m, h = 2 * R / o.nodes_across;
  EXPECT_NEAR(volume, 4.0 / 3.0 * 3.14159265358979323846 * R * R * R, 1e-12 * R * R * R);
  EXPECT_NEAR(rmax, R - h / 2, 1e-12 * R);
  o.node_set = NodeSet::kCubic;
  o.nodes_across = 20;
  const Grain cubic = BuildGrain(o);
  EXPECT_EQ(cubic.nodes, 4169);  // radius 10 spacings, the LAMMPS comparison lattice
  // Families are symmetric and sorted.
  for (int i = 0; i < cubic.nodes; ++i)
    for (std::int64_t b = cubic.offset[i]; b < cubic.offset[i + 1]; ++b) {
      if (b > cubic.offset[i]) {
        EXPECT_LT(cubic.neighbor[b - 1], cubic.neighbor[b]);
      }
      const int j = cubic.neighbor[b];
      EXPECT_TRUE(std::binary_search(cubic.neighbor.begin() + cubic.offset[j],
                                     cubic.neighbor.begin() + cubic.offset[j + 1], i));
    }
  // Family sizes: lattice points within delta = 3h of a node. A node at least delta inside the
  // surface has the full family (0 < i^2 + j^2 + k^2 <= 9 over integer offsets), no node more.
  int full = 0;
  for (int i = -3; i <= 3; ++i)
    for (int j = -3; j <= 3; ++j)
      for (int k = -3; k <= 3; ++k) full += i * i + j * j + k * k > 0 && i * i + j * j + k * k <= 9;
  ASSERT_EQ(full, 122);
  int inner = 0;
  for (int i = 0; i < cubic.nodes; ++i) {
    const double* p = &cubic.position_m[3 * i];
    const double r = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    const std::int64_t size = cubic.offset[i + 1] - cubic.offset[i];
    EXPECT_LE(size, full) << "node " << i;
    if (r <= o.radius_m - cubic.horizon_m - 1e-9 * o.radius_m) {
      EXPECT_EQ(size, full) << "node " << i << " at r = " << r;
      ++inner;
    }
  }
  EXPECT_GT(inner, 1000);
}

}  // namespace
}  // namespace mpdem::calibrate::pd
