// Throw-away TLS material for tests, made with the `openssl` command in a test's folder: a CA
// (ca.pem), a daemon certificate for 127.0.0.1 and localhost (server.pem, server.key), a client
// certificate (client.pem, client.key), all signed by the CA, and another CA (other_ca.pem) with
// a daemon certificate of its own (other_server.pem, other_server.key: a renewal from another
// CA). Valid for a day. Pure function over the folder.
#ifndef DYNAMEM_TESTS_TESTING_TLS_MATERIAL_H_
#define DYNAMEM_TESTS_TESTING_TLS_MATERIAL_H_

#include <cstdlib>
#include <fstream>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace dynamem::testing {

struct TlsMaterial {
  std::string ca, other_ca, server_cert, server_key, client_cert, client_key, other_server_cert,
      other_server_key;
};

inline absl::StatusOr<TlsMaterial> MakeTlsMaterial(const std::string& dir) {
  const std::string key = "-newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes";
  {
    std::ofstream ext(dir + "/server.ext");
    ext << "subjectAltName=IP:127.0.0.1,DNS:localhost\n";
  }
  const std::string commands[] = {
      absl::StrCat("openssl req -x509 ", key, " -keyout ca.key -out ca.pem -days 1 -subj /CN=ca"),
      absl::StrCat("openssl req -x509 ", key,
                   " -keyout other_ca.key -out other_ca.pem -days 1 -subj /CN=other"),
      absl::StrCat("openssl req ", key, " -keyout server.key -out server.csr -subj /CN=localhost"),
      "openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -days 1 "
      "-extfile server.ext -out server.pem",
      absl::StrCat("openssl req ", key, " -keyout client.key -out client.csr -subj /CN=robot"),
      "openssl x509 -req -in client.csr -CA ca.pem -CAkey ca.key -CAcreateserial -days 1 "
      "-out client.pem",
      absl::StrCat("openssl req ", key,
                   " -keyout other_server.key -out other_server.csr -subj /CN=localhost"),
      "openssl x509 -req -in other_server.csr -CA other_ca.pem -CAkey other_ca.key "
      "-CAcreateserial -days 1 -extfile server.ext -out other_server.pem",
  };
  for (const std::string& command : commands) {
    const std::string line = absl::StrCat("cd '", dir, "' && ", command, " >>openssl.log 2>&1");
    if (std::system(line.c_str()) != 0) {
      return absl::InternalError(absl::StrCat("failed: ", command, " (see ", dir, "/openssl.log)"));
    }
  }
  TlsMaterial files;
  files.ca = dir + "/ca.pem";
  files.other_ca = dir + "/other_ca.pem";
  files.server_cert = dir + "/server.pem";
  files.server_key = dir + "/server.key";
  files.client_cert = dir + "/client.pem";
  files.client_key = dir + "/client.key";
  files.other_server_cert = dir + "/other_server.pem";
  files.other_server_key = dir + "/other_server.key";
  return files;
}

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_TLS_MATERIAL_H_
