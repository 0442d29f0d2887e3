// Stage kinds validate.packing, validate.die_compaction and validate.compare and the `mpdem bench dem` command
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

std::unique_ptr<engine::StageKind> MakePackingStage();  // validate.packing (src/dem/packing_stage.cpp)
std::unique_ptr<engine::StageKind> MakeDieCompactionStage();
std::unique_ptr<engine::StageKind> MakeCompareStage();

// Law parameters from a calibrate.multipoint_fit summary ({"parameters": {NAME: {"value"}},
// "law": variant}); throws TaskError naming the missing entry.
dem::LawSetup LawFromFitSummary(const engine::Json& summary, const std::string& where);
// Law parameters from the `law_parameters` object; throws UserError naming the field.
dem::LawSetup LawFromObject(const engine::Json& object, const std::string& where);

// validate.compare's parameters (its thresholds keep the "max_" names users know); the
// report's Heckel window falls back on these defaults.
struct CompareParams {
  std::string reference = "data/mcc/mcc_avicel_ph102_die_compaction.csv";
  double max_density_rms_error = 0.05;
  double max_density_error = 0.10;
  double max_heckel_relative_error = 0.5;
  double max_stress_ratio_rms_error = 0.15;
  double heckel_min_stress_Pa = 40e6;
  double heckel_max_stress_Pa = 160e6;
};

// The metrics of validate.compare on a compaction curve (all rows; phase 0 = loading is used),
// params as the stage's resolved params. Writes the compared arrays into `artifact` and
// returns the summary {"metrics", "thresholds", "checks", "pass", ...}.
engine::Json CompareWithReference(const engine::Json& params, const std::vector<double>& axial_stress_Pa,
                                  const std::vector<double>& lateral_stress_Pa,
                                  const std::vector<double>& relative_density,
                                  const std::vector<std::int64_t>& phase, engine::ArtifactWriter& artifact);

// `mpdem bench dem --grains N --steps S --threads T [--json] [--write-lammps FILE]`.
int RunDemBench(const std::vector<std::string>& args, std::ostream& out);

}  // namespace mpdem::validate
