// A file's whole contents, for tests that read what a process wrote ("" when it cannot be read).
#ifndef DYNAMEM_TESTS_TESTING_FILES_H_
#define DYNAMEM_TESTS_TESTING_FILES_H_

#include <fstream>
#include <sstream>
#include <string>

namespace dynamem::testing {

inline std::string Slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_FILES_H_
