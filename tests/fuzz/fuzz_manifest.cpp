// libFuzzer harness for the manifest parser and planner: the input is manifest text (JSON),
// optionally followed by a NUL byte and NUL-separated --set options. Every rejection must be a
// UserError whose message is one line of at most 700 bytes; anything else (another exception,
// a crash, a sanitizer report) is a finding.
//
// The planner is generic over stage kinds: the harness registers two kinds whose parameters
// cover every ParamType (integers of several widths, bounded and choice values, nullable,
// objects, any JSON, files) and every input form (single, fan-in, optional).
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "mpdem/engine/error.h"
#include "mpdem/engine/param_table.h"
#include "mpdem/engine/stage.h"
#include "plan.h"

namespace {

using mpdem::engine::InputSpec;
using mpdem::engine::Json;
using mpdem::engine::ParamSpec;
using mpdem::engine::ParamTable;
using mpdem::engine::ParamType;

struct Options {
  int count = 1;
  std::int64_t big = 0;
  std::uint8_t small = 3;
  double x = 1.0;
  bool flag = false;
  std::string mode = "a";
  std::optional<double> maybe;
  Json any = nullptr;
  Json obj = Json::object();
  Json file = nullptr;
};

const ParamTable<Options>& Table() {
  using O = Options;
  static const auto* t = &(*new ParamTable<O>)
      .Add("count", &O::count, {.minimum = 1, .doc = "an int >= 1"})
      .Add("big", &O::big, {.doc = "any int64"})
      .Add("small", &O::small, {.maximum = 200, .doc = "a byte <= 200"})
      .Add("x", &O::x, {.minimum = 0.0, .exclusive_minimum = true, .doc = "a number > 0"})
      .Add("flag", &O::flag, {.doc = "a boolean"})
      .Add("mode", &O::mode, {.choices = {"a", "b", "ratio"}, .doc = "a choice"})
      .Add("maybe", &O::maybe, {.doc = "a nullable number"})
      .Add("any", &O::any, {.doc = "any JSON", .type = ParamType::kAny, .nullable = true})
      .Add("obj", &O::obj, {.doc = "an object", .type = ParamType::kObject})
      .Add("file", &O::file, {.doc = "a file", .type = ParamType::kFile, .nullable = true});
  return *t;
}

class Kind final : public mpdem::engine::StageKind {
 public:
  Kind(std::string name, std::vector<InputSpec> inputs) : name_(std::move(name)), inputs_(std::move(inputs)) {}
  std::string name() const override { return name_; }
  int version() const override { return 1; }
  std::string doc() const override { return "fuzzing"; }
  std::vector<ParamSpec> params() const override { return Table().Specs(); }
  std::vector<InputSpec> inputs() const override { return inputs_; }
  std::optional<std::string> Check(const Json& params) const override {
    const Options o = Table().Read(params);  // what a stage's Run would read
    if (o.mode == "ratio" && !o.maybe) return "maybe: needed when mode is ratio";
    return std::nullopt;
  }
  Json Run(mpdem::engine::StageContext&) const override { std::abort(); }  // never run by the planner

 private:
  std::string name_;
  std::vector<InputSpec> inputs_;
};

const mpdem::engine::Registry& TheRegistry() {
  static auto* r = [] {
    auto* reg = new mpdem::engine::Registry;
    reg->Register(std::make_unique<Kind>("fz.source", std::vector<InputSpec>{}));
    reg->Register(std::make_unique<Kind>(
        "fz.sink", std::vector<InputSpec>{{.role = "one", .required = false, .kinds = {"fz.source", "fz.sink"}},
                                          {.role = "many", .required = false, .many = true}}));
    return reg;
  }();
  return *r;
}

std::filesystem::path g_dir;

void CheckMessage(const std::string& m) {
  if (m.find('\n') != std::string::npos || m.size() > 700) {
    std::fprintf(stderr, "bad message (%zu bytes): %.300s\n", m.size(), m.c_str());
    std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  std::string tmpl = (std::filesystem::temp_directory_path() / "mpdem-fuzz-XXXXXX").string();
  if (!mkdtemp(tmpl.data())) std::abort();
  g_dir = tmpl;
  std::ofstream(g_dir / "data.csv") << "case,step,plate,distance_m,force_N\n";
  std::filesystem::create_directory(g_dir / "dir");
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string input(reinterpret_cast<const char*>(data), size);
  const auto nul = input.find('\0');
  const std::string text = input.substr(0, nul);
  mpdem::engine::PlanOptions options;
  if (nul != std::string::npos) {
    std::size_t start = nul + 1;
    while (start <= input.size() && options.sets.size() < 4) {
      const auto end = input.find('\0', start);
      options.sets.push_back(input.substr(start, end == std::string::npos ? std::string::npos : end - start));
      if (end == std::string::npos) break;
      start = end + 1;
    }
  }
  try {
    const Json doc = mpdem::engine::ParseJsonText(text, "fuzz.json");
    const auto plan = mpdem::engine::BuildPlanFromJson(TheRegistry(), doc, "fuzz.json", g_dir, options);
    if (plan.tasks.size() > mpdem::engine::kMaxPlanTasks) std::abort();
  } catch (const mpdem::UserError& e) {
    CheckMessage(e.what());
  }
  return 0;
}
