#include "plan.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <functional>
#include <set>
#include <sstream>
#include <unordered_map>

#include "canonical_json.h"
#include "mpdem/engine/error.h"

namespace mpdem::engine {

namespace fs = std::filesystem;

// ---------------------------------------------------------------- helpers

std::string NearestName(const std::string& name, const std::vector<std::string>& candidates) {
  std::string best;
  std::size_t best_d = std::string::npos;
  for (const auto& c : candidates) {
    // Levenshtein distance, one row.
    std::vector<std::size_t> row(c.size() + 1);
    for (std::size_t j = 0; j <= c.size(); ++j) row[j] = j;
    for (std::size_t i = 1; i <= name.size(); ++i) {
      std::size_t diag = row[0];
      row[0] = i;
      for (std::size_t j = 1; j <= c.size(); ++j) {
        const std::size_t up = row[j];
        row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (name[i - 1] == c[j - 1] ? 0 : 1)});
        diag = up;
      }
    }
    if (row[c.size()] < best_d) {
      best_d = row[c.size()];
      best = c;
    }
  }
  const std::size_t limit = std::max<std::size_t>(2, name.size() / 3);
  return best_d <= limit ? best : "";
}

namespace {

std::string Suggest(const std::string& name, const std::vector<std::string>& candidates) {
  if (name.size() > 100) return "";  // no name is that long: nothing to suggest
  const std::string n = NearestName(name, candidates);
  return n.empty() ? "" : " (did you mean '" + n + "'?)";
}

std::string TypeName(const Json& v) {
  switch (v.type()) {
    case Json::value_t::null: return "null";
    case Json::value_t::boolean: return "a boolean";
    case Json::value_t::number_integer:
    case Json::value_t::number_unsigned: return "an integer";
    case Json::value_t::number_float: return "a number";
    case Json::value_t::string: return "a string";
    case Json::value_t::array: return "an array";
    case Json::value_t::object: return "an object";
    default: return "an unsupported value";
  }
}

std::string Short(const Json& v) {
  std::string s = v.dump(-1, ' ', false, Json::error_handler_t::replace);
  if (s.size() > 60) s = s.substr(0, 57) + "...";
  return EscapeControl(s);
}

std::string Join(const std::vector<std::string>& items, const std::string& sep) {
  std::string out;
  for (std::size_t i = 0; i < items.size(); ++i) out += (i ? sep : "") + items[i];
  return out;
}

std::string FormatBound(double b) { return FormatNumber(b); }

// A JSON path for a message: escaped, each key cut after 40 bytes, the whole after 200.
std::string ShortPath(const std::string& path) {
  std::string out, part;
  auto flush = [&] {
    out += EscapeControl(part.size() > 40 ? part.substr(0, 40) + "..." : part);
    part.clear();
  };
  for (char c : path) {
    if (c == '.') {
      flush();
      out += '.';
    } else {
      part += c;
    }
  }
  flush();
  return out.size() > 200 ? out.substr(0, 200) + "..." : out;
}

// The reason part of a message, cut after 400 bytes (its quoted values are short already;
// this bounds what a manifest's names could add).
std::string Capped(const std::string& why) { return why.size() > 400 ? why.substr(0, 397) + "..." : why; }

// Manifest-wide context for messages and file hashing.
struct Context {
  const Registry& registry;
  std::string display;
  fs::path base_dir;
  std::string prefix;  // a fragment's JSON path in its manifest ("" for a manifest)
  std::string note;    // a fragment's task and evaluation, appended to every message
  std::map<std::string, std::string> file_hash;  // absolute path -> content SHA-256
  std::map<std::pair<std::string, std::string>, std::string> set_origin;  // (stage, param) -> "--set ..."
  std::set<std::string> sweep_emptied_by_set;  // stages whose every swept param got a --set

  [[noreturn]] void Fail(const std::string& json_path, const std::string& why) const {
    const std::string path = prefix.empty() ? json_path : json_path.empty() ? prefix : prefix + "." + json_path;
    throw UserError(display + ": " + ShortPath(path) + ": " + Capped(why) + (note.empty() ? "" : " (" + note + ")"));
  }
  // Where a parameter value came from: the manifest path or the --set option.
  std::string Where(const std::string& stage, const std::string& param) const {
    auto it = set_origin.find({stage, param});
    const std::string path = "stages." + stage + ".params." + param;
    return it == set_origin.end() ? path : path + " (from " + it->second + ")";
  }
  const std::string& HashFile(const fs::path& abs, const std::string& json_path) {
    auto it = file_hash.find(abs.string());
    if (it != file_hash.end()) return it->second;
    const std::string kind = NonRegularFileKind(abs, true);
    if (kind == "missing") Fail(json_path, "file not found: " + abs.string());
    if (!kind.empty()) Fail(json_path, abs.string() + " is " + kind + ", not a regular file");
    try {
      return file_hash[abs.string()] = FileSha256Hex(abs);
    } catch (const std::exception& e) {
      Fail(json_path, e.what());
    }
  }
};

// Checks one value against its spec; normalises integers written as 1e3 or 2.0.
std::optional<std::string> CheckValue(const ParamSpec& p, Json& v) {
  if (v.is_null()) {
    if (p.nullable) return std::nullopt;
    return "must not be null (expected " + ToString(p.type) + ")";
  }
  switch (p.type) {
    case ParamType::kBool:
      if (!v.is_boolean()) return "expected a boolean, got " + TypeName(v) + " " + Short(v);
      return std::nullopt;
    case ParamType::kInteger:
      if (v.is_number_float()) {
        const double d = v.get<double>();
        if (std::isfinite(d) && d == std::floor(d) && std::abs(d) < 9.007199254740992e15)
          v = static_cast<std::int64_t>(d);
      }
      if (!v.is_number_integer()) return "expected an integer, got " + TypeName(v) + " " + Short(v);
      if (v.is_number_unsigned() && v.get<std::uint64_t>() > static_cast<std::uint64_t>(INT64_MAX))
        return "value " + v.dump() + " does not fit a 64-bit signed integer";
      break;
    case ParamType::kNumber:
      if (!v.is_number()) return "expected a number, got " + TypeName(v) + " " + Short(v);
      if (!std::isfinite(v.get<double>())) return "must be finite";
      if (std::fpclassify(v.get<double>()) == FP_SUBNORMAL)
        return "value " + FormatNumber(v.get<double>()) + " is subnormal (below 2.2e-308, the smallest normal double)";
      break;
    case ParamType::kString:
      if (!v.is_string()) return "expected a string, got " + TypeName(v) + " " + Short(v);
      if (!p.choices.empty() &&
          std::find(p.choices.begin(), p.choices.end(), v.get<std::string>()) == p.choices.end())
        return Quoted(v.get<std::string>()) + " is not one of: " + Join(p.choices, ", ") +
               Suggest(v.get<std::string>(), p.choices);
      return std::nullopt;
    case ParamType::kArray:
      if (!v.is_array()) return "expected an array, got " + TypeName(v) + " " + Short(v);
      return std::nullopt;
    case ParamType::kObject:
      if (!v.is_object()) return "expected an object, got " + TypeName(v) + " " + Short(v);
      return std::nullopt;
    case ParamType::kFile:
      if (!v.is_string() || v.get<std::string>().empty())
        return "expected a file path (string), got " + TypeName(v) + " " + Short(v);
      return std::nullopt;
    case ParamType::kAny: return std::nullopt;
  }
  const double d = v.get<double>();
  const std::string shown = v.is_number_integer() ? v.dump() : FormatNumber(d);  // integers exactly
  if (p.minimum && (p.exclusive_minimum ? !(d > *p.minimum) : !(d >= *p.minimum)))
    return "value " + shown + " is out of bounds: must be " +
           (p.exclusive_minimum ? "> " : ">= ") + FormatBound(*p.minimum);
  if (p.maximum && (p.exclusive_maximum ? !(d < *p.maximum) : !(d <= *p.maximum)))
    return "value " + shown + " is out of bounds: must be " +
           (p.exclusive_maximum ? "< " : "<= ") + FormatBound(*p.maximum);
  return std::nullopt;
}

struct StageDecl {
  std::string name;
  const StageKind* kind = nullptr;
  std::vector<ParamSpec> specs;
  std::vector<InputSpec> input_specs;
  Json params = Json::object();                      // as written (+ --set)
  std::vector<std::pair<std::string, Json>> sweep;   // param -> values, sorted by name
  // role -> (upstream stages, many semantics)
  std::map<std::string, std::pair<std::vector<std::string>, bool>> inputs;
  std::vector<int> task_indices;
};

const ParamSpec* FindSpec(const StageDecl& s, const std::string& name) {
  for (const auto& p : s.specs)
    if (p.name == name) return &p;
  return nullptr;
}

std::vector<std::string> SpecNames(const StageDecl& s) {
  std::vector<std::string> names;
  for (const auto& p : s.specs) names.push_back(p.name);
  return names;
}

const InputSpec* FindInputSpec(const StageDecl& s, const std::string& role) {
  for (const auto& in : s.input_specs)
    if (in.role == role || in.role == "*") return &in;
  return nullptr;
}

std::string CoordText(const Json& v) {
  return v.is_string() ? v.get<std::string>() : CanonicalJson(v);
}

// Resolves kFile values: absolute path in params, {"sha256"} in the key, both in the lock.
void ResolveFile(Context& ctx, const std::string& where, const fs::path& base, Json& value,
                 Json& key_value, Json& lock_value) {
  if (value.is_null()) {
    key_value = lock_value = value;
    return;
  }
  fs::path p = value.get<std::string>();
  if (p.is_relative()) p = base / p;
  p = p.lexically_normal();
  const std::string& hash = ctx.HashFile(p, where);
  value = p.string();
  key_value = Json{{"sha256", hash}};
  lock_value = Json{{"path", p.string()}, {"sha256", hash}};
}

Json ApplySet(const std::string& text, Json& manifest, Context& ctx) {
  const std::string what = "--set " + Quoted(text);
  const auto eq = text.find('=');
  const auto dot = text.find('.');
  if (eq == std::string::npos || dot == std::string::npos || dot > eq || dot == 0 || dot + 1 == eq)
    throw UserError(what + ": expected STAGE.PARAM=VALUE");
  const std::string stage = text.substr(0, dot), param = text.substr(dot + 1, eq - dot - 1);
  const std::string raw = text.substr(eq + 1);
  Json& stages = manifest["stages"];
  if (!stages.is_object() || !stages.contains(stage)) {
    std::vector<std::string> names;
    if (stages.is_object())
      for (auto it = stages.begin(); it != stages.end(); ++it) names.push_back(it.key());
    throw UserError(what + ": unknown stage " + Quoted(stage) + Suggest(stage, names));
  }
  Json value;
  try {
    value = ParseJsonText(raw, what);
  } catch (const JsonSyntaxError&) {
    value = raw;  // not JSON: a plain string
  }
  Json& s = stages[stage];
  if (!s.is_object()) return value;  // reported by the stage check
  if (!s.contains("params")) s["params"] = Json::object();
  if (s["params"].is_object()) s["params"][param] = value;
  // A --set on a swept parameter replaces the sweep by that single value.
  if (s.contains("sweep") && s["sweep"].is_object() && s["sweep"].contains(param)) {
    s["sweep"].erase(param);
    if (s["sweep"].empty()) ctx.sweep_emptied_by_set.insert(stage);
  }
  ctx.set_origin[{stage, param}] = "--set " + stage + "." + param;
  return value;
}

}  // namespace

namespace {

// The JSON path of the value being parsed, kept by the parser callback.
class JsonPathTracker {
 public:
  std::string Text() const {
    std::string out;
    for (const auto& f : frames_) {
      if (f.object) {
        if (!f.key) continue;
        out += (out.empty() ? "" : ".") + (f.key->size() > 40 ? f.key->substr(0, 40) + "..." : *f.key);
      } else {
        out += "[" + std::to_string(f.index) + "]";
      }
    }
    if (out.size() > 200) out = out.substr(0, 200) + "...";
    return out.empty() ? "(root)" : EscapeControl(out);
  }
  std::size_t depth() const { return frames_.size(); }
  void Open(bool object) { frames_.push_back({object, std::nullopt, 0, {}}); }
  void Close() {
    frames_.pop_back();
    ValueDone();
  }
  // False when the key is already in this object.
  bool Key(const std::string& key) {
    Frame& f = frames_.back();
    f.key = key;
    return f.keys.insert(key).second;
  }
  void ValueDone() {
    if (!frames_.empty() && !frames_.back().object) ++frames_.back().index;
  }

 private:
  struct Frame {
    bool object;
    std::optional<std::string> key;
    std::size_t index;
    std::set<std::string> keys;
  };
  std::vector<Frame> frames_;
};

}  // namespace

Json ParseJsonText(const std::string& text, const std::string& display_name) {
  JsonPathTracker path;
  auto fail = [&](const std::string& why) -> bool {
    throw UserError(display_name + ": " + path.Text() + ": " + why);
  };
  const Json::parser_callback_t check = [&](int, Json::parse_event_t event, Json& parsed) {
    switch (event) {
      case Json::parse_event_t::object_start:
      case Json::parse_event_t::array_start:
        if (path.depth() >= static_cast<std::size_t>(kMaxJsonDepth))
          fail("nested deeper than " + std::to_string(kMaxJsonDepth) + " levels of arrays and objects (the limit)");
        path.Open(event == Json::parse_event_t::object_start);
        break;
      case Json::parse_event_t::key:
        if (!path.Key(parsed.get<std::string>())) fail("duplicate key (a key may appear once in an object)");
        break;
      case Json::parse_event_t::object_end:
      case Json::parse_event_t::array_end: path.Close(); break;
      case Json::parse_event_t::value:
        if (parsed.is_number_float() && std::fpclassify(parsed.get<double>()) == FP_SUBNORMAL)
          fail("number " + FormatNumber(parsed.get<double>()) +
               " is subnormal (below 2.2e-308, the smallest normal double)");
        path.ValueDone();
        break;
    }
    return true;
  };
  try {
    return Json::parse(text, check);
  } catch (const Json::out_of_range&) {
    // nlohmann's 406 "number overflow" (1e999): the number is not echoed (it may be huge).
    throw UserError(display_name + ": " + path.Text() + ": number out of range (too large for a double)");
  } catch (const Json::parse_error& e) {
    // nlohmann reports a byte offset; users want line:column (1-based).
    std::size_t line = 1, column = 1;
    const std::size_t end = std::min<std::size_t>(e.byte == 0 ? 0 : e.byte - 1, text.size());
    for (std::size_t i = 0; i < end; ++i) {
      if (text[i] == '\n') {
        ++line;
        column = 1;
      } else {
        ++column;
      }
    }
    std::string why = e.what();
    const auto pos = why.find("parse error");
    if (pos != std::string::npos) why = why.substr(pos);
    // Drop nlohmann's "[json.exception.parse_error.101] " prefix and its byte position.
    const auto colon = why.find(": ");
    if (colon != std::string::npos) why = why.substr(colon + 2);
    // The last token read is quoted by nlohmann; it can be long or hold control bytes.
    // "...; last read: 'TOKEN'[; expected ...]": the token is cut and escaped.
    const auto last = why.find("; last read: '");
    const auto close = why.rfind('\'');
    if (last != std::string::npos && close != std::string::npos && close >= last + 14) {
      const std::string token = why.substr(last + 14, close - last - 14);
      why = why.substr(0, last) + "; last read: " + Quoted(token, 40) + why.substr(close + 1);
    }
    throw JsonSyntaxError(display_name + ":" + std::to_string(line) + ":" + std::to_string(column) +
                          ": invalid JSON: " + EscapeControl(why));
  }
}

std::string TaskKey(const std::string& kind, int version, const Json& key_params,
                    const Json& input_keys, std::string* key_document) {
  const Json doc = {{"kind", kind}, {"version", version}, {"params", key_params},
                    {"inputs", input_keys}};
  std::string canonical = CanonicalJson(doc);
  std::string key = Sha256Hex(canonical);
  if (key_document) *key_document = std::move(canonical);
  return key;
}

Json Task::InputKeys(const std::vector<Task>& all) const {
  Json out = Json::object();
  for (const auto& [role, indices] : inputs) {
    if (input_is_many.at(role)) {
      Json keys = Json::array();
      for (int i : indices) keys.push_back(all[i].key);
      out[role] = keys;
    } else {
      out[role] = all[indices.front()].key;
    }
  }
  return out;
}

Plan BuildPlan(const Registry& registry, const fs::path& manifest, const PlanOptions& options) {
  const std::string display = manifest.string();
  std::ifstream in(manifest, std::ios::binary);
  if (!in) throw UserError(display + ": cannot read the manifest");
  std::stringstream buffer;
  buffer << in.rdbuf();
  const std::string text = buffer.str();
  Json doc = ParseJsonText(text, display);
  fs::path abs = fs::absolute(manifest).lexically_normal();
  Plan plan = BuildPlanFromJson(registry, doc, display, abs.parent_path(), options);
  plan.manifest_path = abs;
  plan.manifest_sha256 = Sha256Hex(text);
  return plan;
}

namespace {

bool IsPlaceholderName(const std::string& name) {
  if (name.empty() || !(std::isalpha(static_cast<unsigned char>(name[0])) || name[0] == '_')) return false;
  for (char c : name)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_')) return false;
  return true;
}

// Substitutes placeholders (see SubstituteFragment); fail(path, why) does not return.
Json Substitute(const Json& fragment, const Json& values,
                const std::function<void(const std::string&, const std::string&)>& fail) {
  if (!fragment.is_object()) fail("(root)", "expected a fragment {\"stages\": {...}}, got " + TypeName(fragment));
  if (!values.is_object()) fail("(root)", "an evaluation's values must be an object {VAR: value}, got " + TypeName(values));
  for (auto it = values.begin(); it != values.end(); ++it)
    if (!IsPlaceholderName(it.key()))
      fail("(values)", Quoted(it.key()) + " is not a placeholder name ([A-Za-z_][A-Za-z0-9_]*)");
  std::set<std::string> used;
  std::function<Json(const Json&, const std::string&)> walk = [&](const Json& v, const std::string& path) -> Json {
    if (v.is_string()) {
      const std::string& text = v.get_ref<const std::string&>();
      // "$${VAR}" is a nested fragment's placeholder: it stays, one level less escaped.
      if (text.rfind("$${", 0) == 0) return Json(text.substr(1));
      const auto at = text.find("${");
      if (at == std::string::npos) return v;
      const std::string name = text.size() > 3 && at == 0 && text.back() == '}' ? text.substr(2, text.size() - 3) : "";
      if (name.empty() || name.find_first_of("${}") != std::string::npos)
        fail(path, Quoted(text) + ": a placeholder stands for a whole value, written \"${VAR}\"");
      if (!IsPlaceholderName(name)) fail(path, Quoted(name) + " is not a placeholder name ([A-Za-z_][A-Za-z0-9_]*)");
      if (!values.contains(name)) {
        std::vector<std::string> names;
        for (auto it = values.begin(); it != values.end(); ++it) names.push_back(it.key());
        fail(path, "placeholder ${" + name + "} has no value" +
                       (names.empty() ? " (the evaluation gives none)" : " (the evaluation gives: " + Join(names, ", ") + ")"));
      }
      used.insert(name);
      return values[name];
    }
    if (v.is_object()) {
      Json out = Json::object();
      for (auto it = v.begin(); it != v.end(); ++it) {
        if (it.key().find("${") != std::string::npos)
          fail(path.empty() ? it.key() : path + "." + it.key(), "placeholders stand for values, not for names");
        out[it.key()] = walk(it.value(), path.empty() ? it.key() : path + "." + it.key());
      }
      return out;
    }
    if (v.is_array()) {
      Json out = Json::array();
      for (std::size_t i = 0; i < v.size(); ++i) out.push_back(walk(v[i], path + "[" + std::to_string(i) + "]"));
      return out;
    }
    return v;
  };
  Json out = walk(fragment, "");
  for (auto it = values.begin(); it != values.end(); ++it)
    if (!used.count(it.key())) fail("(values)", "value " + it.key() + " given, but the fragment has no placeholder ${" + it.key() + "}");
  return out;
}

Plan BuildPlanIn(Context& ctx, const Json& manifest_in, const PlanOptions& options);

}  // namespace

void MakeChildOf(Task& child, const Task& parent, int evaluation) {
  child.stage = parent.stage + "/" + child.stage;
  child.label = parent.label + "/e" + std::to_string(evaluation) + "/" + child.label;
}

Json SubstituteFragment(const Json& fragment, const Json& values) {
  return Substitute(fragment, values, [](const std::string& path, const std::string& why) {
    throw UserError(ShortPath(path) + ": " + Capped(why));
  });
}

Plan PlanEvaluation(const Registry& registry, const Json& fragment, const Json& values, const std::string& display,
                    const std::string& where, const std::string& note, const fs::path& base_dir) {
  Context ctx{registry, display, base_dir, where, note, {}, {}, {}};
  const Json doc = Substitute(fragment, values, [&](const std::string& path, const std::string& why) {
    if (path == "(values)") ctx.Fail("", why);
    ctx.Fail(path, why);
  });
  if (doc.contains("pipeline")) ctx.Fail("pipeline", "a fragment has no pipeline name (it runs inside one)");
  Plan plan = BuildPlanIn(ctx, doc, PlanOptions{});
  plan.manifest_display = display;
  plan.manifest_path = base_dir / display;
  return plan;
}

Plan BuildPlanFromJson(const Registry& registry, const Json& manifest_in,
                       const std::string& display, const fs::path& base_dir,
                       const PlanOptions& options) {
  Context ctx{registry, display, base_dir, "", "", {}, {}, {}};
  return BuildPlanIn(ctx, manifest_in, options);
}

namespace {

Plan BuildPlanIn(Context& ctx, const Json& manifest_in, const PlanOptions& options) {
  const Registry& registry = ctx.registry;
  const std::string& display = ctx.display;
  const fs::path& base_dir = ctx.base_dir;
  Json manifest = manifest_in;
  if (!manifest.is_object()) ctx.Fail("(root)", "expected an object, got " + TypeName(manifest));
  for (auto it = manifest.begin(); it != manifest.end(); ++it)
    if (it.key() != "pipeline" && it.key() != "stages" && it.key() != "description")
      ctx.Fail(it.key(), "unknown key" + Suggest(it.key(), {"pipeline", "stages", "description"}) +
                             " (allowed: pipeline, stages, description)");
  if (!manifest.contains("stages")) ctx.Fail("stages", "missing (the manifest must list its stages)");
  if (!manifest["stages"].is_object() || manifest["stages"].empty())
    ctx.Fail("stages", "expected a non-empty object of stages");
  if (manifest.contains("pipeline") && !manifest["pipeline"].is_string())
    ctx.Fail("pipeline", "expected a string");
  if (manifest.contains("description") && !manifest["description"].is_string())
    ctx.Fail("description", "expected a string");
  for (const auto& set : options.sets) ApplySet(set, manifest, ctx);

  Plan plan;
  plan.manifest_display = display;
  plan.manifest_path = base_dir / display;
  plan.pipeline = manifest.value("pipeline", "");
  plan.options = options;

  // ---- declarations
  std::map<std::string, StageDecl> decls;
  std::vector<std::string> stage_names;
  for (auto it = manifest["stages"].begin(); it != manifest["stages"].end(); ++it)
    stage_names.push_back(it.key());
  for (auto it = manifest["stages"].begin(); it != manifest["stages"].end(); ++it) {
    const std::string& name = it.key();
    const std::string path = "stages." + name;
    const Json& s = it.value();
    if (name.empty() || name.find_first_of(".[]=, \t\n") != std::string::npos || EscapeControl(name) != name ||
        name.size() > 100)
      ctx.Fail(path, "stage names may not be empty, longer than 100 bytes, or contain '.', '[', ']', '=', ',', "
                     "spaces, control characters or invalid UTF-8");
    if (!s.is_object()) ctx.Fail(path, "expected an object with \"kind\", got " + TypeName(s));
    for (auto k = s.begin(); k != s.end(); ++k)
      if (k.key() != "kind" && k.key() != "params" && k.key() != "inputs" && k.key() != "sweep" &&
          k.key() != "description")
        ctx.Fail(path + "." + k.key(),
                 "unknown key" + Suggest(k.key(), {"kind", "params", "inputs", "sweep", "description"}) +
                     " (allowed: kind, params, inputs, sweep, description)");
    if (!s.contains("kind") || !s["kind"].is_string()) ctx.Fail(path + ".kind", "missing or not a string");
    const std::string kind_name = s["kind"].get<std::string>();
    StageDecl d;
    d.name = name;
    d.kind = registry.Find(kind_name);
    if (!d.kind)
      ctx.Fail(path + ".kind", "unknown stage kind " + Quoted(kind_name) +
                                   Suggest(kind_name, registry.Names()) + "; `mpdem stages` lists them");
    d.specs = d.kind->params();
    d.input_specs = d.kind->inputs();
    if (s.contains("params")) {
      if (!s["params"].is_object()) ctx.Fail(path + ".params", "expected an object, got " + TypeName(s["params"]));
      d.params = s["params"];
      for (auto p = d.params.begin(); p != d.params.end(); ++p)
        if (!FindSpec(d, p.key()))
          ctx.Fail(ctx.Where(name, p.key()), "unknown parameter " + Quoted(p.key()) + " of " + kind_name +
                                                 Suggest(p.key(), SpecNames(d)));
    }
    if (s.contains("sweep")) {
      const Json& sw = s["sweep"];
      if (!sw.is_object()) ctx.Fail(path + ".sweep", "expected an object {PARAM: [values]}, got " + TypeName(sw));
      if (sw.empty() && !ctx.sweep_emptied_by_set.count(name)) {
        ctx.Fail(path + ".sweep", "empty sweep (list at least one parameter with values)");
      }
      for (auto p = sw.begin(); p != sw.end(); ++p) {
        const std::string sp = path + ".sweep." + p.key();
        if (!FindSpec(d, p.key()))
          ctx.Fail(sp, "unknown parameter " + Quoted(p.key()) + " of " + kind_name + Suggest(p.key(), SpecNames(d)));
        if (d.params.contains(p.key())) ctx.Fail(sp, "also given in params (sweep it or set it, not both)");
        if (!p.value().is_array()) ctx.Fail(sp, "expected an array of values, got " + TypeName(p.value()));
        if (p.value().empty()) ctx.Fail(sp, "empty sweep (no values)");
        d.sweep.emplace_back(p.key(), p.value());
      }
    }
    if (s.contains("inputs")) {
      const Json& in = s["inputs"];
      if (!in.is_object()) ctx.Fail(path + ".inputs", "expected an object {ROLE: STAGE | [STAGES]}, got " + TypeName(in));
      for (auto r = in.begin(); r != in.end(); ++r) {
        const std::string rp = path + ".inputs." + r.key();
        const InputSpec* spec = FindInputSpec(d, r.key());
        if (!spec) {
          std::vector<std::string> roles;
          for (const auto& i : d.input_specs) roles.push_back(i.role);
          ctx.Fail(rp, "unknown input role " + Quoted(r.key()) + " of " + kind_name + Suggest(r.key(), roles) +
                           (roles.empty() ? " (this kind takes no inputs)" : " (roles: " + Join(roles, ", ") + ")"));
        }
        std::vector<std::string> ups;
        if (r.value().is_string()) {
          ups.push_back(r.value().get<std::string>());
        } else if (r.value().is_array() && !r.value().empty()) {
          for (const auto& u : r.value()) {
            if (!u.is_string()) ctx.Fail(rp, "expected stage names, got " + TypeName(u));
            ups.push_back(u.get<std::string>());
          }
        } else {
          ctx.Fail(rp, "expected a stage name or a non-empty array of stage names");
        }
        // Wildcard roles (util.*): a single name maps, a list fans in.
        const bool many = spec->role == "*" ? r.value().is_array() : spec->many;
        if (!many && ups.size() != 1)
          ctx.Fail(rp, "role " + Quoted(r.key()) + " takes exactly one stage (got " + std::to_string(ups.size()) + ")");
        for (const auto& u : ups)
          if (!manifest["stages"].contains(u))
            ctx.Fail(rp, "unknown input stage " + Quoted(u) + Suggest(u, stage_names));
        std::set<std::string> seen;
        for (const auto& u : ups)
          if (!seen.insert(u).second) ctx.Fail(rp, "stage " + Quoted(u) + " listed twice");
        d.inputs[r.key()] = {ups, many};
      }
    }
    for (const auto& spec : d.input_specs)
      if (spec.required && spec.role != "*" && !d.inputs.count(spec.role))
        ctx.Fail(path + ".inputs", "missing required input role '" + spec.role + "' (" + spec.doc + ")");
    decls.emplace(name, std::move(d));
  }

  // Upstream kinds accepted by each role.
  for (auto& [name, d] : decls)
    for (const auto& [role, ups] : d.inputs) {
      const InputSpec* spec = FindInputSpec(d, role);
      if (spec->kinds.empty()) continue;
      for (const auto& u : ups.first) {
        const std::string k = decls.at(u).kind->name();
        if (std::find(spec->kinds.begin(), spec->kinds.end(), k) == spec->kinds.end())
          ctx.Fail("stages." + name + ".inputs." + role,
                   "stage '" + u + "' is of kind " + k + ", but role '" + role + "' accepts " +
                       Join(spec->kinds, ", "));
      }
    }

  // ---- cycles (depth-first search; the first cycle found is listed) and topological order
  std::vector<std::string> order;
  {
    std::map<std::string, int> state;  // 0 new, 1 on stack, 2 done
    std::vector<std::string> stack;
    std::function<void(const std::string&)> visit = [&](const std::string& n) {
      state[n] = 1;
      stack.push_back(n);
      std::set<std::string> ups;
      for (const auto& [role, u] : decls.at(n).inputs) ups.insert(u.first.begin(), u.first.end());
      for (const auto& u : ups) {
        if (state[u] == 1) {
          auto from = std::find(stack.begin(), stack.end(), u);
          std::vector<std::string> cycle(from, stack.end());
          cycle.push_back(u);
          ctx.Fail("stages", "cycle: " + Join(cycle, " -> "));
        }
        if (state[u] == 0) visit(u);
      }
      stack.pop_back();
      state[n] = 2;
      order.push_back(n);
    };
    for (const auto& n : stage_names)
      if (state[n] == 0) visit(n);
  }

  // ---- selection: --stage names and everything they need
  std::set<std::string> selected;
  if (options.stages.empty()) {
    selected.insert(stage_names.begin(), stage_names.end());
  } else {
    std::function<void(const std::string&)> need = [&](const std::string& n) {
      if (!selected.insert(n).second) return;
      for (const auto& [role, u] : decls.at(n).inputs)
        for (const auto& s : u.first) need(s);
    };
    for (const auto& s : options.stages) {
      if (!decls.count(s))
        throw UserError("--stage " + Quoted(s) + ": unknown stage in " + display + Suggest(s, stage_names));
      need(s);
    }
  }

  // ---- tasks
  for (const auto& name : order) {
    if (!selected.count(name)) continue;
    StageDecl& d = decls.at(name);
    const std::string kind_name = d.kind->name();

    // Base params: defaults + manifest values, each checked once.
    Json base = Json::object(), base_key = Json::object(), base_lock = Json::object();
    std::set<std::string> swept;
    for (const auto& [p, values] : d.sweep) swept.insert(p);
    auto resolve = [&](const ParamSpec& spec, Json value, const std::string& where, Json& out,
                       Json& out_key, Json& out_lock) {
      if (auto why = CheckValue(spec, value)) ctx.Fail(where, *why);
      Json key_value = value, lock_value = value;
      if (spec.type == ParamType::kFile) ResolveFile(ctx, where, ctx.base_dir, value, key_value, lock_value);
      out[spec.name] = value;
      out_key[spec.name] = key_value;
      out_lock[spec.name] = lock_value;
    };
    for (const auto& spec : d.specs) {
      if (swept.count(spec.name)) continue;
      if (d.params.contains(spec.name)) {
        resolve(spec, d.params[spec.name], ctx.Where(name, spec.name), base, base_key, base_lock);
      } else if (spec.required) {
        ctx.Fail("stages." + name + ".params", "missing required parameter '" + spec.name + "' (" + spec.doc + ")");
      } else {
        base[spec.name] = base_key[spec.name] = base_lock[spec.name] = spec.default_value;
      }
    }
    // Sweep values, each checked once.
    struct SweepValue {
      Json value, key_value, lock_value;
    };
    std::vector<std::vector<SweepValue>> sweep_values;
    for (const auto& [p, values] : d.sweep) {
      const ParamSpec& spec = *FindSpec(d, p);
      std::vector<SweepValue> vs;
      std::set<std::string> seen;
      for (std::size_t i = 0; i < values.size(); ++i) {
        const std::string where = "stages." + name + ".sweep." + p + "[" + std::to_string(i) + "]";
        Json o = Json::object(), ok = Json::object(), ol = Json::object();
        resolve(spec, values[i], where, o, ok, ol);
        if (!seen.insert(CanonicalJson(ok[p])).second) ctx.Fail(where, "duplicate sweep value " + Short(values[i]));
        vs.push_back({o[p], ok[p], ol[p]});
      }
      sweep_values.push_back(std::move(vs));
    }

    // Combinations: own sweep (Cartesian product, last parameter fastest) ...
    struct Combo {
      Json coords = Json::object();
      std::vector<std::size_t> sweep_index;
      std::map<std::string, int> single;  // role -> upstream task
    };
    std::vector<Combo> combos(1);
    {
      double product = 1;
      std::string factors;
      for (const auto& vs : sweep_values) {
        product *= static_cast<double>(vs.size());
        factors += (factors.empty() ? "" : " x ") + std::to_string(vs.size());
      }
      if (product + static_cast<double>(plan.tasks.size()) > static_cast<double>(kMaxPlanTasks))
        ctx.Fail("stages." + name + ".sweep", "the sweep gives " + FormatNumber(product) + " tasks (" + factors +
                                                  "); a plan may hold at most " + std::to_string(kMaxPlanTasks) + " tasks");
    }
    for (std::size_t s = 0; s < d.sweep.size(); ++s) {
      std::vector<Combo> next;
      next.reserve(combos.size() * sweep_values[s].size());
      for (const auto& c : combos)
        for (std::size_t v = 0; v < sweep_values[s].size(); ++v) {
          Combo n = c;
          n.coords[d.sweep[s].first] = sweep_values[s][v].key_value;
          n.sweep_index.push_back(v);
          next.push_back(std::move(n));
        }
      combos = std::move(next);
    }
    // ... joined with each single (map) role on the shared coordinates.
    for (const auto& [role, ups] : d.inputs) {
      if (ups.second) continue;
      const StageDecl& up = decls.at(ups.first.front());
      if (up.task_indices.empty()) continue;
      const Json& up_coords0 = plan.tasks[up.task_indices.front()].coords;
      std::vector<std::string> shared;
      if (!combos.empty())
        for (auto it = up_coords0.begin(); it != up_coords0.end(); ++it)
          if (combos.front().coords.contains(it.key())) shared.push_back(it.key());
      auto projection = [&](const Json& coords) {
        Json p = Json::object();
        for (const auto& k : shared) p[k] = coords.at(k);
        return CanonicalJson(p);
      };
      std::unordered_map<std::string, std::vector<int>> by_shared;
      for (int t : up.task_indices) by_shared[projection(plan.tasks[t].coords)].push_back(t);
      std::vector<Combo> next;
      for (const auto& c : combos) {
        auto it = by_shared.find(projection(c.coords));
        if (it == by_shared.end()) continue;
        for (int t : it->second) {
          Combo n = c;
          for (auto k = plan.tasks[t].coords.begin(); k != plan.tasks[t].coords.end(); ++k)
            n.coords[k.key()] = k.value();
          n.single[role] = t;
          next.push_back(std::move(n));
          if (next.size() + plan.tasks.size() > kMaxPlanTasks)
            ctx.Fail("stages." + name + ".inputs." + role,
                     "joined with the tasks of '" + ups.first.front() + "' the stage gives more than " +
                         std::to_string(kMaxPlanTasks - plan.tasks.size()) + " tasks; a plan may hold at most " +
                         std::to_string(kMaxPlanTasks) + " tasks");
        }
      }
      if (next.empty())
        ctx.Fail("stages." + name + ".inputs." + role,
                 "no task of '" + ups.first.front() + "' matches the sweep coordinates (" + Join(shared, ", ") + ") of this stage");
      combos = std::move(next);
    }

    // Fan-in roles: every task of every listed stage, in the listed order.
    std::map<std::string, std::vector<int>> many_inputs;
    for (const auto& [role, ups] : d.inputs) {
      if (!ups.second) continue;
      auto& list = many_inputs[role];
      for (const auto& u : ups.first) {
        const auto& ti = decls.at(u).task_indices;
        list.insert(list.end(), ti.begin(), ti.end());
      }
    }

    for (const auto& c : combos) {
      Task t;
      t.stage = name;
      t.kind = kind_name;
      t.version = d.kind->version();
      t.stage_kind = d.kind;
      t.params = base;
      t.lock_params = base_lock;
      Json key_params = base_key;
      for (std::size_t s = 0; s < d.sweep.size(); ++s) {
        const auto& v = sweep_values[s][c.sweep_index[s]];
        t.params[d.sweep[s].first] = v.value;
        t.lock_params[d.sweep[s].first] = v.lock_value;
        key_params[d.sweep[s].first] = v.key_value;
      }
      t.coords = c.coords;
      for (const auto& [role, idx] : c.single) {
        t.inputs[role] = {idx};
        t.input_is_many[role] = false;
      }
      for (const auto& [role, list] : many_inputs) {
        t.inputs[role] = list;
        t.input_is_many[role] = true;
      }
      std::set<int> deps;
      for (const auto& [role, list] : t.inputs) deps.insert(list.begin(), list.end());
      t.deps.assign(deps.begin(), deps.end());
      t.label = name;
      if (!t.coords.empty()) {
        std::vector<std::string> parts;
        for (auto it = t.coords.begin(); it != t.coords.end(); ++it)
          parts.push_back(it.key() + "=" + CoordText(it.value()));
        t.label += "[" + Join(parts, ",") + "]";
      }
      if (auto why = d.kind->Check(t.params)) {
        // The message starts with the offending parameter (or dotted sub-path).
        std::string msg = *why, first = msg.substr(0, msg.find_first_of(" :"));
        std::string rest = msg.substr(first.size());
        while (!rest.empty() && (rest.front() == ':' || rest.front() == ' ')) rest.erase(0, 1);
        const std::string top = first.substr(0, first.find('.'));
        const std::string suffix = t.coords.empty() ? "" : " (task " + t.label + ")";
        if (FindSpec(d, top))
          ctx.Fail(ctx.Where(name, first), rest + suffix);
        ctx.Fail("stages." + name + ".params", msg + suffix);
      }
      // Declared sub-pipelines: each known evaluation planned now, so that a malformed
      // fragment stops the run before anything is written.
      for (const SubpipelineDecl& sub : d.kind->Subpipelines(t.params))
        for (std::size_t e = 0; e < sub.evaluations.size(); ++e)
          PlanEvaluation(registry, sub.fragment, sub.evaluations[e], display,
                         (ctx.prefix.empty() ? "" : ctx.prefix + ".") + ctx.Where(name, sub.param),
                         "sub-pipeline of task " + t.label + ", evaluation " + std::to_string(e) +
                             (ctx.note.empty() ? "" : "; " + ctx.note),
                         base_dir);
      t.key = TaskKey(t.kind, t.version, key_params, t.InputKeys(plan.tasks), &t.key_document);
      d.task_indices.push_back(static_cast<int>(plan.tasks.size()));
      plan.tasks.push_back(std::move(t));
    }
  }
  return plan;
}

}  // namespace

}  // namespace mpdem::engine
