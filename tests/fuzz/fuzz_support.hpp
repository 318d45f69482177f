// Shared pieces of efeplan's fuzz harnesses: the libFuzzer entry point's
// declaration, a reader that turns fuzz bytes into bounded numbers, and the
// invariant checks. A violated invariant prints what broke and aborts, which
// libFuzzer records as a crash (and the corpus replay test as a failure).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "../common/json_checks.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace efeplan_fuzz {

// EFEPLAN_FUZZ_VERBOSE set: the harnesses say what each input did.
inline bool verbose() {
  static const bool on = std::getenv("EFEPLAN_FUZZ_VERBOSE") != nullptr;
  return on;
}

[[noreturn]] inline void violated(const std::string& what) {
  std::fprintf(stderr, "efeplan fuzz invariant violated: %s\n", what.c_str());
  std::fflush(stderr);
  std::abort();
}

inline void expect(bool ok, const std::string& what) {
  if (!ok) violated(what);
}

// Fuzz bytes read front to back; once they run out every read gives 0, so a
// short input still builds a complete (small, default-like) problem.
class Reader {
 public:
  Reader(const uint8_t* data, size_t size) : data_(data), size_(size) {}

  [[nodiscard]] bool empty() const { return pos_ >= size_; }
  uint8_t byte() { return pos_ < size_ ? data_[pos_++] : 0; }
  uint16_t word() {
    const unsigned hi = byte(), lo = byte();
    return static_cast<uint16_t>((hi << 8U) | lo);
  }
  // An integer in [0, n).
  int pick(int n) { return n <= 1 ? 0 : static_cast<int>(byte() % static_cast<unsigned>(n)); }
  bool flag() { return (byte() & 1U) != 0; }
  // A number in [0, 1] with 16 bits of resolution.
  double unit() { return static_cast<double>(word()) / 65535.0; }
  // A number in [-1, 1]; zero bytes give 0.
  double signed_unit() {
    const auto v = static_cast<int16_t>(word());
    return std::max(-1.0, static_cast<double>(v) / 32767.0);
  }
  // 10^e with e in [lo, hi]; zero bytes give the middle decade.
  double decade(double lo, double hi) {
    return std::pow(10.0, 0.5 * (lo + hi) + 0.5 * (hi - lo) * signed_unit());
  }

 private:
  const uint8_t* data_;
  size_t size_;
  size_t pos_ = 0;
};

// Whether every number in the document is finite; `where` receives the
// pointer of the first one that is not (tests/common/json_checks.hpp).
using efeplan::test::all_numbers_finite;

// RFC 6901: empty (the whole document) or '/'-separated tokens in which '~'
// only appears as "~0" or "~1".
inline bool is_json_pointer(const std::string& p) {
  if (p.empty()) return true;
  if (p.front() != '/') return false;
  for (size_t i = 0; i < p.size(); ++i) {
    if (p[i] == '~' && (i + 1 >= p.size() || (p[i + 1] != '0' && p[i + 1] != '1'))) return false;
  }
  return true;
}

}  // namespace efeplan_fuzz
