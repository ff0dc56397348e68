// A stored transition (server/store/store.h) to and from its API message, dynamem.v1.Transition.
// Copies only: sizes and values are the caller's to check (Session::Ingest does). Pure functions.
#ifndef DYNAMEM_SERVER_SESSION_TRANSITION_PROTO_H_
#define DYNAMEM_SERVER_SESSION_TRANSITION_PROTO_H_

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

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SESSION_TRANSITION_PROTO_H_
