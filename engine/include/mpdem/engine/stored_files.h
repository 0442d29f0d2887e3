// How a stage stores whole files inside its (cached) artifact - the `report` stage stores its
// plots and pages this way - so that `mpdem export KEY --format files -o DIR` and
// `mpdem report MANIFEST -o DIR` can write them back out byte for byte.
//
// Convention (one dataset per file):
//   dataset   "files/<name>"  a string dataset of exactly one element, the file's content;
//                             <name> is a plain file name (no '/'), e.g. "density_stress.png"
//   attribute "encoding"      "base64": the element is the RFC 4648 section 4 encoding of the
//                                       bytes (alphabet A-Z a-z 0-9 + /, '=' padding, no line
//                                       breaks) - used for binary files (PNG);
//                             "utf-8":  the element is the file's text itself (SVG, HTML, MD)
//   attribute "media_type"    "image/png", "image/svg+xml", "text/html", "text/markdown"
// The report's summary lists the same files under "files": [{"name", "encoding",
// "media_type", "bytes"}] (bytes = decoded size).
#pragma once

#include <string>
#include <string_view>

namespace mpdem::engine {

inline constexpr const char* kFilesGroup = "files/";
inline constexpr const char* kEncodingAttribute = "encoding";
inline constexpr const char* kMediaTypeAttribute = "media_type";

// RFC 4648 base64 (standard alphabet, '=' padding, no line breaks).
std::string Base64Encode(std::string_view bytes);
// Inverse of Base64Encode; throws std::invalid_argument naming the offset of the first
// character that is not valid base64 (or a bad length).
std::string Base64Decode(std::string_view text);

}  // namespace mpdem::engine
