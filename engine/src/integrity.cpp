#include "integrity.h"

#include <sys/stat.h>

#include <cerrno>
#include <cstring>

#include "artifact_store.h"
#include "canonical_json.h"

namespace mpdem::engine {

namespace fs = std::filesystem;

std::optional<ArtifactStat> StatArtifact(const fs::path& file, std::string* why) {
  struct stat st {};
  if (::lstat(file.c_str(), &st) != 0) {
    if (why) *why = errno == ENOENT ? "artifact file missing" : std::string("cannot stat: ") + std::strerror(errno);
    return std::nullopt;
  }
  if (!S_ISREG(st.st_mode)) {
    if (why) *why = "artifact is " + NonRegularFileKind(file, false) + ", not a regular file";
    return std::nullopt;
  }
  ArtifactStat out;
  out.size = static_cast<long long>(st.st_size);
  out.identity = std::to_string(st.st_ino) + ":" +
                 std::to_string(st.st_mtim.tv_sec * 1000000000LL + st.st_mtim.tv_nsec) + ":" +
                 std::to_string(st.st_ctim.tv_sec * 1000000000LL + st.st_ctim.tv_nsec);
  return out;
}

std::string ArtifactPathProblem(const TaskRecord& r) {
  const bool hex_key = r.key.size() == 64 && r.key.find_first_not_of("0123456789abcdef") == std::string::npos;
  if (!hex_key) return "the record's key is not a task key";
  const std::string want = "artifacts/" + r.key.substr(0, 2) + "/" + r.key + ".h5";
  if (r.artifact != want) return "the record names an artifact outside its place in the cache";
  return "";
}

std::string CheckArtifact(Cache& cache, const TaskRecord& r, bool full) {
  if (auto why = ArtifactPathProblem(r); !why.empty()) return why;
  const fs::path file = cache.ArtifactFile(r);
  std::string why;
  const auto st = StatArtifact(file, &why);
  if (!st) return why;
  if (r.file_size >= 0 && st->size != r.file_size)
    return "size " + std::to_string(st->size) + " bytes, recorded " + std::to_string(r.file_size);
  if (!full && !r.file_identity.empty() && st->identity == r.file_identity) return "";
  std::string found;
  try {
    found = FileSha256Hex(file, false);
  } catch (const std::exception& e) {
    return std::string("unreadable: ") + e.what();
  }
  if (found != r.file_sha256)
    return "file_sha256 mismatch (recorded " + r.file_sha256.substr(0, 12) + ", found " + found.substr(0, 12) + ")";
  if (st->identity != r.file_identity || st->size != r.file_size) cache.UpdateIdentity(r.key, st->size, st->identity);
  return "";
}

fs::path SetAside(Cache& cache, const TaskRecord& r) {
  fs::path moved;
  if (ArtifactPathProblem(r).empty()) {
    const fs::path file = cache.ArtifactFile(r);
    std::error_code ec;
    if (fs::symlink_status(file, ec).type() != fs::file_type::not_found && !ec) {
      const fs::path dir = cache.dir() / kQuarantineDir;
      fs::create_directories(dir, ec);
      moved = dir / (r.key + "." + std::to_string(static_cast<long long>(UnixTimeNow() * 1000)) + ".h5");
      fs::rename(file, moved, ec);  // a symbolic link is moved itself, never followed
      if (ec) {
        fs::remove(file, ec);
        moved.clear();
      }
    }
  }
  cache.Remove(r.key);
  return moved;
}

}  // namespace mpdem::engine
