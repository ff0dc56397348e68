#include "server/service/tls.h"

#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/x509.h>

#include <memory>

#include "absl/strings/str_cat.h"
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

absl::StatusOr<Bio> Open(const std::string& path, absl::string_view flag) {
  Bio bio(BIO_new_file(path.c_str(), "r"));
  if (bio == nullptr) {
    ERR_clear_error();
    return absl::NotFoundError(absl::StrCat("--", flag, " ", path, ": cannot open it"));
  }
  return bio;
}

absl::Status Unreadable(const std::string& path, absl::string_view flag, absl::string_view what) {
  ERR_clear_error();
  return absl::InvalidArgumentError(absl::StrCat("--", flag, " ", path, ": ", what));
}

}  // namespace

absl::Status TlsOptions::Validate() const {
  if (cert.empty() != key.empty()) {
    return absl::InvalidArgumentError("--tls_cert and --tls_key go together: give both or neither");
  }
  if (!client_ca.empty() && cert.empty()) {
    return absl::InvalidArgumentError("--tls_client_ca needs --tls_cert and --tls_key");
  }
  if (refresh < absl::Seconds(1) || refresh > absl::Hours(24)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--tls_refresh_s must be in [1, 86400], got ", absl::ToInt64Seconds(refresh)));
  }
  return absl::OkStatus();
}

absl::Status CheckTlsFiles(const TlsOptions& options) {
  if (!options.enabled()) return absl::OkStatus();
  absl::StatusOr<Bio> cert_file = Open(options.cert, "tls_cert");
  if (!cert_file.ok()) return cert_file.status();
  std::unique_ptr<X509, X509Free> cert(
      PEM_read_bio_X509(cert_file->get(), nullptr, nullptr, nullptr));
  if (cert == nullptr) return Unreadable(options.cert, "tls_cert", "no PEM certificate in it");
  absl::StatusOr<Bio> key_file = Open(options.key, "tls_key");
  if (!key_file.ok()) return key_file.status();
  std::unique_ptr<EVP_PKEY, KeyFree> key(
      PEM_read_bio_PrivateKey(key_file->get(), nullptr, nullptr, nullptr));
  if (key == nullptr) {
    return Unreadable(options.key, "tls_key", "no unencrypted PEM private key in it");
  }
  if (X509_check_private_key(cert.get(), key.get()) != 1) {
    return Unreadable(options.key, "tls_key",
                      absl::StrCat("is not the key of the certificate in ", options.cert));
  }
  if (!options.client_ca.empty()) {
    absl::StatusOr<Bio> ca_file = Open(options.client_ca, "tls_client_ca");
    if (!ca_file.ok()) return ca_file.status();
    std::unique_ptr<X509, X509Free> ca(
        PEM_read_bio_X509(ca_file->get(), nullptr, nullptr, nullptr));
    if (ca == nullptr) {
      return Unreadable(options.client_ca, "tls_client_ca", "no PEM certificate in it");
    }
  }
  return absl::OkStatus();
}

std::shared_ptr<grpc::ServerCredentials> ServerCredentials(const TlsOptions& options) {
  if (!options.enabled()) return grpc::InsecureServerCredentials();
  const auto refresh = static_cast<unsigned int>(absl::ToInt64Seconds(options.refresh));
  auto provider = std::make_shared<grpc::experimental::FileWatcherCertificateProvider>(
      options.key, options.cert, options.client_ca, refresh);
  grpc::experimental::TlsServerCredentialsOptions tls(provider);
  tls.watch_identity_key_cert_pairs();
  if (options.client_ca.empty()) {
    tls.set_cert_request_type(GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE);
  } else {
    tls.watch_root_certs();
    tls.set_cert_request_type(GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  }
  return grpc::experimental::TlsServerCredentials(tls);
}

}  // namespace dynamem::server
