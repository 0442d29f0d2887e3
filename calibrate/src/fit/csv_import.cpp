#include "mpdem/calibrate/fit/csv_import.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include "mpdem/engine/error.h"

namespace mpdem::calibrate::fit {

namespace {

using ::mpdem::EscapeControl;
using ::mpdem::Quoted;

constexpr const char* kHeader = "case,step,plate,distance_m,force_N";
// Case names are checked (valid UTF-8, no control characters, at most this long), so that
// messages can print them as they are.
constexpr std::size_t kMaxCaseName = 100;

// A list of case names for a message, cut after 200 bytes.
std::string Cut(const std::string& list) { return list.size() <= 200 ? list : list.substr(0, 200) + "..."; }

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

std::string Unquote(const std::string& s) {
  if (s.size() >= 2 && s.front() == '"' && s.back() == '"') return s.substr(1, s.size() - 2);
  return s;
}

std::vector<std::string> Split(const std::string& line) {
  std::vector<std::string> fields;
  std::string field;
  std::istringstream stream(line);
  while (std::getline(stream, field, ',')) fields.push_back(Trim(field));
  if (!line.empty() && line.back() == ',') fields.push_back("");
  return fields;
}

bool ParseInteger(const std::string& s, long long& out) {
  const char* end = s.data() + s.size();
  auto [ptr, ec] = std::from_chars(s.data(), end, out);
  return ec == std::errc() && ptr == end && !s.empty();
}

bool ParseNumber(const std::string& s, double& out) {
  if (s.empty()) return false;
  const char* begin = s.data() + (s.front() == '+' ? 1 : 0);  // from_chars rejects a leading '+'
  const char* end = s.data() + s.size();
  auto [ptr, ec] = std::from_chars(begin, end, out);
  return ec == std::errc() && ptr == end;
}

struct Row {
  int line;
  long long step;
  int plate;
  double distance, force;
};

std::string Fmt(double v) {
  std::ostringstream o;
  o.precision(6);
  o << v;
  return o.str();
}

}  // namespace

CsvImport ParsePlateCurvesCsv(std::istream& in, const std::string& source,
                              const std::optional<std::string>& case_name, double radius_m,
                              double youngs_modulus_Pa, double poisson_ratio) {
  if (!(radius_m > 0.0)) throw UserError("radius_m: must be > 0, got " + Fmt(radius_m));
  if (!(youngs_modulus_Pa > 0.0)) throw UserError("youngs_modulus_Pa: must be > 0, got " + Fmt(youngs_modulus_Pa));
  if (!(poisson_ratio > -1.0 && poisson_ratio < 0.5))
    throw UserError("poisson_ratio: must be in (-1, 0.5), got " + Fmt(poisson_ratio));
  CsvImport result;
  std::map<std::string, std::vector<Row>> rows_by_case;
  std::string line;
  int line_number = 0;
  bool header_seen = false;
  while (std::getline(in, line)) {
    ++line_number;
    const std::string text = Trim(line);
    if (text.empty() || text.front() == '#') continue;
    const std::string where = source + ":" + std::to_string(line_number) + ": ";
    if (!header_seen) {
      std::string header = text;
      header.erase(std::remove(header.begin(), header.end(), ' '), header.end());
      if (header.rfind("\xEF\xBB\xBF", 0) == 0) header.erase(0, 3);  // UTF-8 byte-order mark
      if (header != kHeader)
        // The line itself is not quoted: the file may be anything (a mistyped path to a
        // file that is not a CSV), and its content has no business in a message.
        throw UserError(where + "expected the header '" + std::string(kHeader) +
                        "' as the first line that is not blank or a comment; this line has " +
                        std::to_string(Split(text).size()) + " comma-separated fields");
      header_seen = true;
      continue;
    }
    const auto fields = Split(text);
    if (fields.size() != 5)
      throw UserError(where + "expected 5 comma-separated fields (" + kHeader + "), got " +
                      std::to_string(fields.size()));
    const std::string name = Unquote(fields[0]);
    if (name.empty()) throw UserError(where + "case: empty case name");
    if (EscapeControl(name) != name)
      throw UserError(where + "case: " + Quoted(name) + " holds control characters or bytes that are not UTF-8");
    if (name.size() > kMaxCaseName)
      throw UserError(where + "case: " + Quoted(name) + " is longer than " + std::to_string(kMaxCaseName) + " bytes");
    Row row{line_number, 0, 0, 0.0, 0.0};
    long long plate = 0;
    if (!ParseInteger(fields[1], row.step) || row.step < 0 || row.step > std::numeric_limits<int>::max())
      throw UserError(where + "step: expected an integer >= 0 (below 2^31), got " + Quoted(fields[1]));
    if (!ParseInteger(fields[2], plate) || plate < 0 || plate >= kPlates)
      throw UserError(where + "plate: expected an integer 0..11 (plate index of docs/design.md §3.4), got " + Quoted(fields[2]));
    row.plate = static_cast<int>(plate);
    if (!ParseNumber(fields[3], row.distance) || !std::isfinite(row.distance))
      throw UserError(where + "distance_m: expected a finite number, got " + Quoted(fields[3]));
    if (!ParseNumber(fields[4], row.force) || !std::isfinite(row.force))
      throw UserError(where + "force_N: expected a finite number, got " + Quoted(fields[4]));
    if (row.force < 0.0)
      throw UserError(where + "force_N: " + Fmt(row.force) + " is negative; plate forces are positive in compression");
    if (!(row.distance > 0.0) || row.distance > 2.0 * radius_m)
      throw UserError(where + "distance_m: " + Fmt(row.distance) + " is not in (0, 2 radius_m = " + Fmt(2.0 * radius_m) +
                      "]; distances are in metres from the grain centre, radius_m at first contact");
    if (row.distance > radius_m && row.force > 0.0)
      throw UserError(where + "distance_m: " + Fmt(row.distance) + " is beyond radius_m = " + Fmt(radius_m) +
                      ", where the plate does not touch the grain, but force_N is " + Fmt(row.force));
    if (!rows_by_case.count(name)) result.cases_in_file.push_back(name);
    rows_by_case[name].push_back(row);
  }
  if (!header_seen) throw UserError(source + ": empty file: expected the header '" + std::string(kHeader) + "'");
  if (result.cases_in_file.empty()) throw UserError(source + ": no data rows after the header");

  std::string chosen;
  if (case_name) {
    if (!rows_by_case.count(*case_name)) {
      std::string all;
      for (const auto& c : result.cases_in_file) all += (all.empty() ? "" : ", ") + c;
      throw UserError("case: " + Quoted(*case_name) + " is not in " + source + " (cases: " + Cut(all) + ")");
    }
    chosen = *case_name;
  } else {
    if (result.cases_in_file.size() > 1) {
      std::string all;
      for (const auto& c : result.cases_in_file) all += (all.empty() ? "" : ", ") + c;
      throw UserError("case: " + source + " holds " + std::to_string(result.cases_in_file.size()) +
                      " cases (" + Cut(all) + "); choose one with the case parameter");
    }
    chosen = result.cases_in_file.front();
  }

  // Steps ascending; every step must list the same plates, once each.
  const std::vector<Row>& rows = rows_by_case.at(chosen);
  std::map<long long, std::map<int, const Row*>> by_step;
  std::set<int> plates;
  for (const Row& r : rows) {
    auto& step = by_step[r.step];
    if (step.count(r.plate))
      throw UserError(source + ":" + std::to_string(r.line) + ": case " + chosen + ", step " + std::to_string(r.step) +
                      ", plate " + std::to_string(r.plate) + " repeats line " + std::to_string(step.at(r.plate)->line));
    step[r.plate] = &r;
    plates.insert(r.plate);
  }
  for (const auto& [step, members] : by_step)
    for (int a : plates)
      if (!members.count(a))
        throw UserError(source + ":" + std::to_string(members.begin()->second->line) + ": case " + chosen + ", step " +
                        std::to_string(step) + " has no row for plate " + std::to_string(a) +
                        ", which other steps of the case list (every step must list the same plates)");

  bool any_force = false;
  for (const Row& r : rows) any_force |= r.force > 0.0;
  if (!any_force)
    throw UserError(source + ": case " + chosen + ": every force_N is 0; a curve without force cannot be fitted");
  long long previous = -1;
  for (const auto& [step, members] : by_step) {
    if (previous >= 0 && step > previous + 1)
      result.warnings.push_back(source + ":" + std::to_string(members.begin()->second->line) + ": case " + chosen +
                                ": steps jump from " + std::to_string(previous) + " to " + std::to_string(step) +
                                " (allowed: steps need not be contiguous)");
    previous = step;
  }
  int beyond = 0;
  for (const Row& r : rows) beyond += r.distance > radius_m;
  if (beyond > 0)
    result.warnings.push_back(source + ": case " + chosen + ": " + std::to_string(beyond) +
                              " rows have distance_m beyond radius_m = " + Fmt(radius_m) +
                              " (the plate not yet touching; their force is 0)");

  PlateCurves& c = result.curves;
  c.case_name = chosen;
  c.source = "import";
  c.SetMaterial(radius_m, youngs_modulus_Pa, poisson_ratio);
  c.present.fill(false);
  for (int a : plates) c.present[a] = true;
  c.rate.fill(std::numeric_limits<double>::quiet_NaN());
  const std::size_t steps = by_step.size();
  c.distance_m.assign(steps * kPlates, std::numeric_limits<double>::quiet_NaN());
  c.force_N.assign(steps * kPlates, std::numeric_limits<double>::quiet_NaN());
  c.step_valid.assign(steps, true);
  std::size_t s = 0;
  for (const auto& [step, members] : by_step) {
    result.step_number.push_back(static_cast<int>(step));
    for (const auto& [a, row] : members) {
      c.distance_m[s * kPlates + a] = row->distance;
      c.force_N[s * kPlates + a] = row->force;
    }
    ++s;
  }
  result.rows = static_cast<int>(rows.size());
  return result;
}

CsvImport ImportPlateCurvesCsv(const std::filesystem::path& file, const std::optional<std::string>& case_name,
                               double radius_m, double youngs_modulus_Pa, double poisson_ratio) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec)) throw UserError("file: " + file.string() + " is not a regular file");
  std::ifstream in(file);
  if (!in) throw UserError("file: cannot open " + file.string());
  return ParsePlateCurvesCsv(in, file.string(), case_name, radius_m, youngs_modulus_Pa, poisson_ratio);
}

}  // namespace mpdem::calibrate::fit
