// Die compaction: determinism across threads, quasi-static rate bound, monotone loading,
// density kept after unloading; the stage run with an in-memory artifact.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>

#include <unistd.h>

#include <filesystem>

#include "artifact_store.h"  // engine-internal PublishArtifact: the stages read their inputs' HDF5
#include "mpdem/calibrate/multipoint_law.h"
#include "mpdem/engine/error.h"
#include "mpdem/validate/compaction.h"
#include "mpdem/validate/compare.h"
#include "mpdem/validate/dem_stages.h"

namespace mpdem::validate {
namespace {

using engine::Json;

// Resolved params: the stage's defaults overlaid with `overrides` (what the engine does).
Json Resolve(const engine::StageKind& kind, const Json& overrides) {
  Json params = Json::object();
  for (const auto& spec : kind.params()) params[spec.name] = spec.default_value;
  for (auto it = overrides.begin(); it != overrides.end(); ++it) params[it.key()] = it.value();
  return params;
}

struct StageRun {
  engine::ArtifactWriter artifact;
  Json summary;
  std::vector<std::string> warnings;
  std::vector<double> progress;  // the fractions the stage reported, in order
};

std::unique_ptr<StageRun> RunStage(const engine::StageKind& kind, const Json& params, int threads,
                                   const std::map<std::string, std::vector<engine::InputArtifact>>& inputs = {}) {
  auto run = std::make_unique<StageRun>();
  engine::Logger log([&](const std::string& level, const std::string& message) {
    if (level == "warning") run->warnings.push_back(message);
    if (level == "progress") run->progress.push_back(std::stod(message));
  });
  engine::StageContext ctx{params, inputs, threads, "test-key", "test", log, run->artifact};
  if (auto message = kind.Check(params)) throw UserError(*message);
  run->summary = kind.Run(ctx);
  return run;
}

// A small, fast compaction: 150 grains to 20 MPa and back.
Json SmallPacking() { return Json{{"grains", 150}, {"aspect_ratio", 0.8}, {"fill_fraction", 0.45}}; }
Json SmallCompaction() {
  return Json{{"max_axial_stress_Pa", 20e6}, {"output_every", 50}, {"snapshots", 4},
              {"ram_speed_m_per_s", 1.0}, {"inertial_number_target", 5e-3}};
}

// validate.packing run with `overrides` and published as an HDF5 artifact, as the engine hands
// it to the compaction stages; the runs of this test binary share one directory.
engine::InputArtifact PackingInput(const Json& overrides = SmallPacking(), StageRun** run_out = nullptr) {
  struct Dir {  // removed when the test binary exits
    std::filesystem::path path =
        std::filesystem::temp_directory_path() / ("mpdem-test-packing-" + std::to_string(::getpid()));
    Dir() { std::filesystem::create_directories(path); }
    ~Dir() { std::filesystem::remove_all(path); }
  };
  static const Dir dir;
  static std::vector<std::unique_ptr<StageRun>> runs;
  auto kind = MakePackingStage();
  runs.push_back(RunStage(*kind, Resolve(*kind, overrides), 1));
  if (run_out) *run_out = runs.back().get();
  engine::InputArtifact in;
  in.key = std::string(16, '0') + std::to_string(runs.size()) + std::string(47, 'a');
  in.key.resize(64, 'a');
  in.label = "packing";
  in.kind = "validate.packing";
  in.summary = runs.back()->summary;
  in.file = engine::PublishArtifact(runs.back()->artifact, in.summary, Json{{"code_version", "test"}}, dir.path, in.key).file;
  return in;
}

using Inputs = std::map<std::string, std::vector<engine::InputArtifact>>;
// The small packing, with the law input when given.
Inputs SmallInputs(const engine::InputArtifact* fit = nullptr) {
  static const engine::InputArtifact packing = PackingInput();
  Inputs in{{"packing", {packing}}};
  if (fit) in["law"] = {*fit};
  return in;
}

// The same datasets (bitwise: NaN entries compare by their bits, as the digest does) and
// summary from two runs, but for the timing ns_per_particle_step.
void ExpectSameRuns(const StageRun& one, const StageRun& two) {
  const auto& a = one.artifact.datasets();
  const auto& b = two.artifact.datasets();
  ASSERT_EQ(a.size(), b.size());
  for (const auto& [path, data] : a) {
    ASSERT_TRUE(b.count(path)) << path;
    const auto& other = b.at(path);
    EXPECT_EQ(data.dims, other.dims) << path;
    ASSERT_EQ(data.f64.size(), other.f64.size()) << path;
    EXPECT_EQ(0, std::memcmp(data.f64.data(), other.f64.data(), data.f64.size() * sizeof(double))) << path;
    EXPECT_EQ(data.i64, other.i64) << path;
  }
  Json sa = one.summary, sb = two.summary;
  sa.erase("ns_per_particle_step");
  sb.erase("ns_per_particle_step");
  EXPECT_EQ(sa, sb);
}

// Density at the first crossing of each stress level 2.5, 5, ... 20 MPa rises with the level,
// and the stress never falls well below its running maximum while the ram advances.
void ExpectDensityRisesWithStress(const StageRun& run) {
  const auto& data = run.artifact.datasets();
  const auto& axial = data.at("axial_stress_Pa").f64;
  const auto& density = data.at("relative_density").f64;
  const auto& phase = data.at("phase").i64;
  double running_max = 0.0, last_density = 0.0;
  int level = 1;
  for (std::size_t k = 0; k < axial.size() && phase[k] == 0; ++k) {
    if (running_max > 1e6) EXPECT_GT(axial[k], 0.8 * running_max) << "row " << k;
    running_max = std::max(running_max, axial[k]);
    while (level <= 8 && axial[k] >= level * 2.5e6) {
      EXPECT_GT(density[k], last_density) << "level " << level;
      last_density = density[k];
      ++level;
    }
  }
  EXPECT_EQ(level, 9);
}

// The plastic fit of the default MCC grain (pipelines/mcc.json, fit_plastic at n = 24) as a
// fit artifact's summary.
engine::InputArtifact PlasticFit() {
  engine::InputArtifact fit;
  fit.kind = "calibrate.multipoint_fit";
  fit.label = "fit_plastic";
  Json parameters = Json::object();
  const double values[] = {2.158, 0.962, 1.118, 0.0687, 0.750, 0.5823,
                           0.0503, 0.1221, -0.235, 1.044, 0.00269, 17.75};
  for (int i = 0; i < law::kNumParameters; ++i)
    parameters[law::kParameterNames[i]] = {{"value", values[i]}};
  fit.summary = Json{{"law", "plastic"}, {"parameters", parameters}};
  return fit;
}

// The plastic law in the DEM: taken from the fit with its pair term and fitted unloading (no
// contact memory S), monotone under load, permanent densification after unloading, the same
// bits at one and two threads; an S given with it, or a plastic fit without its unloading
// parameters, stop with errors that name them.
TEST(DieCompaction, PlasticLawFromTheFitUnloadsAlongItsBranch) {
  auto kind = MakeDieCompactionStage();
  const Json params = Resolve(*kind, SmallCompaction());
  const engine::InputArtifact fit = PlasticFit();
  auto one = RunStage(*kind, params, 1, SmallInputs(&fit));
  const Json& s = one->summary;
  EXPECT_EQ(s["law"]["variant"], "plastic");
  EXPECT_EQ(s["law"]["source"], "fit_plastic");
  EXPECT_EQ(s["law"]["unloading_exponent"].get<double>(), 1.044);
  EXPECT_NE(s["law"]["unloading"].get<std::string>().find("fitted"), std::string::npos);
  ExpectDensityRisesWithStress(*one);
  const auto& phase = one->artifact.datasets().at("phase").i64;
  const double fill = s["fill_relative_density"].get<double>();
  const double peak = s["max_relative_density"].get<double>();
  const double final_density = s["final_relative_density"].get<double>();
  EXPECT_GT(peak, fill + 0.1);
  EXPECT_GT(final_density, fill + 0.05);  // plastic flattening stays
  EXPECT_LT(final_density, peak);         // the elastic part recovers
  EXPECT_EQ(phase.back(), 1);
  auto two = RunStage(*kind, params, 2, SmallInputs(&fit));
  ExpectSameRuns(*one, *two);

  Json with_s = params;
  with_s["unloading_stiffness_ratio"] = 10.0;
  try {
    RunStage(*kind, with_s, 1, SmallInputs(&fit));
    FAIL() << "an unloading_stiffness_ratio with the plastic law must fail";
  } catch (const UserError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("unloading_stiffness_ratio", 0), 0u) << e.what();
  }
  engine::InputArtifact no_q = fit;
  no_q.summary["parameters"].erase("unloading_exponent");
  try {
    RunStage(*kind, params, 1, SmallInputs(&no_q));
    FAIL() << "a plastic fit without unloading_exponent must fail";
  } catch (const TaskError& e) {
    EXPECT_NE(std::string(e.what()).find("summary.parameters.unloading_exponent"), std::string::npos)
        << e.what();
  }
}

TEST(DieCompaction, SameDataAtOneAndTwoThreads) {
  auto kind = MakeDieCompactionStage();
  const Json params = Resolve(*kind, SmallCompaction());
  auto one = RunStage(*kind, params, 1, SmallInputs());
  auto two = RunStage(*kind, params, 2, SmallInputs());
  ExpectSameRuns(*one, *two);
  EXPECT_EQ(one->artifact.point_sets().size(), 4u);
}

TEST(DieCompaction, LoadingIsMonotoneAndUnloadingKeepsDensity) {
  auto kind = MakeDieCompactionStage();
  auto run = RunStage(*kind, Resolve(*kind, SmallCompaction()), 1, SmallInputs());
  const Json& s = run->summary;
  EXPECT_GE(s["max_axial_stress_Pa"].get<double>(), 20e6);
  ExpectDensityRisesWithStress(*run);
  const auto& phase = run->artifact.datasets().at("phase").i64;
  const double fill = s["fill_relative_density"].get<double>();
  const double peak = s["max_relative_density"].get<double>();
  const double final_density = s["final_relative_density"].get<double>();
  EXPECT_GT(peak, fill + 0.1);
  EXPECT_GT(final_density, fill);
  EXPECT_EQ(phase.back(), 1);
  EXPECT_GT(s["max_contact_strain"].get<double>(), 0.0);
  // The ram speed keeps I at the target (5e-3) from the previous step's pressure, so I may
  // exceed it only by what the pressure changes in one step (compaction.h).
  EXPECT_LT(s["max_inertial_number"].get<double>(), 1.05 * 5e-3);
  EXPECT_GT(s["max_inertial_number"].get<double>(), 0.5 * 5e-3);
  // Progress for the ETA: rises to 0.9 at the peak stress, then to 1 when unloaded.
  ASSERT_FALSE(run->progress.empty());
  for (std::size_t k = 1; k < run->progress.size(); ++k)
    EXPECT_GE(run->progress[k], run->progress[k - 1]) << "report " << k;
  EXPECT_NE(std::find(run->progress.begin(), run->progress.end(), 0.9), run->progress.end());
  EXPECT_DOUBLE_EQ(run->progress.back(), 1.0);
}

// A die under 12 grain radii from axis to wall is warned about by the packing, and the warning
// states what it measured and the test it made.
TEST(Packing, SmallDieWarningStatesItsTest) {
  Json small = SmallPacking();
  small["grains"] = 40;
  StageRun* run = nullptr;
  PackingInput(small, &run);
  const double die_radius = std::get<double>(run->artifact.root_attributes().at("die_radius_m"));
  const double grain_radius = 5e-4;
  ASSERT_LT(die_radius, 12 * grain_radius);
  std::ostringstream want;
  want << "die radius is " << std::setprecision(3) << die_radius / grain_radius
       << " grain radii (fewer than 12): wall layers lower the density";
  EXPECT_NE(std::find(run->warnings.begin(), run->warnings.end(), want.str()), run->warnings.end())
      << want.str();
  const Json& listed = run->summary.at("warnings");
  EXPECT_NE(std::find(listed.begin(), listed.end(), Json(want.str())), listed.end()) << listed.dump();
}

// The compaction starts from the packing of its input: the same grains (the first snapshot is
// the packing itself), the same die and column.
TEST(Packing, TheCompactionStartsFromItsInput) {
  const engine::InputArtifact packing = SmallInputs().at("packing").front();
  engine::ArtifactReader reader = packing.Open();
  const std::vector<double> position = reader.ReadDoubles("position_m");
  const std::vector<double> radius = reader.ReadDoubles("radius_m");
  ASSERT_EQ(position.size(), 3 * radius.size());
  EXPECT_EQ(radius.size(), 150u);
  auto kind = MakeDieCompactionStage();
  Json params = Resolve(*kind, SmallCompaction());
  params["max_axial_stress_Pa"] = 2e6;
  auto run = RunStage(*kind, params, 1, SmallInputs());
  const auto& data = run->artifact.datasets();
  EXPECT_EQ(data.at("snapshots/0_start/position_m").f64, position);
  EXPECT_EQ(data.at("snapshots/0_start/radius_m").f64, radius);
  EXPECT_EQ(std::get<double>(run->artifact.root_attributes().at("die_radius_m")),
            reader.ReadAttributeDouble("", "die_radius_m"));
  EXPECT_EQ(std::get<double>(run->artifact.root_attributes().at("initial_height_m")),
            reader.ReadAttributeDouble("", "height_m"));
  // Without its packing the stage stops and says so.
  try {
    RunStage(*kind, params, 1, {});
    FAIL() << "a compaction without a packing must fail";
  } catch (const TaskError& e) {
    EXPECT_NE(std::string(e.what()).find("input `packing` is missing"), std::string::npos) << e.what();
  }
}

// Halving the ram speed (constant speed) moves the density-stress curve by less than 0.015 in
// relative density at 2.5..15 MPa: the run is quasi-static.
TEST(DieCompaction, HalvingRamSpeedChangesTheCurveLittle) {
  auto curve = [](double speed) {
    dem::Packing p = dem::RandomLoosePacking(200, 5e-4, 0.0, 3.6e-3, 0.45, 5);
    dem::Walls w;
    w.cylinder_radius_m = p.die_radius_m;
    w.ram_z_m = p.height_m;
    dem::Options o;
    o.mass_scaling = 100.0;
    dem::System system(o, dem::LawSetup{}, w, p.x_m, p.y_m, p.z_m, p.radius_m);
    dem::CompactionOptions co;
    co.max_axial_stress_Pa = 15e6;
    co.unload = false;
    co.ram_speed_m_per_s = speed;
    co.inertial_number_target = 0.0;  // constant speed
    co.output_every = 20;
    co.snapshots = 0;
    return dem::RunCompaction(system, co, 1);
  };
  const auto fast = curve(0.4), slow = curve(0.2);
  double worst = 0.0;
  for (double stress = 2.5e6; stress <= 15e6; stress += 1.25e6) {
    const auto a = InterpolateFirstCrossing(fast.axial_stress_Pa, fast.relative_density, stress);
    const auto b = InterpolateFirstCrossing(slow.axial_stress_Pa, slow.relative_density, stress);
    ASSERT_TRUE(a && b) << stress;
    worst = std::max(worst, std::abs(*a - *b));
  }
  EXPECT_LT(worst, 0.015);
  EXPECT_GT(worst, 0.0);  // two different runs, not the same numbers twice
}

TEST(DieCompaction, LawComesFromTheFitArtifactWhenGiven) {
  auto kind = MakeDieCompactionStage();
  Json params = Resolve(*kind, SmallCompaction());
  params["max_axial_stress_Pa"] = 5e6;
  params["unload"] = false;
  engine::InputArtifact fit;
  fit.kind = "calibrate.multipoint_fit";
  fit.label = "fit";
  fit.summary = Json{{"law", "variational"},
                     {"parameters",
                      {{"A", {{"value", 0.06}}}, {"p", {{"value", 0.2}}}, {"m", {{"value", 1.3}}},
                       {"beta", {{"value", 0.01}}}, {"hertz_scale", {{"value", 1.0}}}}}};
  auto run = RunStage(*kind, params, 1, SmallInputs(&fit));
  EXPECT_EQ(run->summary["law"]["variant"], "variational");
  EXPECT_EQ(run->summary["law"]["A"].get<double>(), 0.06);
  EXPECT_EQ(run->summary["law"]["source"], "fit");
  fit.summary["parameters"].erase("beta");
  try {
    RunStage(*kind, params, 1, SmallInputs(&fit));
    FAIL() << "a fit summary without beta must fail";
  } catch (const TaskError& e) {
    EXPECT_NE(std::string(e.what()).find("summary.parameters.beta"), std::string::npos) << e.what();
  }
}

TEST(DieCompaction, BadLawParametersNameTheField) {
  auto kind = MakeDieCompactionStage();
  Json params = Resolve(*kind, Json::object());
  params["law_parameters"]["p"] = -1.0;
  auto message = kind->Check(params);
  ASSERT_TRUE(message.has_value());
  EXPECT_EQ(message->rfind("law_parameters.p", 0), 0u) << *message;
  params = Resolve(*kind, Json::object());
  params["law_parameters"]["gamma"] = 1.0;
  EXPECT_EQ(kind->Check(params)->rfind("law_parameters.gamma", 0), 0u);
  // The plastic law needs its unloading stated, and its ranges.
  params = Resolve(*kind, Json::object());
  params["law_parameters"]["variant"] = "plastic";
  message = kind->Check(params);
  ASSERT_TRUE(message.has_value());
  EXPECT_EQ(message->rfind("law_parameters.yield_ratio: missing", 0), 0u) << *message;
  params["law_parameters"].update(Json{{"yield_ratio", 0.09}, {"recovery", 1.5}, {"unloading_exponent", 1.3}});
  message = kind->Check(params);
  ASSERT_TRUE(message.has_value());
  EXPECT_EQ(message->rfind("law_parameters.recovery", 0), 0u) << *message;
  params["law_parameters"]["recovery"] = 0.1;
  EXPECT_FALSE(kind->Check(params).has_value()) << *kind->Check(params);
}

// The default pipeline's compaction: 2000 grains to 250 MPa and back (minutes; label slow).
TEST(DieCompaction, SlowDefaultCompaction) {
  auto kind = MakeDieCompactionStage();
  auto run = RunStage(*kind, Resolve(*kind, Json::object()), 2, {{"packing", {PackingInput(Json::object())}}});
  const Json& s = run->summary;
  std::cout << s.dump(2) << "\n";
  EXPECT_GE(s["max_axial_stress_Pa"].get<double>(), 250e6);
  EXPECT_GT(s["final_relative_density"].get<double>(), s["fill_relative_density"].get<double>());
}

}  // namespace
}  // namespace mpdem::validate
