// The `dynamem` commands of a sharded fleet (docs/scaling.md): the sessions of every replica
// listed together, and `rebalance`, which moves every session whose owner (proto/convert/
// replica.h) changes under a new replica list, and empties the replicas that leave it. They
// talk to each replica directly, never through the proxy. Stateless; errors are one line naming the
// replica and the session.
#ifndef DYNAMEM_CLIENT_CLI_SHARD_COMMANDS_H_
#define DYNAMEM_CLIENT_CLI_SHARD_COMMANDS_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "client/cli/server_flags.h"

namespace dynamem {

// "A,B,C" as addresses; INVALID_ARGUMENT naming `flag` for an empty entry or list.
absl::StatusOr<std::vector<std::string>> ParseReplicaList(absl::string_view flag,
                                                          absl::string_view text);

// `dynamem sessions --replicas A,B,C`: every replica's sessions, each with its replica and
// whether that replica owns it ("moving" when it does not). `server` gives the shared
// connection flags (its --server is not used). UNAVAILABLE naming the replicas that did not
// answer, once the others are printed.
absl::Status PrintReplicaSessions(const ServerFlags& server,
                                  const std::vector<std::string>& replicas, bool json);

absl::Status RunRebalance(const std::string& path, absl::Span<const std::string> args);

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_CLI_SHARD_COMMANDS_H_
