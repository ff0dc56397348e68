#include "proto/convert/transitions.h"

namespace dynamem {

Ending FromProto(v1::Ending in) {
  switch (in) {
    case v1::ENDING_GOAL:
      return Ending::kGoal;
    case v1::ENDING_FAILURE:
      return Ending::kFailure;
    default:  // ENDING_UNSPECIFIED and values this server does not know
      return Ending::kUnsaid;
  }
}

v1::Ending ToProto(Ending ending) {
  switch (ending) {
    case Ending::kGoal:
      return v1::ENDING_GOAL;
    case Ending::kFailure:
      return v1::ENDING_FAILURE;
    case Ending::kUnsaid:
      break;
  }
  return v1::ENDING_UNSPECIFIED;
}

Transition FromProto(const v1::Transition& in) {
  Transition t;
  t.state.assign(in.state().begin(), in.state().end());
  t.action = in.action();
  t.reward = in.reward();
  t.next_state.assign(in.next_state().begin(), in.next_state().end());
  t.terminal = in.terminal();
  t.ending = FromProto(in.ending());
  return t;
}

void ToProto(const Transition& t, v1::Transition* out) {
  out->mutable_state()->Assign(t.state.begin(), t.state.end());
  out->set_action(t.action);
  out->set_reward(t.reward);
  out->mutable_next_state()->Assign(t.next_state.begin(), t.next_state.end());
  out->set_terminal(t.terminal);
  out->set_ending(ToProto(t.ending));
}

std::vector<Transition> FromProto(const google::protobuf::RepeatedPtrField<v1::Transition>& in) {
  std::vector<Transition> rows;
  rows.reserve(in.size());
  for (const v1::Transition& t : in) rows.push_back(FromProto(t));
  return rows;
}

}  // namespace dynamem
