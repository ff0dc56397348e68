// A session's options both ways: the API's dynamem.v1.SessionOptions and core's SessionConfig
// (the task's state space, actions and goal, the LLR model's options, the agent's
// configuration). FromProto is the one place where the proto's documented defaults become
// core's, and where every option is checked: errors are INVALID_ARGUMENT with the field's path
// in the proto ("options.state[1] needs finite lower < upper ..."). ToProto is its inverse for
// a config it produced or one that core's defaults describe. Pure functions, thread-safe.
#ifndef DYNAMEM_PROTO_CONVERT_OPTIONS_H_
#define DYNAMEM_PROTO_CONVERT_OPTIONS_H_

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/rl/remote_task.h"
#include "dynamem/v1/dynamem.pb.h"
#include "proto/convert/stored_options.h"  // CheckName

namespace dynamem {

// Checks `options` (the message names the field under "options.") and applies the defaults
// derived from the session (core/rl/session_defaults.h): k = DefaultK, unset tiles sized by
// DefaultTileCoding, alpha kModelBasedAlpha for dyna, ps and ladyna, termination learned, a
// learned reward clamped, Dyna planning from visited states perturbed by
// kDefaultPlanningPerturbation; an empty interval limit is none. agent->limit is kNone and
// agent->model equals model, the limit being model.interval_limit; model.known_reward is set
// exactly when options.reward is; the seed s gives q.seed = s and td.seed = s + 2.
absl::StatusOr<SessionConfig> FromProto(const v1::SessionOptions& options);

// The options that FromProto turns into `config`: every value written out (ModelOptions'
// outlier_threshold only when reject_outliers, PlanningBudget's time_us only when finite), so
// that a stored session keeps the values chosen for it. INVALID_ARGUMENT for what the API
// cannot express: model.known_reward without a declared task.reward (or the reverse),
// dyna-exact (the server has no simulator), a negative planning budget, td.seed other than
// q.seed + 2.
absl::StatusOr<v1::SessionOptions> ToProto(const SessionConfig& config);

}  // namespace dynamem

#endif  // DYNAMEM_PROTO_CONVERT_OPTIONS_H_
