// What the report reads from its upstream artifacts (plate curves, fits, die compactions,
// comparisons) and from the MCC reference CSV, in plain structs the plots and documents use.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "mpdem/calibrate/plate_curves.h"
#include "mpdem/engine/stage.h"

namespace mpdem::validate::report {

// Who made an input: for the provenance table.
struct Origin {
  std::string role, stage, label, kind, key;
  int version = 0;
  std::string code_version;
  std::optional<double> wall_seconds, cpu_seconds;
  std::optional<int> threads;
  engine::Json input_keys;  // provenance "inputs": {role: key | [keys]}
};

struct CurveInput {
  Origin origin;
  calibrate::PlateCurves curves;
  engine::Json summary;  // the PD or import task's summary (its "warnings" go into the report)
};

// One loading case of a fit: observations are plate groups (plates with equal histories,
// averaged by the fit), rows are the valid steps.
struct FitCase {
  std::string name;
  std::size_t rows = 0, groups = 0;
  std::vector<std::vector<int>> group_plates;  // plate indices of each group
  std::vector<bool> used;                      // [rows] in the strain window
  std::vector<bool> unloading;                 // [rows] on the unloading branch
  std::vector<double> loading_strain;          // [rows]
  std::vector<double> strain;                  // [rows x groups]
  std::vector<double> force_data_N;            // [rows x groups]
  std::vector<double> force_model_N;           // [rows x groups]
};

struct FitInput {
  Origin origin;
  engine::Json summary;  // the fit's summary (FitResult::SummaryJson)
  std::vector<FitCase> cases;
};

struct CompactionInput {
  Origin origin;
  engine::Json summary;
  std::vector<double> axial_stress_Pa, lateral_stress_Pa, relative_density;
  std::vector<bool> unloading;  // per output step: false loading, true unloading
};

struct ComparisonInput {
  Origin origin;
  engine::Json summary;  // {"metrics", "thresholds", "pass", ...}
  engine::Json params;
};

// Die-compaction reference (data/mcc/*.csv: axial_stress_Pa, relative_density,
// radial_to_axial_ratio), with its provenance label from the file's comment lines.
struct ReferenceCurve {
  std::filesystem::path file;
  std::string label;        // "derived", "tabulated" or "reference" when the file says neither
  std::string description;  // first comment line
  std::vector<double> axial_stress_Pa, relative_density,
      radial_to_axial_ratio;  // ratio: NaN if absent
};

struct ReportInputs {
  std::vector<CurveInput> curves;
  std::vector<FitInput> fits;
  std::vector<CompactionInput> compactions;
  std::vector<ComparisonInput> comparisons;
  std::optional<ReferenceCurve> reference;
};

// Reads every input of the task. Throws TaskError naming the file and dataset when an
// artifact lacks what the report needs.
ReportInputs ReadReportInputs(const engine::StageContext& ctx);

// Reads a reference CSV. Throws TaskError naming file:line on a malformed row.
ReferenceCurve ReadReferenceCsv(const std::filesystem::path& file);

}  // namespace mpdem::validate::report
