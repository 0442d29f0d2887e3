// Artifacts: what a task produces. A stage writes named arrays and attributes into an
// ArtifactWriter (held in memory); the engine then publishes them as one HDF5 file
// (temporary name, fsync, rename) and records two digests in the index:
//   file_sha256 - the whole file, for integrity (`mpdem verify`);
//   data_sha256 - the arrays, attributes and summary only, never provenance (times, host),
//                 which is what determinism tests and `mpdem reproduce` compare.
// Dataset paths use '/' for groups: "plate_force_N", "nodes/position_m".
// Arrays are row-major; dims multiply to the data size.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <variant>
#include <vector>

namespace mpdem::engine {

using Json = nlohmann::json;

using AttributeValue = std::variant<double, std::int64_t, std::string>;

struct Dataset {
  enum class Type { kFloat64, kInt64, kString };
  Type type = Type::kFloat64;
  std::vector<std::size_t> dims;
  std::vector<double> f64;
  std::vector<std::int64_t> i64;
  std::vector<std::string> str;
  std::map<std::string, AttributeValue> attributes;
};

// A set of points that `mpdem export --format xdmf` can show in ParaView: the positions
// dataset is [n x 3]; each field is [n] (scalar) or [n x 3] (vector). A "series" of point
// sets (snapshots) is a list of PointSets with increasing `time`.
struct PointSet {
  std::string name;
  std::string positions;            // dataset path, [n x 3], metres
  std::vector<std::string> fields;  // dataset paths, [n] or [n x 3]
  double time = 0.0;                // for snapshot series (seconds, or step index)
};

// A stage may list summary members that measure the run rather than its result (timings such
// as "ns_per_particle_step") under the summary member "run_dependent_keys": [NAME, ...].
// Those members are shown and recorded, but left out of data_sha256 and of `mpdem reproduce`'s
// comparisons, so that results stay bitwise comparable across runs and thread counts.
Json WithoutRunDependentKeys(const Json& summary);

class ArtifactWriter {
 public:
  void WriteDoubles(const std::string& path, std::span<const double> data,
                    std::vector<std::size_t> dims = {});
  void WriteInts(const std::string& path, std::span<const std::int64_t> data,
                 std::vector<std::size_t> dims = {});
  void WriteStrings(const std::string& path, const std::vector<std::string>& data);
  // Attribute on a dataset, or on the file when path is "" (root).
  void SetAttribute(const std::string& path, const std::string& name, AttributeValue value);
  void DeclarePointSet(PointSet set);

  const std::map<std::string, Dataset>& datasets() const { return datasets_; }
  const std::map<std::string, AttributeValue>& root_attributes() const { return root_attributes_; }
  const std::vector<PointSet>& point_sets() const { return point_sets_; }

 private:
  std::map<std::string, Dataset> datasets_;
  std::map<std::string, AttributeValue> root_attributes_;
  std::vector<PointSet> point_sets_;
};

// Read-only view of a published artifact. Throws TaskError naming the file and dataset when
// something is missing or of the wrong type.
class ArtifactReader {
 public:
  explicit ArtifactReader(const std::filesystem::path& file);
  ~ArtifactReader();
  ArtifactReader(ArtifactReader&&) noexcept;
  ArtifactReader& operator=(ArtifactReader&&) noexcept;

  bool Has(const std::string& path) const;
  std::vector<std::string> DatasetPaths() const;  // sorted, excludes engine-internal data
  std::vector<double> ReadDoubles(const std::string& path,
                                  std::vector<std::size_t>* dims = nullptr) const;
  std::vector<std::int64_t> ReadInts(const std::string& path,
                                     std::vector<std::size_t>* dims = nullptr) const;
  std::vector<std::string> ReadStrings(const std::string& path) const;
  bool HasAttribute(const std::string& path, const std::string& name) const;
  AttributeValue ReadAttribute(const std::string& path, const std::string& name) const;
  double ReadAttributeDouble(const std::string& path, const std::string& name) const;
  std::string ReadAttributeString(const std::string& path, const std::string& name) const;
  Json Summary() const;
  Json Provenance() const;
  std::vector<PointSet> PointSets() const;
  const std::filesystem::path& file() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mpdem::engine
