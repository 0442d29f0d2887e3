// Stage validate.packing: the random loose packing in a cylindrical die (docs/design.md §6.1) as
// an artifact, consumed by validate.die_compaction and pd.die_compaction.
#include <cmath>
#include <iomanip>
#include <sstream>

#include "mpdem/engine/error.h"
#include "mpdem/engine/param_table.h"
#include "mpdem/validate/packing.h"
#include "stages.h"

namespace mpdem::validate {

void WritePacking(const dem::Packing& packing, engine::ArtifactWriter& a) {
  const std::size_t n = packing.radius_m.size();
  std::vector<double> position(3 * n);
  for (std::size_t i = 0; i < n; ++i) {
    position[3 * i] = packing.x_m[i];
    position[3 * i + 1] = packing.y_m[i];
    position[3 * i + 2] = packing.z_m[i];
  }
  a.WriteDoubles("position_m", position, {n, 3});
  a.WriteDoubles("radius_m", packing.radius_m);
  a.SetAttribute("", "die_radius_m", packing.die_radius_m);
  a.SetAttribute("", "height_m", packing.height_m);
  a.SetAttribute("", "max_overlap_strain", packing.max_overlap_strain);
  engine::PointSet set;
  set.name = "grains";
  set.positions = "position_m";
  set.fields = {"radius_m"};
  a.DeclarePointSet(set);
}

dem::Packing ReadPacking(const engine::InputArtifact& input) {
  const std::string where = "input `packing` (" + input.label + ")";
  engine::ArtifactReader r = input.Open();
  dem::Packing p;
  const std::vector<double> position = r.ReadDoubles("position_m");
  p.radius_m = r.ReadDoubles("radius_m");
  if (position.size() != 3 * p.radius_m.size() || p.radius_m.empty())
    throw TaskError(where + ": position_m must hold 3 numbers per radius_m entry");
  const std::size_t n = p.radius_m.size();
  p.x_m.resize(n);
  p.y_m.resize(n);
  p.z_m.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    p.x_m[i] = position[3 * i];
    p.y_m[i] = position[3 * i + 1];
    p.z_m[i] = position[3 * i + 2];
  }
  p.die_radius_m = r.ReadAttributeDouble("", "die_radius_m");
  p.height_m = r.ReadAttributeDouble("", "height_m");
  p.max_overlap_strain = r.ReadAttributeDouble("", "max_overlap_strain");
  if (!(p.die_radius_m > 0) || !(p.height_m > 0)) throw TaskError(where + ": die_radius_m and height_m must be > 0");
  return p;
}

namespace {

using engine::Json;
using engine::ParamSpec;
constexpr double kPi = 3.14159265358979323846;

struct PackingParams {
  int grains = 2000;
  double radius_m = 5e-4;
  double polydispersity = 0.0;
  std::optional<double> die_radius_m;  // nullopt: derived from grains, fill and aspect ratio
  double aspect_ratio = 1.0;
  double fill_fraction = 0.45;
  std::uint64_t seed = 1;
};

const engine::ParamTable<PackingParams>& PackingTable() {
  using O = PackingParams;
  static const auto* table = &(*new engine::ParamTable<O>)
      .Add("grains", &O::grains, {.unit = "1", .minimum = 1, .doc = "number of grains"})
      .Add("radius_m", &O::radius_m, {.unit = "m", .minimum = 0.0, .exclusive_minimum = true, .doc = "mean grain radius"})
      .Add("polydispersity", &O::polydispersity,
           {.unit = "1", .minimum = 0.0, .maximum = 0.5, .doc = "radii uniform in R (1 +- polydispersity)"})
      .Add("die_radius_m", &O::die_radius_m,
           {.unit = "m", .minimum = 0.0, .exclusive_minimum = true,
            .doc = "die radius; null: derived from grains, fill_fraction and aspect_ratio"})
      .Add("aspect_ratio", &O::aspect_ratio,
           {.unit = "1", .minimum = 0.0, .exclusive_minimum = true,
            .doc = "loose column height / die diameter when die_radius_m is null"})
      .Add("fill_fraction", &O::fill_fraction,
           {.unit = "1", .minimum = 0.05, .maximum = 0.55, .doc = "solid fraction of the loose column"})
      .Add("seed", &O::seed, {.unit = "1", .minimum = 0, .doc = "random seed of the packing"});
  return *table;
}

// Fill fraction = N V / (pi R_die^2 H) with H = 2 aspect R_die  =>  R_die^3 = N V/(2 pi aspect fill).
double DerivedDieRadius(int grains, double radius_m, double aspect_ratio, double fill_fraction) {
  const double volume = grains * 4.0 / 3.0 * kPi * radius_m * radius_m * radius_m;
  return std::cbrt(volume / (2.0 * kPi * aspect_ratio * fill_fraction));
}

class PackingStage final : public engine::StageKind {
 public:
  std::string name() const override { return "validate.packing"; }
  int version() const override { return 1; }
  std::string doc() const override {
    return "Random loose packing of spheres in a cylindrical die (points placed at random in the column, "
           "overlaps pushed apart): grain centres and radii, die radius and column height, the common start "
           "of the DEM and the PD die compaction.";
  }
  std::vector<ParamSpec> params() const override { return PackingTable().Specs(); }
  std::vector<engine::InputSpec> inputs() const override { return {}; }
  std::optional<std::string> Check(const Json& params) const override {
    const double r_max = params.at("radius_m").get<double>() * (1.0 + params.at("polydispersity").get<double>());
    if (!params.at("die_radius_m").is_null() && !(params.at("die_radius_m").get<double>() > 2.0 * r_max))
      return "die_radius_m: must exceed one grain diameter (" + std::to_string(2.0 * r_max) + " m)";
    return std::nullopt;
  }
  Json Run(engine::StageContext& ctx) const override {
    const PackingParams p = PackingTable().Read(ctx.params);
    const double die_radius =
        p.die_radius_m.value_or(DerivedDieRadius(p.grains, p.radius_m, p.aspect_ratio, p.fill_fraction));
    std::vector<std::string> warnings;
    // Fewer than 12 grain radii from axis to wall (under 12 grain diameters across): the
    // layers ordered by the wall are then a large share of the column.
    constexpr double kMinDieRadiusInGrainRadii = 12.0;
    if (die_radius < kMinDieRadiusInGrainRadii * p.radius_m) {
      std::ostringstream m;
      m << "die radius is " << std::setprecision(3) << die_radius / p.radius_m << " grain radii (fewer than "
        << kMinDieRadiusInGrainRadii << "): wall layers lower the density";
      warnings.push_back(m.str());
    }
    const dem::Packing packing =
        dem::RandomLoosePacking(p.grains, p.radius_m, p.polydispersity, die_radius, p.fill_fraction, p.seed);
    if (packing.max_overlap_strain > 1e-3)
      warnings.push_back("initial packing keeps overlaps up to strain " + std::to_string(packing.max_overlap_strain));
    for (const auto& w : warnings) ctx.log.Warn(w);
    WritePacking(packing, ctx.artifact);
    double volume = 0.0;
    for (double r : packing.radius_m) volume += 4.0 / 3.0 * kPi * r * r * r;
    Json summary;
    summary["grains"] = p.grains;
    summary["die_radius_m"] = die_radius;
    summary["height_m"] = packing.height_m;
    summary["solid_fraction"] = volume / (kPi * die_radius * die_radius * packing.height_m);
    summary["max_overlap_strain"] = packing.max_overlap_strain;
    summary["warnings"] = warnings;
    return summary;
  }
};

}  // namespace

std::unique_ptr<engine::StageKind> MakePackingStage() { return std::make_unique<PackingStage>(); }

}  // namespace mpdem::validate
