// Plate curves from a CSV file written by another code or an experiment (stage
// import.plate_curves).
//
// Format: a header line `case,step,plate,distance_m,force_N`, then one row per present plate
// and step:
//   case        loading-case name (UTF-8 text without commas or control characters, at most
//               100 bytes; surrounding quotes are removed)
//   step        integer >= 0; steps need not be contiguous and rows may come in any order
//   plate       0..11, the plate indices of docs/design.md §3.4
//   distance_m  distance of the plate from the grain centre, R at first contact (u = R - d)
//   force_N     force on the plate, positive in compression (a negative force is an error;
//               a case whose forces are all 0 too)
// Blank lines and lines starting with '#' are ignored (comments). A file may hold several
// cases: the `case` parameter chooses one; it may be omitted only when the file holds one.
// Within a case every step must list the same set of plates (the present plates). A plate at
// distance_m beyond R does not touch the grain: its force must be 0 (warned about); steps that
// jump (5, then 9) are warned about.
#pragma once

#include <filesystem>
#include <istream>
#include <optional>
#include <string>
#include <vector>

#include "mpdem/calibrate/plate_curves.h"

namespace mpdem::calibrate::fit {

struct CsvImport {
  PlateCurves curves;
  std::vector<std::string> cases_in_file;  // in order of first appearance
  std::vector<int> step_number;            // the file's step numbers, ascending
  int rows = 0;                            // data rows of the chosen case
  std::vector<std::string> warnings;       // "source[:LINE]: ..." (the stage logs them)
};

// Parses `in`; `source` names the input in messages ("path/file.csv"). Throws UserError
// "source:LINE: why" for a bad row, and "source: why" for a problem of the whole file.
CsvImport ParsePlateCurvesCsv(std::istream& in, const std::string& source,
                              const std::optional<std::string>& case_name, double radius_m,
                              double youngs_modulus_Pa, double poisson_ratio);

CsvImport ImportPlateCurvesCsv(const std::filesystem::path& file,
                               const std::optional<std::string>& case_name, double radius_m,
                               double youngs_modulus_Pa, double poisson_ratio);

}  // namespace mpdem::calibrate::fit
