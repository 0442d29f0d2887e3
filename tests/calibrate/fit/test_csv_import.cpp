// import.plate_curves: the CSV format and its error messages.
#include <gtest/gtest.h>

#include <cmath>
#include <sstream>

#include "mpdem/calibrate/fit/csv_import.h"
#include "mpdem/engine/error.h"

namespace mpdem::calibrate::fit {
namespace {

constexpr double kR = 5e-4, kE = 5e9, kNu = 0.4;

CsvImport Parse(const std::string& text, std::optional<std::string> which = std::nullopt) {
  std::istringstream in(text);
  return ParsePlateCurvesCsv(in, "curves.csv", which, kR, kE, kNu);
}

// The message of the UserError that parsing `text` throws ("" if none).
std::string Error(const std::string& text, std::optional<std::string> which = std::nullopt) {
  try {
    Parse(text, which);
  } catch (const UserError& e) {
    return e.what();
  }
  return "";
}

const std::string kTwoCases =
    "# produced by another code\n"
    "case,step,plate,distance_m,force_N\n"
    "uniaxial,1,6,4.9e-4,1.5\n"
    "uniaxial,0,0,5e-4,0\n"
    "uniaxial,0,6,5e-4,0\n"
    "uniaxial,1,0,4.9e-4,1.4\n"
    "\n"
    "triaxial,0,0,5e-4,0\n"
    "triaxial,1,0,4.9e-4,1.2\n";

TEST(CsvImport, ReadsOneCaseInStepOrder) {
  const CsvImport c = Parse(kTwoCases, "uniaxial");
  EXPECT_EQ(c.cases_in_file, (std::vector<std::string>{"uniaxial", "triaxial"}));
  EXPECT_EQ(c.rows, 4);
  EXPECT_EQ(c.step_number, (std::vector<int>{0, 1}));
  const PlateCurves& p = c.curves;
  EXPECT_EQ(p.case_name, "uniaxial");
  EXPECT_EQ(p.source, "import");
  EXPECT_EQ(p.steps(), 2);
  for (int a = 0; a < kPlates; ++a) EXPECT_EQ(p.present[a], a == 0 || a == 6) << a;
  EXPECT_DOUBLE_EQ(p.force(1, 0), 1.4);
  EXPECT_DOUBLE_EQ(p.force(1, 6), 1.5);
  EXPECT_NEAR(p.strain(1, 0), 0.02, 1e-12);
  EXPECT_NEAR(p.bulk_modulus_Pa, kE / (3 * (1 - 2 * kNu)), 1.0);
  EXPECT_TRUE(std::isnan(p.rate[0]));
}

TEST(CsvImport, SeveralCasesNeedTheCaseParameter) {
  EXPECT_NE(Error(kTwoCases).find("case: curves.csv holds 2 cases (uniaxial, triaxial)"), std::string::npos)
      << Error(kTwoCases);
  EXPECT_NE(Error(kTwoCases, "ratio:0").find("case: 'ratio:0' is not in curves.csv (cases: uniaxial, triaxial)"),
            std::string::npos);
  EXPECT_EQ(Parse(kTwoCases, "triaxial").curves.steps(), 2);
}

TEST(CsvImport, OneCaseNeedsNoCaseParameter) {
  const std::string text = "case,step,plate,distance_m,force_N\r\nt,0,3,5e-4,0\r\nt,1,3,4.99e-4,+2.0\r\n";
  const CsvImport c = Parse(text);
  EXPECT_EQ(c.curves.case_name, "t");
  EXPECT_DOUBLE_EQ(c.curves.force(1, 3), 2.0);
}

TEST(CsvImport, BadRowsNameTheLine) {
  const std::string h = "case,step,plate,distance_m,force_N\n";
  EXPECT_EQ(Error("case,step,plate,distance,force\n"),
            "curves.csv:1: expected the header 'case,step,plate,distance_m,force_N' as the first line that is not "
            "blank or a comment; this line has 5 comma-separated fields");
  EXPECT_EQ(Error(""), "curves.csv: empty file: expected the header 'case,step,plate,distance_m,force_N'");
  EXPECT_EQ(Error(h), "curves.csv: no data rows after the header");
  EXPECT_EQ(Error(h + "u,0,0,5e-4\n"),
            "curves.csv:2: expected 5 comma-separated fields (case,step,plate,distance_m,force_N), got 4");
  EXPECT_EQ(Error(h + "u,0,0,5e-4,1\nu,x,0,5e-4,1\n"), "curves.csv:3: step: expected an integer >= 0 (below 2^31), got 'x'");
  EXPECT_EQ(Error(h + "u,-1,0,5e-4,1\n"), "curves.csv:2: step: expected an integer >= 0 (below 2^31), got '-1'");
  EXPECT_EQ(Error(h + "u,0,12,5e-4,1\n"),
            "curves.csv:2: plate: expected an integer 0..11 (plate index of docs/design.md §3.4), got '12'");
  EXPECT_EQ(Error(h + "u,0,1.5,5e-4,1\n"),
            "curves.csv:2: plate: expected an integer 0..11 (plate index of docs/design.md §3.4), got '1.5'");
  EXPECT_EQ(Error(h + "u,0,0,abc,1\n"), "curves.csv:2: distance_m: expected a finite number, got 'abc'");
  EXPECT_EQ(Error(h + "u,0,0,5e-4,nan\n"), "curves.csv:2: force_N: expected a finite number, got 'nan'");
  EXPECT_EQ(Error(h + "u,0,0,5e-4,\n"), "curves.csv:2: force_N: expected a finite number, got ''");
  // Distances in millimetres instead of metres.
  EXPECT_NE(Error(h + "u,0,0,0.5,1\n").find("curves.csv:2: distance_m: 0.5 is not in (0, 2 radius_m = 0.001]"),
            std::string::npos);
  EXPECT_EQ(Error(h + "u,0,0,5e-4,1\nu,0,0,5e-4,2\n"), "curves.csv:3: case u, step 0, plate 0 repeats line 2");
  EXPECT_EQ(Error(h + "u,0,0,5e-4,1\nu,0,6,5e-4,1\nu,1,0,4.9e-4,2\n"),
            "curves.csv:4: case u, step 1 has no row for plate 6, which other steps of the case list (every "
            "step must list the same plates)");
  EXPECT_EQ(Error(h + ",0,0,5e-4,1\n"), "curves.csv:2: case: empty case name");
}

TEST(CsvImport, CurvesThatCannotBePlateCurvesAreRefused) {
  const std::string h = "case,step,plate,distance_m,force_N\n";
  EXPECT_EQ(Error(h + "u,0,0,5e-4,0\nu,1,0,4.9e-4,-2\n"),
            "curves.csv:3: force_N: -2 is negative; plate forces are positive in compression");
  EXPECT_EQ(Error(h + "u,0,0,5e-4,0\nu,1,0,4.9e-4,0\n"),
            "curves.csv: case u: every force_N is 0; a curve without force cannot be fitted");
  EXPECT_EQ(Error(h + "u,0,0,5e-4,0\nu,1,0,5.1e-4,1\n"),
            "curves.csv:3: distance_m: 0.00051 is beyond radius_m = 0.0005, where the plate does not touch the "
            "grain, but force_N is 1");
  EXPECT_EQ(Error(h + "u,0,0,5e-4,0\nu,4294967296,0,4.9e-4,1\n"),
            "curves.csv:3: step: expected an integer >= 0 (below 2^31), got '4294967296'");
  EXPECT_EQ(Error(h + "a\x1b[2Jb,0,0,5e-4,1\n"),
            "curves.csv:2: case: 'a\\x1b[2Jb' holds control characters or bytes that are not UTF-8");
  EXPECT_EQ(Error(h + "a\xff,0,0,5e-4,1\n"), "curves.csv:2: case: 'a\\xff' holds control characters or bytes that are not UTF-8");
  const std::string long_name(101, 'c'), long_number(10000, '7');
  const std::string name_shown(80, 'c'), number_shown(80, '7');
  EXPECT_EQ(Error(h + long_name + ",0,0,5e-4,1\n"),
            "curves.csv:2: case: '" + name_shown + "...' is longer than 100 bytes");
  // A long field is quoted short.
  EXPECT_EQ(Error(h + "u,0,0,5e-4," + long_number + "x\n"),
            "curves.csv:2: force_N: expected a finite number, got '" + number_shown + "...'");
}

TEST(CsvImport, JumpsAndPlatesBeyondTheRadiusAreWarnedAbout) {
  const std::string h = "case,step,plate,distance_m,force_N\n";
  const CsvImport c = Parse(h + "u,0,0,5.2e-4,0\nu,1,0,5e-4,0\nu,5,0,4.9e-4,2\n");
  ASSERT_EQ(c.warnings.size(), 2u);
  EXPECT_EQ(c.warnings[0], "curves.csv:4: case u: steps jump from 1 to 5 (allowed: steps need not be contiguous)");
  EXPECT_EQ(c.warnings[1],
            "curves.csv: case u: 1 rows have distance_m beyond radius_m = 0.0005 (the plate not yet touching; their "
            "force is 0)");
  EXPECT_TRUE(Parse(h + "u,0,0,5e-4,0\nu,1,0,4.9e-4,2\n").warnings.empty());
}

TEST(CsvImport, MaterialParametersAreChecked) {
  std::istringstream in("case,step,plate,distance_m,force_N\nu,0,0,5e-4,0\n");
  EXPECT_THROW(ParsePlateCurvesCsv(in, "x", std::nullopt, kR, kE, 0.5), UserError);
  EXPECT_THROW(ImportPlateCurvesCsv("/nonexistent/curves.csv", std::nullopt, kR, kE, kNu), UserError);
}

}  // namespace
}  // namespace mpdem::calibrate::fit
