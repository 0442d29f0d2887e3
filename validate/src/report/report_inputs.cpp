#include "report_inputs.h"

#include <cctype>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

#include "mpdem/engine/error.h"
#include "mpdem/validate/compare.h"

namespace mpdem::validate::report {

namespace fs = std::filesystem;
using engine::Json;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

Origin MakeOrigin(const std::string& role, const engine::InputArtifact& in,
                  const engine::ArtifactReader& reader) {
  Origin o;
  o.role = role;
  o.stage = in.stage;
  o.label = in.label;
  o.kind = in.kind;
  o.key = in.key;
  o.version = in.version;
  const Json prov = reader.Provenance();
  if (prov.contains("code_version") && prov["code_version"].is_string())
    o.code_version = prov["code_version"];
  if (prov.contains("wall_seconds") && prov["wall_seconds"].is_number())
    o.wall_seconds = prov["wall_seconds"].get<double>();
  if (prov.contains("cpu_seconds") && prov["cpu_seconds"].is_number())
    o.cpu_seconds = prov["cpu_seconds"].get<double>();
  if (prov.contains("threads") && prov["threads"].is_number_integer())
    o.threads = prov["threads"].get<int>();
  o.input_keys = prov.contains("inputs") ? prov["inputs"] : Json::object();
  return o;
}

const std::vector<engine::InputArtifact>& Role(const engine::StageContext& ctx,
                                               const std::string& role) {
  static const std::vector<engine::InputArtifact> kNone;
  auto it = ctx.inputs.find(role);
  return it == ctx.inputs.end() ? kNone : it->second;
}

std::vector<double> ReadSeries(const engine::ArtifactReader& r, const std::string& name,
                               std::size_t* n) {
  if (!r.Has(name))
    throw TaskError(r.file().string() + ": not a die-compaction artifact (no dataset '" + name +
                    "')");
  std::vector<double> v = r.ReadDoubles(name);
  if (*n == 0) *n = v.size();
  if (v.size() != *n)
    throw TaskError(r.file().string() + ": dataset '" + name + "' has " + std::to_string(v.size()) +
                    " entries, expected " + std::to_string(*n) + " like the other time series");
  return v;
}

FitInput ReadFit(const engine::InputArtifact& in) {
  const engine::ArtifactReader r = in.Open();
  FitInput f;
  f.origin = MakeOrigin("fit", in, r);
  f.summary = r.Summary();
  const std::string where = r.file().string();
  if (!r.Has("case_names"))
    throw TaskError(where + ": not a fit artifact (no dataset 'case_names')");
  for (const std::string& name : r.ReadStrings("case_names")) {
    FitCase c;
    c.name = name;
    const std::string g = "cases/" + name + "/";
    std::vector<std::size_t> dims;
    c.force_data_N = r.ReadDoubles(g + "force_data_N", &dims);
    if (dims.size() != 2)
      throw TaskError(where + ": " + g + "force_data_N must be [rows x groups]");
    c.rows = dims[0];
    c.groups = dims[1];
    auto same_shape = [&](const std::string& ds) {
      std::vector<std::size_t> d;
      std::vector<double> v = r.ReadDoubles(g + ds, &d);
      if (d != dims)
        throw TaskError(where + ": " + g + ds + " must have the shape of force_data_N");
      return v;
    };
    c.force_model_N = same_shape("force_model_N");
    c.strain = same_shape("strain");
    c.loading_strain = r.ReadDoubles(g + "loading_strain");
    const std::vector<std::int64_t> used = r.ReadInts(g + "used");
    const std::vector<std::int64_t> group_of_plate = r.ReadInts(g + "group_of_plate");
    if (c.loading_strain.size() != c.rows || used.size() != c.rows ||
        group_of_plate.size() != calibrate::kPlates)
      throw TaskError(where + ": " + g +
                      "loading_strain/used must be [rows] and group_of_plate [12]");
    for (std::int64_t u : used) c.used.push_back(u != 0);
    // step_phase: absent from artifacts of calibrate.multipoint_fit version 3 and earlier, whose
    // rows are all loading.
    if (r.Has(g + "step_phase")) {
      const std::vector<std::int64_t> phase = r.ReadInts(g + "step_phase");
      if (phase.size() != c.rows) throw TaskError(where + ": " + g + "step_phase must be [rows]");
      for (std::int64_t p : phase) c.unloading.push_back(p == 1);
    } else {
      c.unloading.assign(c.rows, false);
    }
    c.group_plates.assign(c.groups, {});
    for (int a = 0; a < calibrate::kPlates; ++a) {
      const std::int64_t q = group_of_plate[a];
      if (q >= 0 && static_cast<std::size_t>(q) < c.groups) c.group_plates[q].push_back(a);
    }
    f.cases.push_back(std::move(c));
  }
  return f;
}

CompactionInput ReadCompaction(const engine::InputArtifact& in) {
  const engine::ArtifactReader r = in.Open();
  CompactionInput c;
  c.origin = MakeOrigin("compaction", in, r);
  c.summary = r.Summary();
  std::size_t n = 0;
  c.axial_stress_Pa = ReadSeries(r, "axial_stress_Pa", &n);
  c.lateral_stress_Pa = ReadSeries(r, "lateral_stress_Pa", &n);
  c.relative_density = ReadSeries(r, "relative_density", &n);
  c.unloading.assign(n, false);
  if (r.Has("phase")) {
    const std::vector<std::int64_t> phase = r.ReadInts("phase");
    if (phase.size() != n)
      throw TaskError(r.file().string() + ": dataset 'phase' must have one entry per output step");
    for (std::size_t i = 0; i < n; ++i) c.unloading[i] = phase[i] != 0;
  } else {
    // Without a phase marker the peak axial stress separates loading from unloading.
    std::size_t peak = 0;
    for (std::size_t i = 1; i < n; ++i)
      if (c.axial_stress_Pa[i] > c.axial_stress_Pa[peak]) peak = i;
    for (std::size_t i = peak + 1; i < n; ++i) c.unloading[i] = true;
  }
  return c;
}

}  // namespace

ReferenceCurve ReadReferenceCsv(const fs::path& file) {
  ReferenceTable table;
  try {
    table = validate::ReadReferenceCsv(file.string());
  } catch (const UserError& e) {
    throw TaskError(std::string("report: reference: ") + e.what());
  }
  ReferenceCurve ref;
  ref.file = file;
  ref.label = "reference";
  for (const std::string& line : table.comments) {
    // The provenance label is part of the file (data/mcc/README.md): keep it visible.
    std::string text = line.substr(line.find_first_not_of("# \t") == std::string::npos
                                       ? line.size()
                                       : line.find_first_not_of("# \t"));
    std::string upper = text;
    for (char& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    if (ref.description.empty()) ref.description = text;
    if (ref.label == "reference") {
      if (upper.find("DERIVED") != std::string::npos)
        ref.label = "derived";
      else if (upper.find("TABULATED") != std::string::npos)
        ref.label = "tabulated";
    }
  }
  try {
    ref.axial_stress_Pa = table.Column("axial_stress_Pa");
    ref.relative_density = table.Column("relative_density");
  } catch (const UserError& e) {
    throw TaskError(std::string("report: reference: ") + e.what());
  }
  ref.radial_to_axial_ratio.assign(ref.axial_stress_Pa.size(), kNaN);
  for (std::size_t c = 0; c < table.columns.size(); ++c)
    if (table.columns[c] == "radial_to_axial_ratio") ref.radial_to_axial_ratio = table.values[c];
  return ref;
}

ReportInputs ReadReportInputs(const engine::StageContext& ctx) {
  ReportInputs in;
  for (const auto& a : Role(ctx, "curves")) {
    const engine::ArtifactReader r = a.Open();
    in.curves.push_back({MakeOrigin("curves", a, r), calibrate::PlateCurves::Read(r), a.summary});
  }
  for (const auto& a : Role(ctx, "fit")) in.fits.push_back(ReadFit(a));
  for (const auto& a : Role(ctx, "compaction")) in.compactions.push_back(ReadCompaction(a));
  for (const auto& a : Role(ctx, "comparison")) {
    const engine::ArtifactReader r = a.Open();
    in.comparisons.push_back({MakeOrigin("comparison", a, r), r.Summary(), a.params});
  }
  // The reference: the report's own `reference`, else the one the comparison used.
  std::optional<fs::path> reference;
  if (ctx.params.contains("reference") && ctx.params["reference"].is_string())
    reference = ctx.params["reference"].get<std::string>();
  for (const ComparisonInput& c : in.comparisons) {
    if (reference) break;
    if (c.params.contains("reference") && c.params["reference"].is_string()) {
      const fs::path p = c.params["reference"].get<std::string>();
      if (p.is_absolute()) reference = p;
    }
  }
  if (reference) in.reference = ReadReferenceCsv(*reference);
  return in;
}

}  // namespace mpdem::validate::report
