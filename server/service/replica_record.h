// The place SetReplica gives a daemon in its fleet, kept in a small file beside its database
// (`<db>.replica`) so that it outlives a restart, with the flags it overrode. Precedence at
// start (docs/scaling.md): the stored place holds while --replicas and --replica_index are still
// what they were when it was set; flags changed since then hold instead, and the stored place
// is dropped. Free functions over the file; the caller serializes writes (DynamemService holds
// its replica lock).
#ifndef DYNAMEM_SERVER_SERVICE_REPLICA_RECORD_H_
#define DYNAMEM_SERVER_SERVICE_REPLICA_RECORD_H_

#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "proto/convert/replica.h"

namespace dynamem::server {

// What `<db>.replica` holds: a line "dynamem-replica 1", a line "place COUNT INDEX" (the place
// SetReplica gave) and a line "flags COUNT INDEX" (the daemon's flags at the time).
struct ReplicaRecord {
  ReplicaPlace place;
  ReplicaPlace flags;
};

// The record beside the database at `db_path`; none when the file is missing. DATA_LOSS naming
// the file when it does not parse or holds an invalid place.
absl::StatusOr<std::optional<ReplicaRecord>> LoadReplicaRecord(const std::string& db_path);
// Writes the record durably (client/lib/durable_file.h: `<db>.replica.tmp` fsynced, renamed
// over the file, the folder fsynced), so that an acknowledged SetReplica survives a power loss.
// An error names the file.
absl::Status SaveReplicaRecord(const std::string& db_path, const ReplicaRecord& record);
// Removes the record (OK when there is none).
absl::Status RemoveReplicaRecord(const std::string& db_path);

// The place a daemon whose database is at `db_path` takes when started with `flags`: the
// record's place if the record was written under the same flags; otherwise the flags', and a
// record written under other flags is removed (so that flags set back later do not revive it).
// A damaged record is an error (LoadReplicaRecord's): the daemon does not guess its place.
absl::StatusOr<ReplicaPlace> StartingPlace(const std::string& db_path, const ReplicaPlace& flags);

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SERVICE_REPLICA_RECORD_H_
