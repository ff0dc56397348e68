#include "client/cli/server_flags.h"

#include <unistd.h>

#include <cmath>
#include <iostream>
#include <utility>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"

namespace dynamem {

void ServerFlags::Register(FlagParser* parser) {
  parser->AddString("server", &server, "address of dynamemd, HOST:PORT");
  parser->AddDouble("timeout", &timeout, "seconds to wait for the connection and for each answer",
                    NumericRange{0.0, std::nullopt, true, false});
  parser->AddString("token", &token,
                    "bearer token for a daemon with --auth_tokens (default: $DYNAMEM_TOKEN; "
                    "visible in the process list, prefer --token_file)");
  parser->AddString("token_file", &token_file, "file holding the bearer token");
  parser->AddString("tls_ca", &tls_ca,
                    "PEM file of the CAs that sign the daemon's certificate: connect with TLS");
  parser->AddString("tls_cert", &tls_cert,
                    "PEM file of this client's certificate, for a daemon with --tls_client_ca");
  parser->AddString("tls_key", &tls_key, "PEM file of the key of --tls_cert");
}

absl::StatusOr<std::unique_ptr<Client>> ServerFlags::Connect() const {
  ClientOptions options;
  options.address = server;
  options.timeout = absl::Seconds(timeout);
  options.token = token;
  options.token_file = token_file;
  options.tls_ca = tls_ca;
  options.tls_cert = tls_cert;
  options.tls_key = tls_key;
  if (server.empty()) return absl::InvalidArgumentError("--server must be HOST:PORT, got ''");
  return Client::Connect(options);
}

absl::StatusOr<std::vector<double>> ParseNumberList(absl::string_view flag,
                                                    absl::string_view text) {
  std::vector<double> values;
  int index = 0;
  for (absl::string_view cell : absl::StrSplit(text, ',')) {
    double value;
    if (!absl::SimpleAtod(cell, &value) || !std::isfinite(value)) {
      return absl::InvalidArgumentError(
          absl::StrCat("--", flag, ": entry ", index + 1, " '", cell, "' is not a finite number"));
    }
    values.push_back(value);
    ++index;
  }
  return values;
}

std::string UniqueClientId(absl::string_view prefix) {
  char host[256] = "";
  gethostname(host, sizeof(host) - 1);
  return absl::StrCat(prefix, "-", host, "-", getpid(), "-", absl::ToUnixMicros(absl::Now()));
}

std::vector<std::string> StateNames(const v1::SessionOptions& options) {
  absl::flat_hash_set<std::string> taken;
  for (const v1::StateDimension& d : options.state()) {
    if (!d.name().empty()) taken.insert(d.name());
  }
  std::vector<std::string> names;
  for (int d = 0; d < options.state_size(); ++d) {
    std::string name = options.state(d).name();
    if (name.empty()) {
      name = absl::StrCat("s", d);
      while (!taken.insert(name).second) name += "_";
    }
    names.push_back(std::move(name));
  }
  return names;
}

void PrintJson(const nlohmann::ordered_json& json) {
  std::cout << json.dump(/*indent=*/-1, ' ', /*ensure_ascii=*/false,
                         nlohmann::ordered_json::error_handler_t::replace)
            << "\n";
}

}  // namespace dynamem
