// A session's options in the form the daemon keeps them: the API's serialized
// dynamem.v1.SessionOptions (the store's options column, a snapshot's, an export header's),
// opaque to server/session/, which gets core's SessionConfig from them here; and the form of the
// names the API takes. No API type in this header. Pure functions, thread-safe.
#ifndef DYNAMEM_PROTO_CONVERT_STORED_OPTIONS_H_
#define DYNAMEM_PROTO_CONVERT_STORED_OPTIONS_H_

#include <cstdint>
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
// FromProto, unbounded_capacity set for a capacity of 0), serialized again, and their config:
// what a new session stores, so that GetSession shows what runs. Errors as
// ConfigFromStoredOptions.
struct ChosenOptions {
  std::string bytes;
  SessionConfig config;
};
absl::StatusOr<ChosenOptions> ChooseStoredOptions(absl::string_view bytes);

// The daemon's bounds on a new session's capacity (dynamemd --default_capacity, --max_capacity).
inline constexpr uint64_t kMinDefaultCapacity = 4096;  // the largest k: any fit's neighbours
struct CapacityLimits {
  // What a new session whose options set neither capacity nor unbounded_capacity gets. Default
  // 100000: 21 MB for a 2-D state and one input with lead-ins, well within any memory budget.
  // In [kMinDefaultCapacity, max_capacity] (2^31 when max_capacity is 0).
  uint64_t default_capacity = 100000;
  // The largest capacity a new session may have. Default 10^7 (2.1 GB at that 2-D session's
  // size). 0: no maximum, and an unbounded memory is allowed. At most 2^31.
  uint64_t max_capacity = 10000000;

  // INVALID_ARGUMENT naming the field and its range when a bound is out of it.
  absl::Status Validate() const;
};

// INVALID_ARGUMENT naming `field` when config's capacity is past limits.max_capacity, an
// unbounded one (0) past any maximum.
absl::Status CheckCapacity(const SessionConfig& config, const CapacityLimits& limits,
                           absl::string_view field);

// ChooseStoredOptions of a new session's options `bytes` (a create's, an import's) with capacity
// limits.default_capacity when they set neither it nor unbounded_capacity, then CheckCapacity
// naming options.model.capacity. The session comes with `samples` transitions (an import's
// log): more than the default capacity without a capacity given are refused, not cut to it.
// Stored options keep 0 as unbounded (ConfigFromStoredOptions).
absl::StatusOr<ChosenOptions> ChooseNewOptions(absl::string_view bytes,
                                               const CapacityLimits& limits, uint64_t samples = 0);

// A name (of a session, a snapshot, a client) or a request id: 1 to 128 bytes of printable ASCII
// without spaces. INVALID_ARGUMENT naming `field` otherwise.
absl::Status CheckName(absl::string_view name, absl::string_view field);

}  // namespace dynamem

#endif  // DYNAMEM_PROTO_CONVERT_STORED_OPTIONS_H_
