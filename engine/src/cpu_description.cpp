// DescribeCpu (bench.h): which kind of CPU a benchmark ran on, so that every figure names it.
// Cache sizes come from sysfs where the kernel lists them, else from CPUID: the deterministic
// cache leaves (4 on Intel, 0x8000001D on AMD), else AMD's legacy leaves 0x80000005/6 (which a
// virtual machine may fill with its host's totals: the source is reported with them).
#include <fstream>
#include <sstream>
#include <string>

#include "mpdem/engine/bench.h"

#if defined(__x86_64__) && defined(__GNUC__)
#include <cpuid.h>
#endif

namespace mpdem::engine {
namespace {

std::string Trim(const std::string& s) {
  const auto a = s.find_first_not_of(" \t");
  const auto b = s.find_last_not_of(" \t\r\n");
  return a == std::string::npos ? "" : s.substr(a, b - a + 1);
}

// "48K", "1024K", "32M" -> bytes.
std::int64_t SizeBytes(const std::string& text) {
  std::int64_t value = 0;
  std::size_t k = 0;
  while (k < text.size() && text[k] >= '0' && text[k] <= '9') value = 10 * value + (text[k++] - '0');
  if (k < text.size() && (text[k] == 'K' || text[k] == 'k')) value *= 1024;
  if (k < text.size() && (text[k] == 'M' || text[k] == 'm')) value *= 1024 * 1024;
  return value;
}

bool CachesFromSysfs(int cpu, CpuDescription& d) {
  bool any = false;
  for (int index = 0; index < 8; ++index) {
    const std::string dir = "/sys/devices/system/cpu/cpu" + std::to_string(cpu) + "/cache/index" + std::to_string(index) + "/";
    std::ifstream level_file(dir + "level"), type_file(dir + "type"), size_file(dir + "size");
    int level = 0;
    std::string type, size;
    if (!(level_file >> level) || !(type_file >> type) || !(size_file >> size)) continue;
    const std::int64_t bytes = SizeBytes(size);
    if (level == 1 && type == "Data") d.l1d_bytes = bytes;
    if (level == 2 && type != "Instruction") d.l2_bytes = bytes;
    if (level == 3 && type != "Instruction") d.l3_bytes = bytes;
    any = true;
  }
  return any;
}

#if defined(__x86_64__) && defined(__GNUC__)
// Deterministic cache parameters (Intel leaf 4, AMD leaf 0x8000001D): ways x partitions x line
// size x sets per level.
bool CachesFromDeterministicLeaf(unsigned leaf, CpuDescription& d) {
  bool any = false;
  for (unsigned sub = 0; sub < 16; ++sub) {
    unsigned a = 0, b = 0, c = 0, e = 0;
    __cpuid_count(leaf, sub, a, b, c, e);
    const unsigned type = a & 31u;
    if (type == 0) break;
    const unsigned level = (a >> 5) & 7u;
    const std::int64_t bytes = static_cast<std::int64_t>(((b >> 22) & 1023u) + 1) * (((b >> 12) & 1023u) + 1) *
                               ((b & 4095u) + 1) * (static_cast<std::int64_t>(c) + 1);
    if (level == 1 && type == 1) d.l1d_bytes = bytes;
    if (level == 2 && type != 2) d.l2_bytes = bytes;
    if (level == 3 && type != 2) d.l3_bytes = bytes;
    any = true;
  }
  return any;
}
#endif

}  // namespace

CpuDescription DescribeCpu(int cpu) {
  CpuDescription d;
  {
    std::ifstream info("/proc/cpuinfo");
    std::string line;
    int processor = -1;
    bool in_block = false;
    while (std::getline(info, line)) {
      const auto colon = line.find(':');
      if (colon == std::string::npos) continue;
      const std::string key = Trim(line.substr(0, colon)), value = Trim(line.substr(colon + 1));
      if (key == "processor") {
        processor = std::atoi(value.c_str());
        in_block = processor == cpu || (cpu < 0 && processor == 0);
        continue;
      }
      if (!in_block) continue;
      if (key == "vendor_id") d.vendor = value;
      if (key == "model name") d.model_name = value;
      if (key == "cpu family") d.family = std::atoi(value.c_str());
      if (key == "model") d.model = std::atoi(value.c_str());
      if (key == "flags") {
        std::istringstream flags(value);
        std::string f;
        while (flags >> f) {
          if (f == "avx2") d.avx2 = true;
          if (f == "avx512f") d.avx512f = true;
        }
      }
    }
  }
  if (CachesFromSysfs(cpu < 0 ? 0 : cpu, d)) {
    d.cache_source = "sysfs";
    return d;
  }
#if defined(__x86_64__) && defined(__GNUC__)
  const unsigned max_ext = __get_cpuid_max(0x80000000u, nullptr);
  if (d.vendor == "GenuineIntel" && CachesFromDeterministicLeaf(4, d)) {
    d.cache_source = "cpuid leaf 4";
  } else if (d.vendor == "AuthenticAMD" && max_ext >= 0x8000001Du && CachesFromDeterministicLeaf(0x8000001Du, d)) {
    d.cache_source = "cpuid leaf 0x8000001D";
  } else if (d.vendor == "AuthenticAMD" && max_ext >= 0x80000006u) {
    unsigned a = 0, b = 0, c = 0, e = 0;
    __cpuid(0x80000005u, a, b, c, e);
    d.l1d_bytes = static_cast<std::int64_t>(c >> 24) * 1024;
    __cpuid(0x80000006u, a, b, c, e);
    d.l2_bytes = static_cast<std::int64_t>(c >> 16) * 1024;
    d.l3_bytes = static_cast<std::int64_t>(e >> 18) * 512 * 1024;
    d.cache_source = "cpuid leaves 0x80000005/6 (a virtual machine may report its host's totals)";
  }
#endif
  return d;
}

Json CpuDescription::ToJson() const {
  auto bytes = [](std::int64_t b) { return b > 0 ? Json(b) : Json(nullptr); };
  return Json{{"model_name", model_name},
              {"vendor", vendor},
              {"family", family},
              {"model", model},
              {"widest_simd", avx512f ? "avx512" : avx2 ? "avx2" : "baseline"},
              {"l1d_bytes", bytes(l1d_bytes)},
              {"l2_bytes", bytes(l2_bytes)},
              {"l3_bytes", bytes(l3_bytes)},
              {"cache_source", cache_source.empty() ? Json(nullptr) : Json(cache_source)}};
}

std::string CpuDescription::Summary() const {
  std::ostringstream s;
  s << (model_name.empty() ? "unknown CPU" : model_name) << " (family " << family << " model " << model << ", "
    << (avx512f ? "AVX-512" : avx2 ? "AVX2" : "no AVX2") << ", L1d " << l1d_bytes / 1024 << " KiB, L2 "
    << l2_bytes / 1024 << " KiB, L3 " << l3_bytes / 1048576 << " MiB)";
  return s.str();
}

}  // namespace mpdem::engine
