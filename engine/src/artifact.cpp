// ArtifactWriter (in memory), ArtifactReader (HDF5 file) and the publication of artifacts.
//
// File layout: each dataset at its '/'-separated path (groups created as needed), float64 as
// IEEE little-endian doubles, int64 as little-endian 64-bit integers, strings as variable-
// length UTF-8; attributes as HDF5 attributes. Engine data lives in the group /_mpdem as
// scalar string datasets holding JSON: summary, provenance, point_sets.
#include <H5Cpp.h>
#include <fcntl.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cstring>
#include <mutex>

#include "artifact_store.h"
#include "canonical_json.h"
#include "mpdem/engine/error.h"

namespace mpdem::engine {

namespace fs = std::filesystem;

namespace {

constexpr const char* kEngineGroup = "_mpdem";

void CheckDims(const std::string& path, std::size_t size, std::vector<std::size_t>& dims) {
  if (dims.empty()) dims = {size};
  std::size_t product = 1;
  for (auto d : dims) product *= d;
  MPDEM_ASSERT(product == size, "dataset '" + path + "': dims do not multiply to the data size");
}

void CheckPath(const std::string& path) {
  MPDEM_ASSERT(!path.empty() && path.front() != '/' && path.back() != '/' &&
                   path.find("//") == std::string::npos,
               "bad dataset path '" + path + "'");
  MPDEM_ASSERT(path.rfind(kEngineGroup, 0) != 0, "dataset path '" + path + "' is reserved");
}

// Set when a failed HDF5 call's error stack says the disk is full. HDF5 reports the system
// error only deep in its stack (the file driver's "errno = 28"), and the stack is cleared by
// the next call (the destructors that run while the exception propagates), so it is read by
// the function HDF5 calls on every failed API call, in place of printing it.
std::atomic<bool> g_hdf5_no_space{false};

herr_t NoteNoSpace(unsigned, const H5E_error2_t* err, void*) {
  if (err && err->desc && (std::strstr(err->desc, "errno = 28") || std::strstr(err->desc, "No space left")))
    g_hdf5_no_space = true;
  return 0;
}

herr_t OnHdf5Error(hid_t stack, void*) {
  H5Ewalk2(stack, H5E_WALK_DOWNWARD, NoteNoSpace, nullptr);
  return 0;
}

void DisableHdf5ErrorPrinting() {
  static std::once_flag once;
  std::call_once(once, [] { H5Eset_auto2(H5E_DEFAULT, OnHdf5Error, nullptr); });
}

}  // namespace

// ---------------------------------------------------------------- ArtifactWriter

void ArtifactWriter::WriteDoubles(const std::string& path, std::span<const double> data,
                                  std::vector<std::size_t> dims) {
  CheckPath(path);
  CheckDims(path, data.size(), dims);
  Dataset& d = datasets_[path];
  d = Dataset{};
  d.type = Dataset::Type::kFloat64;
  d.dims = std::move(dims);
  d.f64.assign(data.begin(), data.end());
}

void ArtifactWriter::WriteInts(const std::string& path, std::span<const std::int64_t> data,
                               std::vector<std::size_t> dims) {
  CheckPath(path);
  CheckDims(path, data.size(), dims);
  Dataset& d = datasets_[path];
  d = Dataset{};
  d.type = Dataset::Type::kInt64;
  d.dims = std::move(dims);
  d.i64.assign(data.begin(), data.end());
}

void ArtifactWriter::WriteStrings(const std::string& path, const std::vector<std::string>& data) {
  CheckPath(path);
  Dataset& d = datasets_[path];
  d = Dataset{};
  d.type = Dataset::Type::kString;
  d.dims = {data.size()};
  d.str = data;
}

void ArtifactWriter::SetAttribute(const std::string& path, const std::string& name,
                                  AttributeValue value) {
  MPDEM_ASSERT(!name.empty(), "empty attribute name");
  if (path.empty()) {
    root_attributes_[name] = std::move(value);
    return;
  }
  auto it = datasets_.find(path);
  MPDEM_ASSERT(it != datasets_.end(), "attribute '" + name + "' on unwritten dataset '" + path + "'");
  it->second.attributes[name] = std::move(value);
}

void ArtifactWriter::DeclarePointSet(PointSet set) { point_sets_.push_back(std::move(set)); }

// ---------------------------------------------------------------- digests

namespace {

// Length-prefixed little-endian serialisation; every field is tagged so that no two
// different contents can give the same bytes.
class Serializer {
 public:
  explicit Serializer(Sha256& h) : h_(h) {}
  void U64(std::uint64_t v) {
    unsigned char b[8];
    for (int i = 0; i < 8; ++i) b[i] = static_cast<unsigned char>(v >> (8 * i));
    h_.Update(b, 8);
  }
  void Tag(char c) { h_.Update(&c, 1); }
  void Str(const std::string& s) {
    U64(s.size());
    h_.Update(s);
  }
  void Attr(const std::string& name, const AttributeValue& v) {
    Str(name);
    if (const auto* d = std::get_if<double>(&v)) {
      Tag('d');
      U64(std::bit_cast<std::uint64_t>(*d));
    } else if (const auto* i = std::get_if<std::int64_t>(&v)) {
      Tag('i');
      U64(static_cast<std::uint64_t>(*i));
    } else {
      Tag('s');
      Str(std::get<std::string>(v));
    }
  }

 private:
  Sha256& h_;
};

Json PointSetsJson(const std::vector<PointSet>& sets) {
  Json out = Json::array();
  for (const auto& s : sets)
    out.push_back({{"name", s.name}, {"positions", s.positions}, {"fields", s.fields},
                   {"time", s.time}});
  return out;
}

}  // namespace

Json WithoutRunDependentKeys(const Json& summary) {
  if (!summary.is_object() || !summary.contains("run_dependent_keys") ||
      !summary["run_dependent_keys"].is_array())
    return summary;
  Json out = summary;
  for (const auto& name : summary["run_dependent_keys"])
    if (name.is_string()) out.erase(name.get<std::string>());
  return out;
}

std::string DataSha256(const ArtifactWriter& artifact, const Json& summary) {
  Sha256 h;
  Serializer s(h);
  s.Str("mpdem-data-v1");
  s.U64(artifact.datasets().size());
  for (const auto& [path, d] : artifact.datasets()) {  // std::map: sorted by path
    s.Str(path);
    s.Tag(d.type == Dataset::Type::kFloat64 ? 'f' : d.type == Dataset::Type::kInt64 ? 'i' : 's');
    s.U64(d.dims.size());
    for (auto dim : d.dims) s.U64(dim);
    switch (d.type) {
      case Dataset::Type::kFloat64:
        for (double v : d.f64) s.U64(std::bit_cast<std::uint64_t>(v));
        break;
      case Dataset::Type::kInt64:
        for (auto v : d.i64) s.U64(static_cast<std::uint64_t>(v));
        break;
      case Dataset::Type::kString:
        for (const auto& v : d.str) s.Str(v);
        break;
    }
    s.U64(d.attributes.size());
    for (const auto& [name, v] : d.attributes) s.Attr(name, v);
  }
  s.U64(artifact.root_attributes().size());
  for (const auto& [name, v] : artifact.root_attributes()) s.Attr(name, v);
  s.Str(CanonicalJson(PointSetsJson(artifact.point_sets())));
  s.Str(CanonicalJson(WithoutRunDependentKeys(summary)));
  return h.HexDigest();
}

// ---------------------------------------------------------------- HDF5 writing

namespace {

H5::Group EnsureGroups(H5::H5File& file, const std::string& path) {
  // Creates every parent group of a dataset path; returns the innermost one.
  H5::Group g = file.openGroup("/");
  std::size_t start = 0;
  for (std::size_t slash; (slash = path.find('/', start)) != std::string::npos; start = slash + 1) {
    const std::string name = path.substr(start, slash - start);
    if (H5Lexists(g.getId(), name.c_str(), H5P_DEFAULT) > 0)
      g = g.openGroup(name);
    else
      g = g.createGroup(name);
  }
  return g;
}

std::string BaseName(const std::string& path) {
  const auto slash = path.rfind('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

void WriteAttribute(H5::H5Object& obj, const std::string& name, const AttributeValue& v) {
  H5::DataSpace scalar(H5S_SCALAR);
  if (const auto* d = std::get_if<double>(&v)) {
    obj.createAttribute(name, H5::PredType::IEEE_F64LE, scalar).write(H5::PredType::NATIVE_DOUBLE, d);
  } else if (const auto* i = std::get_if<std::int64_t>(&v)) {
    obj.createAttribute(name, H5::PredType::STD_I64LE, scalar).write(H5::PredType::NATIVE_INT64, i);
  } else {
    H5::StrType type(H5::PredType::C_S1, H5T_VARIABLE);
    type.setCset(H5T_CSET_UTF8);
    obj.createAttribute(name, type, scalar).write(type, std::get<std::string>(v));
  }
}

void WriteStringData(H5::Group& g, const std::string& name, const std::vector<std::string>& data,
                     const std::vector<hsize_t>& dims, H5::DataSet* out) {
  H5::StrType type(H5::PredType::C_S1, H5T_VARIABLE);
  type.setCset(H5T_CSET_UTF8);
  H5::DataSpace space(static_cast<int>(dims.size()), dims.data());
  H5::DataSet ds = g.createDataSet(name, type, space);
  std::vector<const char*> ptrs;
  ptrs.reserve(data.size());
  for (const auto& s : data) ptrs.push_back(s.c_str());
  if (!ptrs.empty()) ds.write(ptrs.data(), type);
  *out = ds;
}

void WriteScalarString(H5::Group& g, const std::string& name, const std::string& value) {
  H5::StrType type(H5::PredType::C_S1, H5T_VARIABLE);
  type.setCset(H5T_CSET_UTF8);
  H5::DataSet ds = g.createDataSet(name, type, H5::DataSpace(H5S_SCALAR));
  const char* p = value.c_str();
  ds.write(&p, type);
}

void WriteHdf5(const fs::path& file_path, const ArtifactWriter& artifact, const Json& summary,
               const Json& provenance) {
  H5::H5File file(file_path.string(), H5F_ACC_TRUNC);
  for (const auto& [path, d] : artifact.datasets()) {
    H5::Group g = EnsureGroups(file, path);
    const std::string name = BaseName(path);
    std::vector<hsize_t> dims(d.dims.begin(), d.dims.end());
    H5::DataSet ds;
    if (d.type == Dataset::Type::kString) {
      WriteStringData(g, name, d.str, dims, &ds);
    } else {
      H5::DataSpace space(static_cast<int>(dims.size()), dims.data());
      const bool f = d.type == Dataset::Type::kFloat64;
      ds = g.createDataSet(name, f ? H5::PredType::IEEE_F64LE : H5::PredType::STD_I64LE, space);
      if (f && !d.f64.empty()) ds.write(d.f64.data(), H5::PredType::NATIVE_DOUBLE);
      if (!f && !d.i64.empty()) ds.write(d.i64.data(), H5::PredType::NATIVE_INT64);
    }
    for (const auto& [attr, v] : d.attributes) WriteAttribute(ds, attr, v);
  }
  H5::Group root = file.openGroup("/");
  for (const auto& [attr, v] : artifact.root_attributes()) WriteAttribute(root, attr, v);
  H5::Group engine = file.createGroup(kEngineGroup);
  WriteScalarString(engine, "summary", CanonicalJson(summary));
  WriteScalarString(engine, "provenance", provenance.dump());
  WriteScalarString(engine, "point_sets", CanonicalJson(PointSetsJson(artifact.point_sets())));
  file.close();
}

// Less than 64 KiB available to this user on the file system of dir.
bool NoSpaceLeft(const fs::path& dir) {
  struct statvfs st {};
  if (::statvfs(dir.c_str(), &st) != 0) return false;
  return static_cast<unsigned long long>(st.f_bavail) * st.f_frsize < 65536ULL;
}

void FsyncPath(const fs::path& path, bool directory) {
  const int fd = ::open(path.c_str(), directory ? O_RDONLY | O_DIRECTORY : O_RDONLY);
  if (fd < 0) throw TaskError(path.string() + ": cannot open for fsync: " + std::strerror(errno));
  const int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) throw TaskError(path.string() + ": fsync failed: " + std::strerror(errno));
}

void CheckPointSets(const ArtifactWriter& artifact) {
  for (const auto& set : artifact.point_sets()) {
    auto it = artifact.datasets().find(set.positions);
    if (it == artifact.datasets().end() || it->second.type != Dataset::Type::kFloat64 ||
        it->second.dims.size() != 2 || it->second.dims[1] != 3)
      throw TaskError("point set '" + set.name + "': positions '" + set.positions +
                      "' must be a float64 dataset [n x 3]");
    const std::size_t n = it->second.dims[0];
    for (const auto& field : set.fields) {
      auto f = artifact.datasets().find(field);
      if (f == artifact.datasets().end() || f->second.type == Dataset::Type::kString ||
          f->second.dims.empty() || f->second.dims[0] != n ||
          !(f->second.dims.size() == 1 || (f->second.dims.size() == 2 && f->second.dims[1] == 3)))
        throw TaskError("point set '" + set.name + "': field '" + field +
                        "' must be a numeric dataset [n] or [n x 3] with n = " + std::to_string(n));
    }
  }
}

}  // namespace

fs::path ArtifactPath(const fs::path& cache_dir, const std::string& key) {
  MPDEM_ASSERT(key.size() >= 2, "task key too short");
  return cache_dir / "artifacts" / key.substr(0, 2) / (key + ".h5");
}

PublishedArtifact PublishArtifact(const ArtifactWriter& artifact, const Json& summary,
                                  const Json& provenance, const fs::path& cache_dir,
                                  const std::string& key) {
  DisableHdf5ErrorPrinting();
  CheckPointSets(artifact);
  PublishedArtifact out;
  out.file = ArtifactPath(cache_dir, key);
  std::error_code ec;
  fs::create_directories(out.file.parent_path(), ec);
  if (ec) throw TaskError(out.file.parent_path().string() + ": cannot create: " + ec.message());
  const fs::path tmp = out.file.string() + "." + std::to_string(::getpid()) + kTemporarySuffix;
  g_hdf5_no_space = false;
  try {
    WriteHdf5(tmp, artifact, summary, provenance);
  } catch (const H5::Exception& e) {
    const bool full = g_hdf5_no_space || NoSpaceLeft(tmp.parent_path());
    fs::remove(tmp, ec);
    if (full) throw TaskError(tmp.string() + ": no space left on device (HDF5 write failed in " + e.getFuncName() + ")");
    throw TaskError(tmp.string() + ": HDF5 write failed in " + e.getFuncName() + ": " +
                    e.getDetailMsg());
  }
  out.data_sha256 = DataSha256(artifact, summary);
  FsyncPath(tmp, false);
  out.file_sha256 = FileSha256Hex(tmp);
  fs::rename(tmp, out.file, ec);
  if (ec) throw TaskError(out.file.string() + ": cannot rename into place: " + ec.message());
  FsyncPath(out.file.parent_path(), true);
  return out;
}

// ---------------------------------------------------------------- ArtifactReader

struct ArtifactReader::Impl {
  fs::path path;
  H5::H5File file;

  [[noreturn]] void Fail(const std::string& what) const {
    throw TaskError(path.string() + ": " + what);
  }
  H5::DataSet Open(const std::string& dataset) const {
    if (!Exists(dataset)) Fail("no dataset '" + dataset + "'");
    try {
      return file.openDataSet(dataset);
    } catch (const H5::Exception&) {
      Fail("'" + dataset + "' is not a dataset");
    }
  }
  bool Exists(const std::string& path_in_file) const {
    if (path_in_file.empty()) return true;
    hid_t loc = file.getId();
    std::size_t start = 0;
    while (true) {
      const auto slash = path_in_file.find('/', start);
      const std::string prefix = path_in_file.substr(0, slash);
      if (H5Lexists(loc, prefix.c_str(), H5P_DEFAULT) <= 0) return false;
      if (slash == std::string::npos) return true;
      start = slash + 1;
    }
  }
  std::string ReadScalarString(const std::string& dataset) const {
    H5::DataSet ds = Open(dataset);
    const H5::StrType type = ds.getStrType();
    char* p = nullptr;
    ds.read(&p, type);
    std::string s = p ? p : "";
    H5free_memory(p);
    return s;
  }
};

ArtifactReader::ArtifactReader(const fs::path& file) : impl_(std::make_unique<Impl>()) {
  DisableHdf5ErrorPrinting();
  impl_->path = file;
  if (!fs::exists(file)) impl_->Fail("artifact file does not exist");
  try {
    impl_->file.openFile(file.string(), H5F_ACC_RDONLY);
  } catch (const H5::Exception& e) {
    impl_->Fail("not a readable HDF5 artifact (" + e.getDetailMsg() + ")");
  }
}

ArtifactReader::~ArtifactReader() = default;
ArtifactReader::ArtifactReader(ArtifactReader&&) noexcept = default;
ArtifactReader& ArtifactReader::operator=(ArtifactReader&&) noexcept = default;

const fs::path& ArtifactReader::file() const { return impl_->path; }

bool ArtifactReader::Has(const std::string& path) const {
  if (path.empty() || !impl_->Exists(path)) return false;
  H5O_info_t info;
  if (H5Oget_info_by_name(impl_->file.getId(), path.c_str(), &info, H5P_DEFAULT) < 0) return false;
  return info.type == H5O_TYPE_DATASET;
}

namespace {
herr_t CollectDataset(hid_t, const char* name, const H5O_info_t* info, void* out) {
  if (info->type == H5O_TYPE_DATASET) {
    std::string path = name;
    if (path.rfind(kEngineGroup, 0) != 0) static_cast<std::vector<std::string>*>(out)->push_back(path);
  }
  return 0;
}
}  // namespace

std::vector<std::string> ArtifactReader::DatasetPaths() const {
  std::vector<std::string> paths;
  H5Ovisit(impl_->file.getId(), H5_INDEX_NAME, H5_ITER_INC, CollectDataset, &paths);
  std::sort(paths.begin(), paths.end());
  return paths;
}

namespace {
std::vector<std::size_t> Dims(const H5::DataSet& ds) {
  H5::DataSpace space = ds.getSpace();
  const int rank = space.getSimpleExtentNdims();
  std::vector<hsize_t> d(static_cast<std::size_t>(rank));
  if (rank > 0) space.getSimpleExtentDims(d.data());
  return {d.begin(), d.end()};
}
std::size_t Product(const std::vector<std::size_t>& dims) {
  std::size_t n = 1;
  for (auto d : dims) n *= d;
  return n;
}
const char* ClassName(H5T_class_t c) {
  switch (c) {
    case H5T_FLOAT: return "floating point";
    case H5T_INTEGER: return "integer";
    case H5T_STRING: return "string";
    default: return "other";
  }
}
}  // namespace

std::vector<double> ArtifactReader::ReadDoubles(const std::string& path,
                                                std::vector<std::size_t>* dims) const {
  H5::DataSet ds = impl_->Open(path);
  const auto cls = ds.getTypeClass();
  if (cls != H5T_FLOAT)
    impl_->Fail("dataset '" + path + "' is " + ClassName(cls) + ", not float64");
  auto d = Dims(ds);
  std::vector<double> out(Product(d));
  if (!out.empty()) ds.read(out.data(), H5::PredType::NATIVE_DOUBLE);
  if (dims) *dims = d;
  return out;
}

std::vector<std::int64_t> ArtifactReader::ReadInts(const std::string& path,
                                                   std::vector<std::size_t>* dims) const {
  H5::DataSet ds = impl_->Open(path);
  const auto cls = ds.getTypeClass();
  if (cls != H5T_INTEGER)
    impl_->Fail("dataset '" + path + "' is " + ClassName(cls) + ", not int64");
  auto d = Dims(ds);
  std::vector<std::int64_t> out(Product(d));
  if (!out.empty()) ds.read(out.data(), H5::PredType::NATIVE_INT64);
  if (dims) *dims = d;
  return out;
}

std::vector<std::string> ArtifactReader::ReadStrings(const std::string& path) const {
  H5::DataSet ds = impl_->Open(path);
  if (ds.getTypeClass() != H5T_STRING)
    impl_->Fail("dataset '" + path + "' is " + ClassName(ds.getTypeClass()) + ", not string");
  const auto n = Product(Dims(ds));
  std::vector<char*> ptrs(n, nullptr);
  const H5::StrType type = ds.getStrType();
  if (!type.isVariableStr()) impl_->Fail("dataset '" + path + "' is not a variable-length string array");
  std::vector<std::string> out;
  if (n == 0) return out;
  ds.read(ptrs.data(), type);
  out.reserve(n);
  for (char* p : ptrs) out.emplace_back(p ? p : "");
  H5::DataSpace space = ds.getSpace();
  H5Dvlen_reclaim(type.getId(), space.getId(), H5P_DEFAULT, ptrs.data());
  return out;
}

namespace {
// Calls f on the root group (path "") or on the dataset at path.
template <class F>
auto WithObject(const H5::H5File& file, const std::string& path, F&& f) {
  if (path.empty()) {
    H5::Group g = file.openGroup("/");
    return f(static_cast<H5::H5Object&>(g));
  }
  H5::DataSet ds = file.openDataSet(path);
  return f(static_cast<H5::H5Object&>(ds));
}
}  // namespace

bool ArtifactReader::HasAttribute(const std::string& path, const std::string& name) const {
  if (!path.empty() && !Has(path)) return false;
  return WithObject(impl_->file, path, [&](H5::H5Object& obj) { return obj.attrExists(name); });
}

AttributeValue ArtifactReader::ReadAttribute(const std::string& path, const std::string& name) const {
  const std::string where = path.empty() ? "root" : "dataset '" + path + "'";
  if (!path.empty() && !Has(path)) impl_->Fail("no dataset '" + path + "'");
  H5::Attribute attr = WithObject(impl_->file, path, [&](H5::H5Object& obj) {
    if (!obj.attrExists(name)) impl_->Fail("no attribute '" + name + "' on " + where);
    return obj.openAttribute(name);
  });
  switch (attr.getTypeClass()) {
    case H5T_FLOAT: {
      double v;
      attr.read(H5::PredType::NATIVE_DOUBLE, &v);
      return v;
    }
    case H5T_INTEGER: {
      std::int64_t v;
      attr.read(H5::PredType::NATIVE_INT64, &v);
      return v;
    }
    case H5T_STRING: {
      std::string v;
      attr.read(attr.getStrType(), v);
      return v;
    }
    default: impl_->Fail("attribute '" + name + "' on " + where + " has an unsupported type");
  }
}

double ArtifactReader::ReadAttributeDouble(const std::string& path, const std::string& name) const {
  const auto v = ReadAttribute(path, name);
  if (const auto* d = std::get_if<double>(&v)) return *d;
  if (const auto* i = std::get_if<std::int64_t>(&v)) return static_cast<double>(*i);
  impl_->Fail("attribute '" + name + "' is a string, not a number");
}

std::string ArtifactReader::ReadAttributeString(const std::string& path, const std::string& name) const {
  const auto v = ReadAttribute(path, name);
  if (const auto* s = std::get_if<std::string>(&v)) return *s;
  impl_->Fail("attribute '" + name + "' is a number, not a string");
}

Json ArtifactReader::Summary() const {
  return Json::parse(impl_->ReadScalarString(std::string(kEngineGroup) + "/summary"));
}

Json ArtifactReader::Provenance() const {
  return Json::parse(impl_->ReadScalarString(std::string(kEngineGroup) + "/provenance"));
}

std::vector<PointSet> ArtifactReader::PointSets() const {
  const Json j = Json::parse(impl_->ReadScalarString(std::string(kEngineGroup) + "/point_sets"));
  std::vector<PointSet> out;
  for (const auto& s : j)
    out.push_back({s.at("name").get<std::string>(), s.at("positions").get<std::string>(),
                   s.at("fields").get<std::vector<std::string>>(), s.at("time").get<double>()});
  return out;
}

// ---------------------------------------------------------------- loading for verify

namespace {
std::map<std::string, AttributeValue> ReadAllAttributes(const ArtifactReader& in, H5::H5Object& obj,
                                                        const std::string& path) {
  std::map<std::string, AttributeValue> out;
  const int n = obj.getNumAttrs();
  for (int i = 0; i < n; ++i) {
    const std::string name = obj.openAttribute(static_cast<unsigned>(i)).getName();
    out[name] = in.ReadAttribute(path, name);
  }
  return out;
}
}  // namespace

ArtifactWriter LoadArtifact(const fs::path& file, Json* summary) {
  try {
    ArtifactReader in(file);
    ArtifactWriter out;
    H5::H5File h5(file.string(), H5F_ACC_RDONLY);
    for (const auto& path : in.DatasetPaths()) {
      H5::DataSet ds = h5.openDataSet(path);
      std::vector<std::size_t> dims;
      switch (ds.getTypeClass()) {
        case H5T_FLOAT: {
          const auto v = in.ReadDoubles(path, &dims);
          out.WriteDoubles(path, v, dims);
          break;
        }
        case H5T_INTEGER: {
          const auto v = in.ReadInts(path, &dims);
          out.WriteInts(path, v, dims);
          break;
        }
        case H5T_STRING: out.WriteStrings(path, in.ReadStrings(path)); break;
        default: throw TaskError(file.string() + ": dataset '" + path + "' has an unsupported type");
      }
      for (auto& [name, v] : ReadAllAttributes(in, ds, path)) out.SetAttribute(path, name, v);
    }
    H5::Group root = h5.openGroup("/");
    for (auto& [name, v] : ReadAllAttributes(in, root, "")) out.SetAttribute("", name, v);
    for (auto& set : in.PointSets()) out.DeclarePointSet(set);
    if (summary) *summary = in.Summary();
    return out;
  } catch (const H5::Exception& e) {
    throw TaskError(file.string() + ": HDF5 read failed: " + e.getDetailMsg());
  } catch (const Json::exception& e) {
    throw TaskError(file.string() + ": corrupt engine metadata: " + e.what());
  }
}

}  // namespace mpdem::engine
