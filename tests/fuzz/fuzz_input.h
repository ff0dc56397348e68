// FuzzInput: a libFuzzer input read front to back as the choices of a fuzz target (a byte, a
// small number, a value from a palette, a length-prefixed blob). Reading past the end yields
// zeros and empty blobs, so every input is a complete program. Borrows the bytes; one thread.
#ifndef DYNAMEM_TESTS_FUZZ_FUZZ_INPUT_H_
#define DYNAMEM_TESTS_FUZZ_FUZZ_INPUT_H_

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include "absl/strings/string_view.h"

namespace dynamem::fuzz {

class FuzzInput {
 public:
  FuzzInput(const uint8_t* data, size_t size) : rest_(reinterpret_cast<const char*>(data), size) {}

  bool empty() const { return rest_.empty(); }
  uint8_t Byte() {
    if (rest_.empty()) return 0;
    const uint8_t b = static_cast<uint8_t>(rest_[0]);
    rest_.remove_prefix(1);
    return b;
  }
  uint16_t U16() { return static_cast<uint16_t>(Byte() | (Byte() << 8)); }
  // In [0, n) (n > 0).
  int Below(int n) { return static_cast<int>(U16() % n); }
  bool Bit() { return (Byte() & 1) != 0; }
  // A blob of up to 2^16 - 1 bytes, its length first (u16 little-endian).
  absl::string_view Blob() {
    const size_t n = U16();
    const absl::string_view blob = rest_.substr(0, n);
    rest_.remove_prefix(blob.size());
    return blob;
  }
  // Everything not read yet.
  absl::string_view Rest() {
    const absl::string_view rest = rest_;
    rest_ = {};
    return rest;
  }

 private:
  absl::string_view rest_;
};

// A broken invariant: prints it and aborts, which libFuzzer reports as a crash.
[[noreturn]] inline void Fail(const char* what) {
  std::fprintf(stderr, "fuzz invariant broken: %s\n", what);
  std::abort();
}

}  // namespace dynamem::fuzz

#endif  // DYNAMEM_TESTS_FUZZ_FUZZ_INPUT_H_
