// Stage kinds validate.die_compaction and validate.compare and the `mpdem bench dem` command
// (registered by RegisterDemStages). Exposed so tests can run a stage with an in-memory
// ArtifactWriter.
#pragma once

#include <memory>
#include <ostream>
#include <string>
#include <vector>

#include "mpdem/engine/stage.h"
#include "mpdem/validate/dem.h"

namespace mpdem::validate {

std::unique_ptr<engine::StageKind> MakeDieCompactionStage();
std::unique_ptr<engine::StageKind> MakeCompareStage();

// Law parameters from a calibrate.multipoint_fit summary ({"parameters": {NAME: {"value"}},
// "law": variant}); throws TaskError naming the missing entry.
dem::LawSetup LawFromFitSummary(const engine::Json& summary, const std::string& where);
// Law parameters from the `law_parameters` object; throws UserError naming the field.
dem::LawSetup LawFromObject(const engine::Json& object, const std::string& where);

// The metrics of validate.compare on a compaction curve (all rows; phase 0 = loading is used),
// params as the stage's resolved params. Writes the compared arrays into `artifact` and
// returns the summary {"metrics", "thresholds", "checks", "pass", ...}.
engine::Json CompareWithReference(const engine::Json& params, const std::vector<double>& axial_stress_Pa,
                                  const std::vector<double>& lateral_stress_Pa,
                                  const std::vector<double>& relative_density,
                                  const std::vector<std::int64_t>& phase, engine::ArtifactWriter& artifact);

// `mpdem bench dem --grains N --steps S --threads T [--json] [--write-lammps FILE]`.
int RunDemBench(const std::vector<std::string>& args, std::ostream& out);

// The dense benchmark packing: a simple cubic lattice of spacing 0.98 (2R), jittered by
// 0.002 R (seeded), cut to a cylinder, with the die walls at contact (coordination ~6).
struct BenchPacking {
  std::vector<double> x_m, y_m, z_m, radius_m;
  dem::Walls walls;
};
BenchPacking DenseBenchPacking(int grains, double radius_m);

}  // namespace mpdem::validate
