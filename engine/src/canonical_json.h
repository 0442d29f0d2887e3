// Canonical JSON (RFC 8785, "JSON Canonicalization Scheme") and SHA-256 digests: the bytes
// that task keys and data digests are computed from.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "mpdem/engine/artifact.h"

namespace mpdem::engine {

// RFC 8785: object keys sorted by their UTF-16 code units, no whitespace, strings with the
// minimal escapes, numbers as ECMAScript Number.prototype.toString of the IEEE double
// (shortest round trip; 1e3, 1000 and 1000.0 all give "1000"). Integers are numbers: they go
// through the same double formatting so that 3 and 3.0 give the same text.
// Throws std::invalid_argument for NaN or infinity (not representable in JSON).
std::string CanonicalJson(const Json& value);

// ECMAScript Number::toString of a finite double (RFC 8785 section 3.2.2.3).
std::string FormatNumber(double value);

// Lower-case hex SHA-256 (OpenSSL).
std::string Sha256Hex(std::string_view bytes);
// SHA-256 of a regular file's content. Throws std::runtime_error naming the file when it is
// unreadable or not a regular file (a directory, device or FIFO is never read: /dev/zero
// would never end, a FIFO would block). follow_symlinks = false: a symbolic link is refused
// too (artifacts, whose links could point out of the cache).
std::string FileSha256Hex(const std::filesystem::path& file, bool follow_symlinks = true);

// What a path is when it is not a regular file: "missing", "a directory", "a symbolic link"
// (only when follow_symlinks is false), "a FIFO", "a device", "a socket"; "" for a regular file.
std::string NonRegularFileKind(const std::filesystem::path& file, bool follow_symlinks);

// Incremental SHA-256 for large serialisations.
class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;
  void Update(const void* data, std::size_t size);
  void Update(std::string_view bytes) { Update(bytes.data(), bytes.size()); }
  std::string HexDigest();  // finishes the digest

 private:
  void* ctx_;
};

}  // namespace mpdem::engine
