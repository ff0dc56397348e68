// The daemon's TLS: the server credentials of --tls_cert, --tls_key and --tls_client_ca, whose
// files gRPC re-reads on its own every `refresh` (FileWatcherCertificateProvider: a renewed
// certificate is served without a restart, and a pair that fails to load keeps the previous one
// in use), and the check that the files hold what they should (CheckTlsFiles: at start, so that
// a wrong file is one line and not a handshake that fails later, and on SIGHUP). Plain
// functions, thread-safe.
#ifndef DYNAMEM_SERVER_SERVICE_TLS_H_
#define DYNAMEM_SERVER_SERVICE_TLS_H_

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "grpcpp/security/server_credentials.h"

namespace dynamem::server {

struct TlsOptions {
  // PEM files: the daemon's certificate chain and its private key. Both or neither; empty:
  // plaintext.
  std::string cert;
  std::string key;
  // PEM file of the CAs that sign client certificates: when set, every client must present a
  // certificate they sign (mutual TLS). Default empty: no client certificate asked for.
  std::string client_ca;
  // How often gRPC reads the files again. Default 10 s; in [1 s, 1 day].
  absl::Duration refresh = absl::Seconds(10);

  bool enabled() const { return !cert.empty() || !key.empty(); }
  // INVALID_ARGUMENT naming the flag: a cert without a key, a client CA without either, a
  // refresh out of range.
  absl::Status Validate() const;
};

// OK if the certificate and the key parse and belong together and the client CA (if any)
// holds at least one certificate; else the file and what is wrong with it.
absl::Status CheckTlsFiles(const TlsOptions& options);

// The credentials to listen with: TLS (options validated and checked) or, when it is not
// enabled, plaintext.
std::shared_ptr<grpc::ServerCredentials> ServerCredentials(const TlsOptions& options);

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SERVICE_TLS_H_
