#include "proto/convert/predictions.h"

#include <algorithm>
#include <cstdint>

#include "absl/strings/str_cat.h"

namespace dynamem {

v1::Verdict ToProto(Verdict verdict) {
  switch (verdict) {
    case Verdict::kAccepted:
      return v1::VERDICT_ACCEPTED;
    case Verdict::kIntervalTooWide:
      return v1::VERDICT_INTERVAL_TOO_WIDE;
    case Verdict::kNoAnswer:
      return v1::VERDICT_NO_ANSWER;
  }
  return v1::VERDICT_UNSPECIFIED;
}

void ToProto(const Prediction& p, bool is_forward, absl::Span<const std::string> state_names,
             v1::Prediction* out) {
  const int state_dim = static_cast<int>(state_names.size());
  out->set_verdict(ToProto(p.verdict));
  out->set_accepted(p.accepted());
  out->set_reason(p.reason);
  if (p.failed_output >= 0) {
    out->set_failed_output(p.failed_output < state_dim    ? state_names[p.failed_output]
                           : p.failed_output == state_dim ? "reward"
                                                          : "termination");
    if (out->failed_output().empty()) {
      out->set_failed_output(absl::StrCat("state[", p.failed_output, "]"));
    }
  }
  if (!p.mean.empty()) {
    out->mutable_next_state()->Assign(p.mean.begin(), p.mean.begin() + state_dim);
    out->mutable_next_state_interval()->Assign(p.interval.begin(), p.interval.begin() + state_dim);
    if (is_forward) {
      out->set_reward(p.mean[state_dim]);
      out->set_reward_interval(p.interval[state_dim]);
    }
  }
  out->set_k(static_cast<uint32_t>(p.k));
  out->set_dof(static_cast<uint32_t>(std::max(p.dof, 0)));
  out->set_outliers(static_cast<uint32_t>(p.outliers.size()));
}

void ToProto(const Prediction& state, int action, absl::Span<const std::string> state_names,
             v1::LeadIn* out) {
  v1::Prediction p;
  ToProto(state, /*is_forward=*/false, state_names, &p);
  out->set_action(static_cast<int32_t>(action));
  out->set_verdict(p.verdict());
  out->set_accepted(p.accepted());
  out->set_reason(p.reason());
  out->set_failed_output(p.failed_output());
  *out->mutable_state() = p.next_state();
  *out->mutable_state_interval() = p.next_state_interval();
  out->set_k(p.k());
}

void ToProto(const ForwardAnswer& answer, absl::Span<const std::string> state_names,
             v1::Prediction* out) {
  ToProto(answer.prediction, /*is_forward=*/true, state_names, out);
  if (answer.prediction.verdict == Verdict::kNoAnswer) return;
  out->set_planning_reward(answer.reward);
  out->set_termination_probability(answer.termination_probability);
  out->set_termination_interval(answer.termination_interval);
  out->set_goal_share(answer.goal_share);
  out->set_failure_share(answer.failure_share);
}

void ToProto(const LeadInAnswer& answer, absl::Span<const std::string> state_names,
             v1::LeadIn* out) {
  ToProto(answer.state, answer.action, state_names, out);
  out->set_reward_answered(answer.reward_answered);
  if (answer.reward_answered) {
    out->set_reward(answer.reward);
    out->set_reward_interval(answer.reward_interval);
  }
  out->set_termination_probability(answer.termination_probability);
  out->set_termination_interval(answer.termination_interval);
  out->set_goal_share(answer.goal_share);
  out->set_failure_share(answer.failure_share);
}

Verdict FromProto(v1::Verdict verdict) {
  switch (verdict) {
    case v1::VERDICT_ACCEPTED:
      return Verdict::kAccepted;
    case v1::VERDICT_INTERVAL_TOO_WIDE:
      return Verdict::kIntervalTooWide;
    default:
      return Verdict::kNoAnswer;
  }
}

namespace {

// The output that ToProto names `name`: a state dimension, the reward after them, or the
// termination probability; -1: none.
int OutputNamed(absl::string_view name, absl::Span<const std::string> state_names) {
  if (name.empty()) return -1;
  const int state_dim = static_cast<int>(state_names.size());
  if (name == "reward") return state_dim;
  if (name == "termination") return TerminationOutput(state_dim);
  for (int i = 0; i < state_dim; ++i) {
    if (name == state_names[i] || name == absl::StrCat("state[", i, "]")) return i;
  }
  return -1;
}

}  // namespace

Prediction FromProto(const v1::Prediction& in, bool is_forward,
                     absl::Span<const std::string> state_names) {
  Prediction p;
  p.verdict = FromProto(in.verdict());
  p.reason = in.reason();
  p.failed_output = OutputNamed(in.failed_output(), state_names);
  if (!in.next_state().empty()) {
    p.mean.assign(in.next_state().begin(), in.next_state().end());
    p.interval.assign(in.next_state_interval().begin(), in.next_state_interval().end());
    if (is_forward) {
      p.mean.push_back(in.reward());
      p.interval.push_back(in.reward_interval());
    }
  }
  p.k = static_cast<int>(in.k());
  p.dof = static_cast<int>(in.dof());
  p.outliers.assign(in.outliers(), SampleId{0});
  return p;
}

Prediction FromProto(const v1::LeadIn& in, absl::Span<const std::string> state_names, int* action) {
  v1::Prediction p;
  p.set_verdict(in.verdict());
  p.set_accepted(in.accepted());
  p.set_reason(in.reason());
  p.set_failed_output(in.failed_output());
  *p.mutable_next_state() = in.state();
  *p.mutable_next_state_interval() = in.state_interval();
  p.set_k(in.k());
  *action = in.action();
  return FromProto(p, /*is_forward=*/false, state_names);
}

ForwardAnswer ForwardAnswerFromProto(const v1::Prediction& in,
                                     absl::Span<const std::string> state_names) {
  ForwardAnswer answer;
  answer.prediction = FromProto(in, /*is_forward=*/true, state_names);
  answer.reward = in.planning_reward();
  answer.termination_probability = in.termination_probability();
  answer.termination_interval = in.termination_interval();
  answer.goal_share = in.goal_share();
  answer.failure_share = in.failure_share();
  return answer;
}

LeadInAnswer LeadInAnswerFromProto(const v1::LeadIn& in,
                                   absl::Span<const std::string> state_names) {
  LeadInAnswer answer;
  answer.state = FromProto(in, state_names, &answer.action);
  answer.reward_answered = in.reward_answered();
  answer.reward = in.reward();
  answer.reward_interval = in.reward_interval();
  answer.termination_probability = in.termination_probability();
  answer.termination_interval = in.termination_interval();
  answer.goal_share = in.goal_share();
  answer.failure_share = in.failure_share();
  return answer;
}

}  // namespace dynamem
