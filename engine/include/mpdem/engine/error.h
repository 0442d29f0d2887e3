// Errors in three tiers (docs/design.md §7.7): a bug aborts with file and line; a user error is a
// UserError (exit status 2, nothing written to the cache); a task that fails at run time
// throws TaskError (or any std::exception), is recorded as failed and its dependents skipped.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <string_view>

namespace mpdem {

// Bad manifest, bad value, missing file. The message already says what, where (file, JSON
// path, stage, task) and why.
class UserError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A task that cannot complete (solver failure, unreadable input artifact, ...).
class TaskError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Text safe to print on a terminal and to store: control characters and bytes that are not
// part of valid UTF-8 become escapes (\n, \t, \xNN); everything else is kept.
inline std::string EscapeControl(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  auto hex = [&out](unsigned char c) {
    static const char* digits = "0123456789abcdef";
    out += "\\x";
    out += digits[c >> 4];
    out += digits[c & 0xF];
  };
  for (std::size_t i = 0; i < text.size();) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c < 0x80) {
      if (c == '\n') out += "\\n";
      else if (c == '\t') out += "\\t";
      else if (c == '\r') out += "\\r";
      else if (c < 0x20 || c == 0x7F) hex(c);
      else out += static_cast<char>(c);
      ++i;
      continue;
    }
    // A UTF-8 sequence: lead byte, then continuation bytes (no overlong forms, no surrogates).
    std::size_t n = c >= 0xC2 && c <= 0xDF ? 2 : c >= 0xE0 && c <= 0xEF ? 3 : c >= 0xF0 && c <= 0xF4 ? 4 : 0;
    bool ok = n > 0 && i + n <= text.size();
    for (std::size_t k = 1; ok && k < n; ++k) ok = (static_cast<unsigned char>(text[i + k]) & 0xC0) == 0x80;
    if (ok && n == 3) {
      const auto c1 = static_cast<unsigned char>(text[i + 1]);
      ok = !(c == 0xE0 && c1 < 0xA0) && !(c == 0xED && c1 >= 0xA0);
    }
    if (ok && n == 4) {
      const auto c1 = static_cast<unsigned char>(text[i + 1]);
      ok = !(c == 0xF0 && c1 < 0x90) && !(c == 0xF4 && c1 >= 0x90);
    }
    if (!ok) {
      hex(c);
      ++i;
      continue;
    }
    out.append(text.substr(i, n));
    i += n;
  }
  return out;
}

// Input quoted in a message: escaped (EscapeControl), cut after max_chars bytes of the input
// with "..." appended, in single quotes. A message never carries more than that of a file's
// content or of a value.
inline std::string Quoted(std::string_view text, std::size_t max_chars = 80) {
  const bool cut = text.size() > max_chars;
  std::size_t end = cut ? max_chars : text.size();
  while (cut && end > 0 && (static_cast<unsigned char>(text[end]) & 0xC0) == 0x80) --end;  // whole characters
  std::string out(1, '\'');
  out += EscapeControl(text.substr(0, end));
  out += cut ? "...'" : "'";
  return out;
}

[[noreturn]] inline void AssertFailed(const char* expr, const char* file, int line,
                                      const std::string& message) {
  std::fprintf(stderr, "mpdem: internal error at %s:%d: %s (%s)\n", file, line,
               message.c_str(), expr);
  std::abort();
}

}  // namespace mpdem

// Broken invariant: always checked, aborts with file and line. Never use for user input.
#define MPDEM_ASSERT(cond, message)                                       \
  do {                                                                    \
    if (!(cond)) ::mpdem::AssertFailed(#cond, __FILE__, __LINE__, (message)); \
  } while (0)
