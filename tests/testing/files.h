// Files as the tests read and damage them: a file's whole contents, for tests that read what a
// process wrote, and a bit flipped in place, for tests of corruption.
#ifndef DYNAMEM_TESTS_TESTING_FILES_H_
#define DYNAMEM_TESTS_TESTING_FILES_H_

#include <cstdint>
#include <fstream>
#include <sstream>
#include <string>

namespace dynamem::testing {

// Flips bit `bit` of byte `byte` of `file`, in place.
inline void FlipBit(const std::string& file, uint64_t byte, int bit) {
  std::fstream f(file, std::ios::in | std::ios::out | std::ios::binary);
  f.seekg(static_cast<std::streamoff>(byte));
  char c = 0;
  f.get(c);
  c = static_cast<char>(c ^ (1 << bit));
  f.seekp(static_cast<std::streamoff>(byte));
  f.put(c);
}

// The whole contents of `path` ("" when it cannot be read).
inline std::string Slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_FILES_H_
