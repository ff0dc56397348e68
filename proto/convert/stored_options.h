// A session's options in the form the daemon keeps them: the API's serialized
// dynamem.v1.SessionOptions (the store's options column, a snapshot's, an export header's),
// opaque to server/session/, which gets core's SessionConfig from them here; and the form of the
// names the API takes. No API type in this header. Pure functions, thread-safe.
#ifndef DYNAMEM_PROTO_CONVERT_STORED_OPTIONS_H_
#define DYNAMEM_PROTO_CONVERT_STORED_OPTIONS_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/rl/remote_task.h"

namespace dynamem {

// FromProto (options.h) of the options that `bytes` serialize: its INVALID_ARGUMENT naming the
// field under "options.", or DATA_LOSS when `bytes` do not parse as dynamem.v1.SessionOptions.
absl::StatusOr<SessionConfig> ConfigFromStoredOptions(absl::string_view bytes);

// The options that `bytes` serialize with every default chosen written out (ToProto of their
// FromProto), serialized again, and their config: what a new session stores, so that GetSession
// shows what runs. Errors as ConfigFromStoredOptions.
struct ChosenOptions {
  std::string bytes;
  SessionConfig config;
};
absl::StatusOr<ChosenOptions> ChooseStoredOptions(absl::string_view bytes);

// A name (of a session, a snapshot, a client) or a request id: 1 to 128 bytes of printable ASCII
// without spaces. INVALID_ARGUMENT naming `field` otherwise.
absl::Status CheckName(absl::string_view name, absl::string_view field);

}  // namespace dynamem

#endif  // DYNAMEM_PROTO_CONVERT_STORED_OPTIONS_H_
