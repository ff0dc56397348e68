// A stored transition (server/store/store.h) to and from its API message, dynamem.v1.Transition,
// and a session's client watermarks (by client key: "c:" + client_id for its Control steps,
// "i:" + client_id for its Ingest batches) to and from dynamem.v1.ClientWatermark. Copies only:
// sizes and values are the caller's to check (Session::Ingest, SessionManager::Import do). Pure
// functions.
#ifndef DYNAMEM_SERVER_SESSION_TRANSITION_PROTO_H_
#define DYNAMEM_SERVER_SESSION_TRANSITION_PROTO_H_

#include <algorithm>
#include <map>
#include <string>

#include "absl/strings/match.h"
#include "dynamem/v1/dynamem.pb.h"
#include "server/store/store.h"

namespace dynamem::server {

inline Transition FromProto(const v1::Transition& in) {
  Transition t;
  t.state.assign(in.state().begin(), in.state().end());
  t.action = in.action();
  t.reward = in.reward();
  t.next_state.assign(in.next_state().begin(), in.next_state().end());
  t.terminal = in.terminal();
  return t;
}

inline void ToProto(const Transition& t, v1::Transition* out) {
  out->mutable_state()->Assign(t.state.begin(), t.state.end());
  out->set_action(t.action);
  out->set_reward(t.reward);
  out->mutable_next_state()->Assign(t.next_state.begin(), t.next_state.end());
  out->set_terminal(t.terminal);
}

inline void ToProto(const ClientWatermarks& marks,
                    google::protobuf::RepeatedPtrField<v1::ClientWatermark>* out) {
  std::map<std::string, v1::ClientWatermark> by_client;
  for (const auto& [key, seq] : marks) {
    v1::ClientWatermark& mark = by_client[key.substr(2)];
    mark.set_client_id(key.substr(2));
    if (absl::StartsWith(key, "c:")) mark.set_control_step(static_cast<uint64_t>(seq));
    if (absl::StartsWith(key, "i:")) mark.set_ingest_sequence(static_cast<uint64_t>(seq));
  }
  for (auto& [client, mark] : by_client) *out->Add() = std::move(mark);
}

inline ClientWatermarks FromProto(
    const google::protobuf::RepeatedPtrField<v1::ClientWatermark>& in) {
  ClientWatermarks marks;
  for (const v1::ClientWatermark& mark : in) {
    if (mark.control_step() > 0) {
      marks.emplace_back("c:" + mark.client_id(), static_cast<int64_t>(mark.control_step()));
    }
    if (mark.ingest_sequence() > 0) {
      marks.emplace_back("i:" + mark.client_id(), static_cast<int64_t>(mark.ingest_sequence()));
    }
  }
  return marks;
}

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SESSION_TRANSITION_PROTO_H_
