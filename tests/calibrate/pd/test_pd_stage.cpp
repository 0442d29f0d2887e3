// The stage kind pd.plate_confinement through its StageKind interface: parameter checks,
// artifact contents (PlateCurves schema, energies, nodes as a ParaView point set), summary, and
// identical data at 1 and 2 threads.
#include <gtest/gtest.h>

#include <cstring>

#include "stages.h"  // calibrate/src: RegisterPdStages alone, independent of the fit
#include "mpdem/calibrate/plate_curves.h"

namespace mpdem::calibrate {
namespace {

using engine::Json;

const engine::StageKind& Kind(engine::Registry& registry) {
  engine::BenchRegistry benches;
  RegisterPdStages(registry, benches);
  EXPECT_NE(benches.Find("pd"), nullptr);
  const auto* kind = registry.Find("pd.plate_confinement");
  EXPECT_NE(kind, nullptr);
  return *kind;
}

Json Resolved(const engine::StageKind& kind, const Json& overrides) {
  Json p = Json::object();
  for (const auto& spec : kind.params()) p[spec.name] = spec.default_value;
  for (const auto& [k, v] : overrides.items()) p[k] = v;
  return p;
}

struct Ran {
  engine::ArtifactWriter artifact;
  Json summary;
  std::vector<std::string> warnings;
};

std::unique_ptr<Ran> RunStage(const engine::StageKind& kind, const Json& params, int threads) {
  auto ran = std::make_unique<Ran>();
  std::map<std::string, std::vector<engine::InputArtifact>> inputs;
  engine::Logger log([&](const std::string& level, const std::string& msg) {
    if (level == "warning") ran->warnings.push_back(msg);
  });
  engine::StageContext ctx{params, inputs, threads, "key", "pd[test]", log, ran->artifact};
  ran->summary = kind.Run(ctx);
  return ran;
}

TEST(PdStage, DefaultsMatchTheIssue) {
  engine::Registry registry;
  const auto& kind = Kind(registry);
  const Json p = Resolved(kind, Json::object());
  EXPECT_EQ(p["radius_m"], 5e-4);
  EXPECT_EQ(p["node_set"], "shells");
  // The resolution the convergence table selects (data/pd/convergence.md: from 24 to 28 every
  // case changes by less than 5%, from 20 to 24 triaxial does not).
  EXPECT_EQ(p["nodes_across"], 24);
  EXPECT_EQ(p["horizon_factor"], 3.0);
  EXPECT_EQ(p["influence"], "one");
  EXPECT_EQ(p["youngs_modulus_Pa"], 5e9);
  EXPECT_EQ(p["poisson_ratio"], 0.4);
  EXPECT_EQ(p["yield_stress_Pa"], 190e6);
  EXPECT_TRUE(p["critical_stretch"].is_null());
  EXPECT_EQ(p["case"], "triaxial");
  EXPECT_EQ(p["max_strain"], 0.3);
  EXPECT_EQ(p["steps"], 40);
  // 1e-5: at 1e-4 a confined plastic grain's plate forces depend on the solver by 1.1%.
  EXPECT_EQ(p["tolerance"], 1e-5);
  // The confined force is p(V) A within 10% with these (data/pd/README.md).
  EXPECT_EQ(p["stabilization"], 0.2);
  EXPECT_EQ(p["bonded_repulsion_ratio"], 0.8);
  EXPECT_EQ(p["contact_radius_follows_stretch"], true);
  EXPECT_EQ(p["contact_radius_stretch_onset"], 0.97);
  EXPECT_FALSE(kind.Check(p).has_value());
}

TEST(PdStage, CheckNamesTheBadParameter) {
  engine::Registry registry;
  const auto& kind = Kind(registry);
  auto msg = kind.Check(Resolved(kind, {{"case", "sideways"}}));
  ASSERT_TRUE(msg.has_value());
  EXPECT_EQ(msg->rfind("case: ", 0), 0u) << *msg;
  msg = kind.Check(Resolved(kind, {{"nodes_across", 15}}));
  ASSERT_TRUE(msg.has_value());
  EXPECT_EQ(msg->rfind("nodes_across: ", 0), 0u) << *msg;
  EXPECT_FALSE(kind.Check(Resolved(kind, {{"nodes_across", 15}, {"node_set", "cubic"}})).has_value());
}

TEST(PdStage, ArtifactHoldsCurvesEnergiesAndNodes) {
  engine::Registry registry;
  const auto& kind = Kind(registry);
  const Json p = Resolved(kind, {{"nodes_across", 8}, {"steps", 4}, {"max_strain", 0.04}, {"case", "ratio:0.5"}});
  const auto ran = RunStage(kind, p, 1);
  const auto& d = ran->artifact.datasets();
  for (const char* name : {"plate_distance_m", "plate_force_N", "plate_present", "step_valid", "strain_energy_J",
                           "plastic_dissipation_J", "external_work_J", "contact_energy_J", "iterations", "residual",
                           "damage_fraction", "rotation_deg", "nodes/position_m", "nodes/displacement_m",
                           "nodes/damage", "nodes/dilatation", "step_phase", "mean_pressure_Pa", "grain_volume_m3",
                           "residual_strain"})
    EXPECT_TRUE(d.count(name)) << name;
  EXPECT_EQ(d.at("plate_force_N").dims, (std::vector<std::size_t>{4, 12}));
  const int nodes = ran->summary["nodes"];
  EXPECT_EQ(d.at("nodes/position_m").dims, (std::vector<std::size_t>{static_cast<std::size_t>(nodes), 3}));
  ASSERT_EQ(ran->artifact.point_sets().size(), 1u);
  EXPECT_EQ(ran->artifact.point_sets()[0].positions, "nodes/position_m");
  // First row: plates 0/6 at rate 1 are at R - eps R, the others at R - 0.5 eps R.
  const auto& dist = d.at("plate_distance_m").f64;
  EXPECT_NEAR(dist[0], 5e-4 * (1 - 0.01), 1e-15);
  EXPECT_NEAR(dist[1], 5e-4 * (1 - 0.005), 1e-15);
  for (const char* key : {"case", "nodes", "bonds", "max_force_N", "steps", "unconverged_steps",
                          "energy_balance_error", "max_rotation_deg", "collapsed_at_strain"})
    EXPECT_TRUE(ran->summary.contains(key)) << key;
  EXPECT_EQ(ran->summary["case"], "ratio:0.5");
  EXPECT_TRUE(ran->summary["collapsed_at_strain"].is_null());
  EXPECT_GT(ran->summary["max_force_N"].get<double>(), 0.0);
  EXPECT_EQ(std::get<std::string>(ran->artifact.root_attributes().at("source")), "pd");
  // The default grain: k = E / (3 (1 - 2 nu)) = 5 GPa / 0.6.
  EXPECT_DOUBLE_EQ(std::get<double>(ran->artifact.root_attributes().at("bulk_modulus_Pa")), 5e9 / (3.0 * (1.0 - 0.8)));
  for (std::int64_t phase : d.at("step_phase").i64) EXPECT_EQ(phase, 0);  // no unloading asked
}

TEST(PdStage, UnloadingRowsArePhaseOneAndTheSummaryHasTheResidualStrain) {
  engine::Registry registry;
  const auto& kind = Kind(registry);
  const Json p = Resolved(kind, {{"nodes_across", 8}, {"steps", 4}, {"max_strain", 0.06}, {"case", "uniaxial"},
                                 {"unload", true}});
  const auto ran = RunStage(kind, p, 1);
  const auto& phase = ran->artifact.datasets().at("step_phase").i64;
  ASSERT_GT(phase.size(), 4u);
  for (std::size_t k = 0; k < phase.size(); ++k) EXPECT_EQ(phase[k], k < 4 ? 0 : 1) << k;
  EXPECT_EQ(ran->summary["loading_steps"], 4);
  EXPECT_TRUE(ran->summary["unloaded"].get<bool>());
  ASSERT_EQ(ran->summary["residual_strain"].size(), 12u);
  EXPECT_TRUE(ran->summary["residual_strain"][0].is_number());
  EXPECT_TRUE(ran->summary["residual_strain"][1].is_null());  // plate 1 is absent in uniaxial
}

TEST(PdStage, CheckRejectsUnloadWithoutAnOpposingPlateACrushAboveTheCapAndTooMuchTravel) {
  engine::Registry registry;
  const auto& kind = Kind(registry);
  const Json lone = Json::parse("[1, null, null, null, null, null, null, null, null, null, null, null]");
  EXPECT_FALSE(kind.Check(Resolved(kind, {{"case", lone}})).has_value());
  auto msg = kind.Check(Resolved(kind, {{"case", lone}, {"unload", true}}));
  ASSERT_TRUE(msg.has_value());
  EXPECT_NE(msg->find("unload: case"), std::string::npos) << *msg;
  EXPECT_NE(msg->find("no present plate opposes it"), std::string::npos) << *msg;
  msg = kind.Check(Resolved(kind, {{"crush_pressure_Pa", 4e9}}));
  ASSERT_TRUE(msg.has_value());
  EXPECT_NE(msg->find("crush_pressure_Pa: 4e+09 is not below pressure_cap_Pa 3e+09"), std::string::npos) << *msg;
  EXPECT_FALSE(kind.Check(Resolved(kind, {{"crush_pressure_Pa", 1e8}})).has_value());
  msg = kind.Check(Resolved(kind, {{"case", Json::parse("[2,2,2,2,2,2,2,2,2,2,2,2]")}, {"max_strain", 0.5}}));
  ASSERT_TRUE(msg.has_value());
  EXPECT_NE(msg->find("max_strain: 0.5 moves the fastest plate"), std::string::npos) << *msg;
}

TEST(PdStage, SameDataWithOneAndTwoThreads) {
  engine::Registry registry;
  const auto& kind = Kind(registry);
  const Json p = Resolved(kind, {{"nodes_across", 8}, {"steps", 2}, {"max_strain", 0.02},
                                 {"lattice_perturbation", 0.1}, {"case", "ratio:0.5"}});
  const auto a = RunStage(kind, p, 1);
  const auto b = RunStage(kind, p, 2);
  EXPECT_EQ(a->summary.dump(), b->summary.dump());
  ASSERT_EQ(a->artifact.datasets().size(), b->artifact.datasets().size());
  for (const auto& [name, set] : a->artifact.datasets()) {
    const auto& other = b->artifact.datasets().at(name);
    // Bitwise (NaN marks "none" in some datasets, and NaN != NaN).
    ASSERT_EQ(set.f64.size(), other.f64.size()) << name;
    EXPECT_EQ(std::memcmp(set.f64.data(), other.f64.data(), set.f64.size() * sizeof(double)), 0) << name;
    EXPECT_EQ(set.i64, other.i64) << name;
  }
}

}  // namespace
}  // namespace mpdem::calibrate
