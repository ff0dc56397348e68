// The flags every remote command shares (--server, --timeout, --token, --token_file, --tls_ca,
// --tls_cert, --tls_key) and the connection they describe, plus small parsers and the `--json`
// printer the remote commands have in common. Plain values and free functions.
#ifndef DYNAMEM_CLIENT_CLI_SERVER_FLAGS_H_
#define DYNAMEM_CLIENT_CLI_SERVER_FLAGS_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "client/cli/flag_parser.h"
#include "client/lib/client.h"
#include "nlohmann/json.hpp"

namespace dynamem {

struct ServerFlags {
  std::string server = ClientOptions().address;
  // Seconds; the client's per-call deadline (ClientOptions::timeout).
  double timeout = absl::ToDoubleSeconds(ClientOptions().timeout);
  // ClientOptions' fields of the same names (empty token and token_file: $DYNAMEM_TOKEN).
  std::string token;
  std::string token_file;
  std::string tls_ca;
  std::string tls_cert;
  std::string tls_key;

  // Declares the flags on `parser` (defaults: the fields' values).
  void Register(FlagParser* parser);
  // Connects to --server; UNAVAILABLE naming the address when nothing answers in --timeout.
  absl::StatusOr<std::unique_ptr<Client>> Connect() const;
};

// "0.5,-1,2" as numbers; INVALID_ARGUMENT naming `flag` and the entry.
absl::StatusOr<std::vector<double>> ParseNumberList(absl::string_view flag, absl::string_view text);

// Prints `json` on one line of stdout, compact: numbers stay numbers (protobuf's JSON mapping
// quotes 64-bit integers), doubles in their shortest round-trip form, non-finite ones as null,
// bytes that are not UTF-8 as U+FFFD.
void PrintJson(const nlohmann::ordered_json& json);

// A client_id no other run uses: `prefix`, the host, the process id and the time.
std::string UniqueClientId(absl::string_view prefix);

// The names of a session's state dimensions (CSV columns): "s<d>" for an unnamed one, with "_"
// appended while a named one is called so (the server refuses only equal given names).
std::vector<std::string> StateNames(const v1::SessionOptions& options);

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_CLI_SERVER_FLAGS_H_
