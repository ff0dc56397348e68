// A session model's answers to and from the API's messages: core's Prediction (a forward answer
// or a lead-in state) as dynamem.v1.Prediction and dynamem.v1.LeadIn, and the learned model's
// full answers (ForwardAnswer, LeadInAnswer: the reward as planning uses it, the termination
// probability) as the same messages. The API carries the number of outliers, not their ids nor
// the neighbours': FromProto leaves `neighbors` empty and gives `outliers` that many entries of
// id 0. Pure functions, thread-safe.
#ifndef DYNAMEM_PROTO_CONVERT_PREDICTIONS_H_
#define DYNAMEM_PROTO_CONVERT_PREDICTIONS_H_

#include <string>

#include "absl/types/span.h"
#include "core/model/llr_model.h"
#include "core/rl/learned_model.h"
#include "dynamem/v1/dynamem.pb.h"

namespace dynamem {

// `p` answers a forward query (its outputs: the next state, then the reward) or, with
// `is_forward` false, a lead-in (the state only). `state_names` names the state dimensions
// ("" for none): an interval over its limit is reported by name, else as "state[i]", and the
// reward's as "reward".
void ToProto(const Prediction& p, bool is_forward, absl::Span<const std::string> state_names,
             v1::Prediction* out);
// The lead-in state `state` of the session's action `action`.
void ToProto(const Prediction& state, int action, absl::Span<const std::string> state_names,
             v1::LeadIn* out);

// `answer.prediction` as above (is_forward), with planning_reward and termination_probability
// (both 0 for VERDICT_NO_ANSWER).
void ToProto(const ForwardAnswer& answer, absl::Span<const std::string> state_names,
             v1::Prediction* out);
// `answer.state` as above, with the lead-in transition's reward and termination probability.
void ToProto(const LeadInAnswer& answer, absl::Span<const std::string> state_names,
             v1::LeadIn* out);

v1::Verdict ToProto(Verdict verdict);

// The inverses: `state_names` as for ToProto (a failed_output that names no output is -1).
Prediction FromProto(const v1::Prediction& in, bool is_forward,
                     absl::Span<const std::string> state_names);
// The lead-in state, and its action in `*action`.
Prediction FromProto(const v1::LeadIn& in, absl::Span<const std::string> state_names, int* action);
Verdict FromProto(v1::Verdict verdict);
// The learned model's full answers back: a forward answer, and a lead-in with its action.
ForwardAnswer ForwardAnswerFromProto(const v1::Prediction& in,
                                     absl::Span<const std::string> state_names);
LeadInAnswer LeadInAnswerFromProto(const v1::LeadIn& in, absl::Span<const std::string> state_names);

}  // namespace dynamem

#endif  // DYNAMEM_PROTO_CONVERT_PREDICTIONS_H_
