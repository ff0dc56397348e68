// The on-disk form of a state vector: a BLOB of little-endian IEEE-754 doubles, 8 bytes each, so
// every value (-0.0, denormals, infinities) reads back bit for bit. Internal to the store and its
// benchmark. Pure functions and a value type; thread-compatible.
#ifndef DYNAMEM_SERVER_STORE_DOUBLE_BLOB_H_
#define DYNAMEM_SERVER_STORE_DOUBLE_BLOB_H_

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <vector>

#include "absl/strings/string_view.h"

namespace dynamem::server {

// The bytes to store for `values`. On a little-endian machine they are the vector's own memory
// (no copy: `values` must outlive the DoubleBlob and stay unmodified); elsewhere a swapped copy.
class DoubleBlob {
 public:
  explicit DoubleBlob(const std::vector<double>& values) {
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    data_ = values.data();
#else
    copy_.resize(values.size());
    for (size_t i = 0; i < values.size(); ++i) {
      uint64_t bits;
      std::memcpy(&bits, &values[i], 8);
      unsigned char* out = reinterpret_cast<unsigned char*>(&copy_[i]);
      for (int b = 0; b < 8; ++b) out[b] = static_cast<unsigned char>(bits >> (8 * b));
    }
    data_ = copy_.data();
#endif
    size_ = values.size() * sizeof(double);
  }

  const void* data() const { return data_; }
  size_t size() const { return size_; }

 private:
  const void* data_;
  size_t size_;
#if !(defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__)
  std::vector<uint64_t> copy_;
#endif
};

// Decodes `bytes` into `out` (resized; its capacity is reused). false, leaving `out` unspecified,
// when the length is not a multiple of 8.
inline bool DecodeDoubles(absl::string_view bytes, std::vector<double>* out) {
  if (bytes.size() % sizeof(double) != 0) return false;
  out->resize(bytes.size() / sizeof(double));
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
  if (!bytes.empty()) std::memcpy(out->data(), bytes.data(), bytes.size());
#else
  for (size_t i = 0; i < out->size(); ++i) {
    uint64_t bits = 0;
    for (int b = 0; b < 8; ++b) {
      bits |= uint64_t{static_cast<unsigned char>(bytes[8 * i + b])} << (8 * b);
    }
    std::memcpy(&(*out)[i], &bits, 8);
  }
#endif
  return true;
}

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_STORE_DOUBLE_BLOB_H_
