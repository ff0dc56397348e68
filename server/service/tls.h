// The daemon's TLS from --tls_cert, --tls_key and --tls_client_ca. The files are read and
// checked (the certificate and the key parse and belong together, the client CA holds a
// certificate) at start and on every Reload (SIGHUP), and only files that pass are put in use:
// gRPC serves copies of them from a private folder (FileWatcherCertificateProvider, which
// reads the copies again every `refresh`; they change only on Reload, both at once). So a
// renewed certificate is served without a restart, and a broken or half-written file never
// reaches a handshake: the pair in use stays.
//
// TlsFiles owns the private folder (removed by its destructor; the server must be shut down
// first). Reload and Credentials may be called from any thread, Reload from one at a time.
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
  // PEM files: the daemon's certificate chain and its private key (unencrypted). Both or
  // neither; empty: plaintext.
  std::string cert;
  std::string key;
  // PEM file of the CAs that sign client certificates: when set, every client must present a
  // certificate they sign (mutual TLS). Default empty: no client certificate asked for.
  std::string client_ca;
  // How often gRPC reads the private copies (a Reload is served within this). Default 1 s;
  // in [1 s, 1 h].
  absl::Duration refresh = absl::Seconds(1);

  bool enabled() const { return !cert.empty() || !key.empty(); }
  // INVALID_ARGUMENT naming the flag: a cert without a key, a client CA without either, a
  // refresh out of range.
  absl::Status Validate() const;
};

class TlsFiles {
 public:
  // Checks the files and copies them into a new private folder `prefix`.tls-XXXXXX (mode 0700;
  // dynamemd's is beside its database): the error names the flag, the file and what is wrong
  // with it.
  static absl::StatusOr<std::unique_ptr<TlsFiles>> Install(const TlsOptions& options,
                                                           const std::string& prefix);
  ~TlsFiles();
  TlsFiles(const TlsFiles&) = delete;
  TlsFiles& operator=(const TlsFiles&) = delete;

  // Reads the files again and puts them in use if they pass the checks; else the ones in use
  // stay and the error says why.
  absl::Status Reload();
  // The server credentials over the copies (mutual TLS with a client CA).
  std::shared_ptr<grpc::ServerCredentials> Credentials() const;
  const TlsOptions& options() const { return options_; }

 private:
  TlsFiles(TlsOptions options, std::string dir)
      : options_(std::move(options)), dir_(std::move(dir)) {}

  const TlsOptions options_;
  const std::string dir_;
  int generation_ = 0;      // the copies in use are dir_/<generation_>, linked from dir_/current
  int64_t last_mtime_ = 0;  // of those copies, seconds (each generation's is later)
};

// The credentials of `files`, or plaintext for null.
std::shared_ptr<grpc::ServerCredentials> ServerCredentials(const TlsFiles* files);

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SERVICE_TLS_H_
