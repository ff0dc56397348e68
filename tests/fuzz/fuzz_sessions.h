// What session_fuzz and its seeds (fuzz_corpus) share: the framing of a request sequence and
// the preset sessions. An input is a sequence of records, each an op byte (its low 5 bits the
// op, its top bit a flag), a u16 little-endian length and that many payload bytes: a serialized
// dynamem.v1 request for the ops that take one, or a few choice bytes for the presets. The preset
// sessions "s0".."s3" are a small pendulum-like task (2 state dimensions, one periodic, 3
// actions) under any algorithm, with tiny tile codings so that a step costs microseconds.
// Pure functions.
#ifndef DYNAMEM_TESTS_FUZZ_FUZZ_SESSIONS_H_
#define DYNAMEM_TESTS_FUZZ_FUZZ_SESSIONS_H_

#include <cmath>
#include <cstdint>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "dynamem/v1/dynamem.pb.h"

namespace dynamem::fuzz {

enum class SessionOp : uint8_t {
  kCreate = 0,       // CreateSessionRequest
  kCreatePreset,     // [algorithm (0 none .. 5 la dyna), capacity (0: unbounded), name]
  kDelete,           // DeleteSessionRequest
  kControl,          // ControlRequest; one that names a session and a client opens a stream
  kIngest,           // IngestRequest; likewise
  kAct,              // ActRequest
  kPredict,          // PredictRequest
  kLeadIn,           // LeadInRequest
  kStats,            // GetStatsRequest
  kClient,           // GetClientRequest
  kCreateSnapshot,   // CreateSnapshotRequest
  kRestoreSnapshot,  // RestoreSnapshotRequest
  kDeleteSnapshot,   // DeleteSnapshotRequest
  kList,             // ListSessions and ListSnapshots
  kExport,           // ExportSessionRequest: exported, imported as a copy, compared
  kImportChunk,      // SessionChunk; the flag ends the import stream
  kCheckpoint,       // CheckpointAll
  kRestart,          // every session must come back with the same log and answers
  kHalfClose,        // the Control stream half-closes: WhenDurable
  kPresetStep,       // [session, client, start?, action, theta, omega]: a valid Control step
  kPresetIngest,     // [session, client, n, then 4 bytes per transition]
  kNumOps,
};

inline std::string Record(SessionOp op, absl::string_view payload, bool flag = false) {
  std::string r;
  r.push_back(static_cast<char>(static_cast<uint8_t>(op) | (flag ? 0x80 : 0)));
  r.push_back(static_cast<char>(payload.size() & 0xff));
  r.push_back(static_cast<char>((payload.size() >> 8) & 0xff));
  r.append(payload.data(), payload.size());
  return r;
}
inline std::string Record(SessionOp op, const google::protobuf::Message& request,
                          bool flag = false) {
  return Record(op, request.SerializeAsString(), flag);
}

inline std::string PresetName(int i) { return absl::StrCat("s", i % 4); }

// The preset options: theta in [-pi, pi) periodic, omega in [-8, 8], actions -3, 0, 3.
inline v1::SessionOptions PresetOptions(int algorithm, uint64_t capacity) {
  v1::SessionOptions o;
  v1::StateDimension* theta = o.add_state();
  theta->set_name("theta");
  theta->set_lower(-M_PI);
  theta->set_upper(M_PI);
  theta->set_periodic(true);
  v1::StateDimension* omega = o.add_state();
  omega->set_name("omega");
  omega->set_lower(-8);
  omega->set_upper(8);
  for (double u : {-3.0, 0.0, 3.0}) o.add_actions()->add_values(u);
  o.mutable_goal()->add_lower(-0.3);
  o.mutable_goal()->add_lower(-1);
  o.mutable_goal()->add_upper(0.3);
  o.mutable_goal()->add_upper(1);
  o.mutable_model()->set_capacity(capacity);
  v1::AgentOptions* agent = o.mutable_agent();
  agent->set_algorithm(static_cast<v1::Algorithm>(v1::ALGORITHM_NONE + algorithm % 6));
  agent->mutable_tile_coding()->add_tiles(3);
  agent->mutable_tile_coding()->add_tiles(3);
  agent->mutable_tile_coding()->set_tilings(2);
  agent->mutable_planning()->set_model_steps(3);
  agent->mutable_prioritized_sweeping()->set_queue_capacity(8);
  agent->set_seed(1);
  return o;
}

}  // namespace dynamem::fuzz

#endif  // DYNAMEM_TESTS_FUZZ_FUZZ_SESSIONS_H_
