// One declaration per stage parameter.
//
// A stage declares each parameter once, as a row of a table over its options struct; the
// struct's member initialisers are the defaults. Everything else is derived from the table:
//
//   struct Options { double radius_m = 5e-4; int steps = 40; };
//   const ParamTable<Options>& Table() {
//     static const auto* t = &(*new ParamTable<Options>)
//         .Add("radius_m", &Options::radius_m, {.unit = "m", .minimum = 0.0,
//                                                .exclusive_minimum = true, .doc = "grain radius"})
//         .Add("steps", &Options::steps, {.minimum = 1, .doc = "load steps"});
//     return *t;
//   }
//   params() -> Table().Specs()    the schema: type from the member's C++ type, default from
//                                   Options{}, bounds and choices as declared (the engine checks
//                                   them before a task runs);
//   Run()    -> Table().Read(ctx.params)    the resolved parameters as an Options.
//
// Integer members get the range of their C++ type as bounds unless tighter ones are given, so
// a value that does not fit is rejected where the manifest is read. Members may be nested
// (Add(name, &Options::grain, &GrainOptions::radius_m, ...)). Enumerations are declared with
// their values and the function that names them; std::optional<double> and
// std::optional<std::string> members are nullable (null: nullopt). Anything else (objects, arrays, files, cases that are a name or a
// vector) is a Json or std::string member with its ParamType, or a custom row with its own
// reader and writer.
#pragma once

#include <algorithm>
#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include "mpdem/engine/error.h"
#include "mpdem/engine/stage.h"

namespace mpdem::engine {

// What a row declares besides its name and member (designated initialisers, in this order).
struct ParamInfo {
  std::string unit;  // SI unit, "1" for dimensionless, "" when not a quantity
  std::optional<double> minimum, maximum;
  bool exclusive_minimum = false, exclusive_maximum = false;
  std::vector<std::string> choices;  // strings only (enumerations name their own)
  std::string doc;                   // one line
  bool required = false;             // no default: the manifest must give it
  std::optional<ParamType> type;     // for std::string / Json members: kFile, kAny, kObject, ...
  bool nullable = false;             // Json members: null allowed (std::optional ones always)
};

template <class Options>
class ParamTable {
 public:
    // A member of Options, or a member of a struct member of Options.
  template <class T>
  ParamTable& Add(std::string name, T Options::*member, ParamInfo info) {
    return AddField<T>(std::move(name), [member](auto& o) -> auto& { return o.*member; }, std::move(info));
  }
  template <class Sub, class T>
  ParamTable& Add(std::string name, Sub Options::*outer, T Sub::*member, ParamInfo info) {
    return AddField<T>(
        std::move(name), [outer, member](auto& o) -> auto& { return (o.*outer).*member; }, std::move(info));
  }

  // An enumeration member: `values` are its allowed values, `to_string` names them.
  template <class E>
  ParamTable& AddEnum(std::string name, E Options::*member, std::vector<E> values,
                      std::string (*to_string)(E), ParamInfo info) {
    return AddEnumField<E>(std::move(name), [member](auto& o) -> auto& { return o.*member; }, std::move(values),
                           to_string, std::move(info));
  }
  template <class Sub, class E>
  ParamTable& AddEnum(std::string name, Sub Options::*outer, E Sub::*member, std::vector<E> values,
                      std::string (*to_string)(E), ParamInfo info) {
    return AddEnumField<E>(
        std::move(name), [outer, member](auto& o) -> auto& { return (o.*outer).*member; }, std::move(values),
        to_string, std::move(info));
  }

  // A row with its own conversions: `write` gives the JSON of a value (the default is
  // write(Options{})), `read` stores resolved JSON (already checked against the spec) and
  // throws UserError naming the parameter (or "name.sub") when the content is malformed.
  ParamTable& AddCustom(ParamSpec spec, std::function<Json(const Options&)> write,
                        std::function<void(const Json&, Options&)> read) {
    rows_.push_back({std::move(spec), std::move(write), std::move(read)});
    return *this;
  }

  // Every row of `sub` (a table over a struct member of Options) as a row of this table, except
  // those named in `except`: parameters that several stages share are declared once, in the
  // sub-struct's table. Defaults come from this table's Options{} (its member initialiser of
  // `outer` may differ from the sub-struct's own defaults).
  template <class Sub>
  ParamTable& Include(Sub Options::*outer, const ParamTable<Sub>& sub, const std::vector<std::string>& except = {}) {
    for (const auto& row : sub.rows_) {
      if (std::find(except.begin(), except.end(), row.spec.name) != except.end()) continue;
      rows_.push_back({row.spec, [outer, write = row.write](const Options& o) { return write(o.*outer); },
                       [outer, read = row.read](const Json& j, Options& o) { read(j, o.*outer); }});
    }
    return *this;
  }

  // The schema, with defaults from a default-constructed Options.
  std::vector<ParamSpec> Specs() const {
    const Options defaults{};
    std::vector<ParamSpec> out;
    for (const Row& r : rows_) {
      ParamSpec s = r.spec;
      if (!s.required) s.default_value = r.write(defaults);
      out.push_back(std::move(s));
    }
    return out;
  }

  // Parameters (resolved by the engine: every row present and checked against Specs()) ->
  // Options; a row absent from `params` keeps its default.
  Options Read(const Json& params) const {
    Options o{};
    for (const Row& r : rows_)
      if (auto it = params.find(r.spec.name); it != params.end()) r.read(*it, o);
    return o;
  }

  // Options -> the parameters as a manifest would give them (round trip of Read).
  Json Write(const Options& o) const {
    Json out = Json::object();
    for (const Row& r : rows_) out[r.spec.name] = r.write(o);
    return out;
  }

 private:
  template <class>
  friend class ParamTable;
  struct Row {
    ParamSpec spec;
    std::function<Json(const Options&)> write;
    std::function<void(const Json&, Options&)> read;
  };
  static ParamSpec SpecOf(std::string name, ParamType type, ParamInfo info) {
    ParamSpec s;
    s.name = std::move(name);
    s.type = info.type.value_or(type);
    s.unit = std::move(info.unit);
    s.minimum = info.minimum;
    s.maximum = info.maximum;
    s.exclusive_minimum = info.exclusive_minimum;
    s.exclusive_maximum = info.exclusive_maximum;
    s.choices = std::move(info.choices);
    s.doc = std::move(info.doc);
    s.required = info.required;
    s.nullable = info.nullable;
    return s;
  }

  template <class T, class Get>
  ParamTable& AddField(std::string name, Get get, ParamInfo info) {
    ParamSpec spec;
    if constexpr (std::is_same_v<T, bool>) {
      spec = SpecOf(std::move(name), ParamType::kBool, std::move(info));
    } else if constexpr (std::is_integral_v<T>) {
      spec = SpecOf(std::move(name), ParamType::kInteger, std::move(info));
      // The C++ type's range unless the row is tighter (doubles hold these limits exactly
      // enough for a comparison: 2^63 and 2^64 are powers of two).
      const double lo = static_cast<double>(std::numeric_limits<T>::min());
      const double hi = static_cast<double>(std::numeric_limits<T>::max());
      if (!spec.minimum || *spec.minimum < lo) spec.minimum = lo;
      if (!spec.maximum || *spec.maximum > hi) {
        spec.maximum = hi;
        spec.exclusive_maximum = hi >= 9.2e18;  // 2^63 or 2^64 as a double is one past the range
      }
    } else if constexpr (std::is_floating_point_v<T>) {
      spec = SpecOf(std::move(name), ParamType::kNumber, std::move(info));
    } else if constexpr (std::is_same_v<T, std::optional<double>>) {
      spec = SpecOf(std::move(name), ParamType::kNumber, std::move(info));
      spec.nullable = true;
    } else if constexpr (std::is_same_v<T, std::string>) {
      spec = SpecOf(std::move(name), ParamType::kString, std::move(info));
    } else if constexpr (std::is_same_v<T, std::optional<std::string>>) {
      spec = SpecOf(std::move(name), ParamType::kString, std::move(info));
      spec.nullable = true;
    } else {
      static_assert(std::is_same_v<T, Json>, "ParamTable: a member of an unsupported type");
      MPDEM_ASSERT(info.type.has_value(), "ParamTable: a Json member needs its ParamType (" + name + ")");
      spec = SpecOf(std::move(name), ParamType::kAny, std::move(info));
    }
    auto write = [get](const Options& o) -> Json {
      const T& v = get(o);
      if constexpr (std::is_same_v<T, std::optional<double>> || std::is_same_v<T, std::optional<std::string>>)
        return v ? Json(*v) : Json(nullptr);
      else
        return Json(v);
    };
    auto read = [get, name = spec.name](const Json& j, Options& o) {
      T& v = get(o);
      if constexpr (std::is_same_v<T, std::optional<double>> || std::is_same_v<T, std::optional<std::string>>) {
        v = j.is_null() ? std::nullopt : T(j.get<typename T::value_type>());
      } else if constexpr (std::is_same_v<T, Json>) {
        v = j;
      } else {
        try {
          v = j.get<T>();
        } catch (const std::exception&) {
          throw UserError(name + ": expected a value of its type, got " + j.dump());
        }
      }
    };
    rows_.push_back({std::move(spec), std::move(write), std::move(read)});
    return *this;
  }

  template <class E, class Get>
  ParamTable& AddEnumField(std::string name, Get get, std::vector<E> values, std::string (*to_string)(E),
                           ParamInfo info) {
    ParamSpec spec = SpecOf(std::move(name), ParamType::kString, std::move(info));
    spec.choices.clear();
    for (E v : values) spec.choices.push_back(to_string(v));
    auto write = [get, to_string](const Options& o) -> Json { return to_string(get(o)); };
    auto read = [get, values, to_string, name = spec.name](const Json& j, Options& o) {
      const std::string s = j.is_string() ? j.get<std::string>() : j.dump();
      for (E v : values)
        if (to_string(v) == s) {
          get(o) = v;
          return;
        }
      throw UserError(name + ": unknown value " + j.dump());
    };
    rows_.push_back({std::move(spec), std::move(write), std::move(read)});
    return *this;
  }

  std::vector<Row> rows_;
};

}  // namespace mpdem::engine
