#include "server/service/tls.h"

#include <fcntl.h>
#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/x509.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "grpcpp/security/tls_certificate_provider.h"
#include "grpcpp/security/tls_credentials_options.h"

namespace dynamem::server {
namespace {

struct BioFree {
  void operator()(BIO* bio) const { BIO_free(bio); }
};
struct X509Free {
  void operator()(X509* x509) const { X509_free(x509); }
};
struct KeyFree {
  void operator()(EVP_PKEY* key) const { EVP_PKEY_free(key); }
};
using Bio = std::unique_ptr<BIO, BioFree>;

// The PEM texts of the three files, read once (what is checked is what is copied).
struct Pem {
  std::string cert, key, client_ca;
};

absl::Status Refused(const std::string& path, absl::string_view flag, absl::string_view what) {
  ERR_clear_error();
  return absl::InvalidArgumentError(absl::StrCat("--", flag, " ", path, ": ", what));
}

absl::StatusOr<std::string> ReadFile(const std::string& path, absl::string_view flag) {
  std::ifstream file(path, std::ios::binary);
  if (!file) return absl::NotFoundError(absl::StrCat("--", flag, " ", path, ": cannot open it"));
  std::ostringstream text;
  text << file.rdbuf();
  return text.str();
}

Bio Memory(const std::string& text) {
  return Bio(BIO_new_mem_buf(text.data(), static_cast<int>(text.size())));
}

using Certificate = std::unique_ptr<X509, X509Free>;

// The first certificate of `pem`, the contents of --`flag` `path`.
absl::StatusOr<Certificate> ParseCertificate(const std::string& pem, const std::string& path,
                                             absl::string_view flag) {
  Certificate cert(PEM_read_bio_X509(Memory(pem).get(), nullptr, nullptr, nullptr));
  if (cert == nullptr) return Refused(path, flag, "no PEM certificate in it");
  return cert;
}

absl::StatusOr<Pem> ReadAndCheck(const TlsOptions& options) {
  Pem pem;
  const std::pair<const std::string*, std::string*> files[] = {
      {&options.cert, &pem.cert}, {&options.key, &pem.key}, {&options.client_ca, &pem.client_ca}};
  const absl::string_view flags[] = {"tls_cert", "tls_key", "tls_client_ca"};
  for (int i = 0; i < 3; ++i) {
    if (files[i].first->empty()) continue;
    absl::StatusOr<std::string> text = ReadFile(*files[i].first, flags[i]);
    if (!text.ok()) return text.status();
    *files[i].second = *std::move(text);
  }
  absl::StatusOr<Certificate> cert = ParseCertificate(pem.cert, options.cert, "tls_cert");
  if (!cert.ok()) return cert.status();
  std::unique_ptr<EVP_PKEY, KeyFree> key(
      PEM_read_bio_PrivateKey(Memory(pem.key).get(), nullptr, nullptr, nullptr));
  if (key == nullptr)
    return Refused(options.key, "tls_key", "no unencrypted PEM private key in it");
  if (X509_check_private_key(cert->get(), key.get()) != 1) {
    return Refused(options.key, "tls_key",
                   absl::StrCat("is not the key of the certificate in ", options.cert));
  }
  if (!options.client_ca.empty()) {
    if (absl::Status s =
            ParseCertificate(pem.client_ca, options.client_ca, "tls_client_ca").status();
        !s.ok()) {
      return s;
    }
  }
  return pem;
}

// Writes `text` to the new file `path` with `mode` and the modification time `mtime`.
absl::Status WriteCopy(const std::string& path, const std::string& text, mode_t mode,
                       int64_t mtime) {
  const int fd = open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, mode);
  if (fd < 0) return absl::InternalError(absl::StrCat("cannot create ", path));
  bool ok = write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size());
  const timespec times[2] = {{mtime, 0}, {mtime, 0}};
  ok = futimens(fd, times) == 0 && ok;
  ok = close(fd) == 0 && ok;
  return ok ? absl::OkStatus() : absl::InternalError(absl::StrCat("cannot write ", path));
}

constexpr char kCert[] = "server.pem";
constexpr char kKey[] = "server.key";
constexpr char kClientCa[] = "client_ca.pem";

}  // namespace

absl::Status TlsOptions::Validate() const {
  if (cert.empty() != key.empty()) {
    return absl::InvalidArgumentError("--tls_cert and --tls_key go together: give both or neither");
  }
  if (!client_ca.empty() && cert.empty()) {
    return absl::InvalidArgumentError("--tls_client_ca needs --tls_cert and --tls_key");
  }
  if (refresh < absl::Seconds(1) || refresh > absl::Hours(1)) {
    return absl::InvalidArgumentError(absl::StrCat("TlsOptions.refresh must be in [1 s, 1 h], got ",
                                                   absl::FormatDuration(refresh)));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<TlsFiles>> TlsFiles::Install(const TlsOptions& options,
                                                            const std::string& prefix) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  std::string dir = prefix + ".tls-XXXXXX";
  if (mkdtemp(dir.data()) == nullptr) {
    return absl::InternalError(absl::StrCat("cannot make a private folder ", dir));
  }
  std::unique_ptr<TlsFiles> files(new TlsFiles(options, std::move(dir)));
  if (absl::Status s = files->Reload(); !s.ok()) return s;
  return files;
}

TlsFiles::~TlsFiles() {
  std::error_code error;
  std::filesystem::remove_all(dir_, error);
}

absl::Status TlsFiles::Reload() {
  absl::StatusOr<Pem> pem = ReadAndCheck(options_);
  if (!pem.ok()) return pem.status();
  // gRPC takes a pair only if the files' modification times (seconds) did not change while it
  // read them: each generation's are later than the last one's, and the link to the folder
  // changes both files at once.
  const int64_t mtime = std::max(absl::ToUnixSeconds(absl::Now()), last_mtime_ + 1);
  const std::string next = std::to_string(generation_ + 1);
  const std::string folder = absl::StrCat(dir_, "/", next);
  std::error_code error;
  std::filesystem::remove_all(folder, error);
  if (mkdir(folder.c_str(), 0700) != 0)
    return absl::InternalError(absl::StrCat("cannot make ", folder));
  const std::pair<const char*, const std::string*> copies[] = {
      {kKey, &pem->key}, {kCert, &pem->cert}, {kClientCa, &pem->client_ca}};
  for (const auto& [name, text] : copies) {
    if (absl::string_view(name) == kClientCa && options_.client_ca.empty()) continue;
    if (absl::Status s = WriteCopy(absl::StrCat(folder, "/", name), *text, 0600, mtime); !s.ok()) {
      return s;
    }
  }
  const std::string link = absl::StrCat(dir_, "/current.new");
  std::filesystem::remove(link, error);
  if (symlink(next.c_str(), link.c_str()) != 0 ||
      rename(link.c_str(), absl::StrCat(dir_, "/current").c_str()) != 0) {
    return absl::InternalError(absl::StrCat("cannot link ", folder));
  }
  // The generation before the last may still be open in a read of gRPC's; older ones are not.
  std::filesystem::remove_all(absl::StrCat(dir_, "/", generation_ - 1), error);
  ++generation_;
  last_mtime_ = mtime;
  return absl::OkStatus();
}

std::shared_ptr<grpc::ServerCredentials> TlsFiles::Credentials() const {
  const std::string current = dir_ + "/current/";
  const auto refresh = static_cast<unsigned int>(absl::ToInt64Seconds(options_.refresh));
  auto provider = std::make_shared<grpc::experimental::FileWatcherCertificateProvider>(
      current + kKey, current + kCert, options_.client_ca.empty() ? "" : current + kClientCa,
      refresh);
  grpc::experimental::TlsServerCredentialsOptions tls(provider);
  tls.watch_identity_key_cert_pairs();
  if (options_.client_ca.empty()) {
    tls.set_cert_request_type(GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE);
  } else {
    tls.watch_root_certs();
    tls.set_cert_request_type(GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  }
  return grpc::experimental::TlsServerCredentials(tls);
}

std::shared_ptr<grpc::ServerCredentials> ServerCredentials(const TlsFiles* files) {
  return files == nullptr ? grpc::InsecureServerCredentials() : files->Credentials();
}

}  // namespace dynamem::server
