// Every message dynamem_wire converts besides the options (convert_test has those), both ways:
// a domain value and the message written out by hand for it, with no field at its default, and
// FromProto(message) equals the value, ToProto(value) equals the message, and so do
// domain -> v1 -> domain and v1 -> domain -> v1.
#include <algorithm>
#include <string>
#include <vector>

#include "core/rl/transition.h"
#include "dynamem/v1/dynamem.pb.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "proto/convert/admin.h"
#include "proto/convert/predictions.h"
#include "proto/convert/session_calls.h"
#include "proto/convert/transitions.h"

namespace dynamem {
namespace {

using google::protobuf::Message;
using google::protobuf::util::MessageDifferencer;

// Every field of `m` is set to a value other than its default (of a oneof, the one given),
// except those named in `unset`; recursively into sub-messages but for the options, whose every
// field convert_test covers.
void ExpectEveryFieldSet(const Message& m, const std::vector<std::string>& unset = {}) {
  const google::protobuf::Descriptor* d = m.GetDescriptor();
  const google::protobuf::Reflection* r = m.GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const google::protobuf::FieldDescriptor* f = d->field(i);
    if (std::find(unset.begin(), unset.end(), f->name()) != unset.end()) continue;
    if (f->containing_oneof() != nullptr && r->HasOneof(m, f->containing_oneof()) &&
        !r->HasField(m, f)) {
      continue;  // another member of the oneof is the one set
    }
    if (f->is_repeated()) {
      EXPECT_GT(r->FieldSize(m, f), 0) << d->full_name() << "." << f->name() << " is empty";
      if (f->cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_MESSAGE) {
        for (int j = 0; j < r->FieldSize(m, f); ++j) {
          ExpectEveryFieldSet(r->GetRepeatedMessage(m, f, j));
        }
      }
      continue;
    }
    EXPECT_TRUE(r->HasField(m, f)) << d->full_name() << "." << f->name() << " is at its default";
    if (f->cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_MESSAGE && r->HasField(m, f) &&
        f->message_type() != v1::SessionOptions::descriptor()) {
      ExpectEveryFieldSet(r->GetMessage(m, f));
    }
  }
}

void ExpectSameMessage(const Message& a, const Message& b) {
  EXPECT_TRUE(MessageDifferencer::Equals(a, b)) << a.GetDescriptor()->full_name() << ":\n"
                                                << a.DebugString() << "is not\n"
                                                << b.DebugString();
}

// `value` and `message` say the same thing: both conversions and both round trips agree.
template <typename Message, typename Value>
void ExpectBothWays(const Value& value, const Message& message,
                    const std::vector<std::string>& unset = {}) {
  ExpectEveryFieldSet(message, unset);
  EXPECT_TRUE(FromProto(message) == value);
  Message out;
  ToProto(value, &out);
  ExpectSameMessage(out, message);
  EXPECT_TRUE(FromProto(out) == value);
  Message again;
  ToProto(FromProto(message), &again);
  ExpectSameMessage(again, message);
}

// As ExpectBothWays, for a ToProto that can fail (one that parses serialized options).
template <typename Message, typename Value>
void ExpectBothWaysChecked(const Value& value, const Message& message,
                           const std::vector<std::string>& unset = {}) {
  ExpectEveryFieldSet(message, unset);
  EXPECT_TRUE(FromProto(message) == value);
  Message out;
  ASSERT_TRUE(ToProto(value, &out).ok());
  ExpectSameMessage(out, message);
  EXPECT_TRUE(FromProto(out) == value);
  Message again;
  ASSERT_TRUE(ToProto(FromProto(message), &again).ok());
  ExpectSameMessage(again, message);
}

// Options with a few fields set, and their serialized form as the daemon keeps it.
v1::SessionOptions SomeOptions() {
  v1::SessionOptions options;
  v1::StateDimension* theta = options.add_state();
  theta->set_name("theta");
  theta->set_lower(-3.14);
  theta->set_upper(3.14);
  theta->set_periodic(true);
  options.add_actions()->add_values(-3);
  options.add_actions()->add_values(3);
  options.mutable_model()->set_k(7);
  options.mutable_agent()->set_seed(42);
  return options;
}

TEST(RoundTripTest, Transition) {
  Transition t{{0.5, -1.25}, 2, -0.75, {0.625, -1.0}, true, Ending::kFailure};
  v1::Transition m;
  m.add_state(0.5);
  m.add_state(-1.25);
  m.set_action(2);
  m.set_reward(-0.75);
  m.add_next_state(0.625);
  m.add_next_state(-1.0);
  m.set_terminal(true);
  m.set_ending(v1::ENDING_FAILURE);
  ExpectBothWays(t, m);
  t.ending = Ending::kGoal;
  m.set_ending(v1::ENDING_GOAL);
  ExpectBothWays(t, m);
  // An ending this build does not know reads as not said.
  m.set_ending(static_cast<v1::Ending>(7));
  EXPECT_EQ(FromProto(m).ending, Ending::kUnsaid);
  m.set_ending(v1::ENDING_GOAL);

  google::protobuf::RepeatedPtrField<v1::Transition> batch;
  *batch.Add() = m;
  *batch.Add() = m;
  EXPECT_TRUE(FromProto(batch) == std::vector<Transition>({t, t}));
}

TEST(RoundTripTest, ControlStepAndItsAnswer) {
  const server::ControlStep step{9,    {0.25, 0.5},    true, true,         true,
                                 -2.5, {0.125, 0.375}, 1,    Ending::kGoal};
  v1::ControlRequest request;
  request.set_step(9);
  request.add_state(0.25);
  request.add_state(0.5);
  request.set_episode_start(true);
  request.set_terminal(true);
  request.set_truncated(true);
  request.set_reward(-2.5);
  request.add_previous_state(0.125);
  request.add_previous_state(0.375);
  request.set_previous_action(1);
  request.set_ending(v1::ENDING_GOAL);
  // The stream's fields are the service's, not the step's.
  ExpectBothWays(step, request, {"session", "client_id", "take_over"});

  const server::ControlAnswer answer{9, 2, 31, 4, 8};
  v1::ControlResponse response;
  response.set_step(9);
  response.set_action(2);
  response.set_model_updates(31);
  response.set_model_discarded(4);
  response.set_durable_step(8);
  ExpectBothWays(answer, response);
}

TEST(RoundTripTest, ActAnswerAndPredictQuery) {
  const server::ActAnswer act{1, {-3.5, 0.25, 7.0}};
  v1::ActResponse response;
  response.set_action(1);
  response.add_q_values(-3.5);
  response.add_q_values(0.25);
  response.add_q_values(7.0);
  ExpectBothWays(act, response);

  const server::PredictQuery query{{0.75, -0.5}, 2};
  v1::PredictQuery q;
  q.add_state(0.75);
  q.add_state(-0.5);
  q.set_action(2);
  ExpectBothWays(query, q);
  v1::PredictRequest request;
  *request.add_queries() = q;
  EXPECT_TRUE(FromProto(request.queries()) == std::vector<server::PredictQuery>({query}));
}

TEST(RoundTripTest, Stats) {
  const server::SessionStats stats{1,    2,    3,     4,  5,  6,    7,   8,      9,
                                   10.5, 11.5, 0.125, 13, 14, -2.5, 3.5, 1 << 20};
  v1::Stats m;
  m.set_memory_samples(1);
  m.set_repeats(2);
  m.set_logged_transitions(3);
  m.set_steps(4);
  m.set_episodes(5);
  m.set_ingested(6);
  m.set_real_updates(7);
  m.set_model_updates(8);
  m.set_discarded(9);
  m.set_mean_step_us(10.5);
  m.set_max_step_us(11.5);
  m.set_epsilon(0.125);
  m.set_last_checkpoint_unix_micros(13);
  m.set_refused_updates(14);
  m.set_q_min(-2.5);
  m.set_q_max(3.5);
  m.set_diverged(true);  // from refused_updates
  m.set_estimated_bytes(1 << 20);
  // The daemon's figures, which the service adds from the manager, not a session's.
  ExpectBothWays(stats, m, {"daemon_estimated_bytes", "memory_budget_bytes"});
}

TEST(RoundTripTest, SessionRefByNameAndById) {
  v1::SessionRef by_name;
  by_name.set_name("arm");
  ExpectBothWays(server::SessionRef::Named("arm"), by_name);
  v1::SessionRef by_id;
  by_id.set_id(uint64_t{1} << 62);
  ExpectBothWays(server::SessionRef::WithId(uint64_t{1} << 62), by_id);
  // Neither: the manager refuses it, so it must stay neither.
  v1::SessionRef none;
  v1::SessionRef out;
  ToProto(FromProto(none), &out);
  EXPECT_EQ(out.ref_case(), v1::SessionRef::REF_NOT_SET);
}

TEST(RoundTripTest, SessionAndItsCreation) {
  const std::string options = SomeOptions().SerializeAsString();
  v1::Session m;
  m.set_id(77);
  m.set_name("arm");
  *m.mutable_options() = SomeOptions();
  m.set_created_unix_micros(1234567);
  // A served session has no quarantine; a quarantined one only its id, name and finding.
  ExpectBothWaysChecked(server::SessionInfo{77, "arm", options, 1234567}, m, {"quarantine"});
  v1::Session quarantined;
  ToProto(server::QuarantinedSession{78, "hurt", absl::DataLossError("row 3")}, &quarantined);
  EXPECT_EQ(quarantined.id(), 78u);
  EXPECT_EQ(quarantined.name(), "hurt");
  EXPECT_EQ(quarantined.quarantine().finding(), "row 3");
  ExpectEveryFieldSet(quarantined, {"options", "created_unix_micros"});

  v1::CreateSessionRequest create;
  create.set_name("arm");
  *create.mutable_options() = SomeOptions();
  create.set_request_id("r-1");
  const server::NewSession made = FromProto(create);
  EXPECT_EQ(made.name, "arm");
  EXPECT_EQ(made.options, options);
  EXPECT_EQ(made.request_id, "r-1");
  v1::CreateSessionRequest back;
  ASSERT_TRUE(ToProto(made, &back).ok());
  ExpectSameMessage(back, create);
  ExpectEveryFieldSet(create);
}

TEST(RoundTripTest, OptionsThatDoNotParseAreDataLoss) {
  v1::Session out;
  EXPECT_TRUE(absl::IsDataLoss(ToProto(server::SessionInfo{1, "arm", "\xff\xff", 0}, &out)));
}

TEST(RoundTripTest, Snapshots) {
  v1::Snapshot m;
  m.set_id(3);
  m.set_name("before");
  m.set_session_name("arm");
  m.set_logged_transitions(500);
  m.set_created_unix_micros(987654);
  ExpectBothWays(server::SnapshotInfo{3, "before", "arm", 500, 987654}, m);

  v1::CreateSnapshotRequest create;
  create.mutable_session()->set_name("arm");
  create.set_name("before");
  create.set_request_id("r-2");
  const server::NewSnapshot snapshot = FromProto(create);
  EXPECT_TRUE(snapshot.session == server::SessionRef::Named("arm"));
  EXPECT_EQ(snapshot.name, "before");
  EXPECT_EQ(snapshot.request_id, "r-2");
  v1::CreateSnapshotRequest back;
  ToProto(snapshot, &back);
  ExpectSameMessage(back, create);
  ExpectEveryFieldSet(create);
}

TEST(RoundTripTest, RestoreIntoANewSessionAndOverAnExistingOne) {
  v1::RestoreSnapshotRequest into_new;
  into_new.set_snapshot("before");
  into_new.set_new_session("arm-2");
  into_new.set_request_id("r-3");
  ExpectEveryFieldSet(into_new);
  server::SnapshotRestore restore = FromProto(into_new);
  EXPECT_EQ(restore.snapshot, "before");
  EXPECT_EQ(restore.target, server::SnapshotRestore::Target::kNewSession);
  EXPECT_EQ(restore.new_session, "arm-2");
  EXPECT_EQ(restore.request_id, "r-3");
  v1::RestoreSnapshotRequest back;
  ToProto(restore, &back);
  ExpectSameMessage(back, into_new);

  v1::RestoreSnapshotRequest over;
  over.set_snapshot("before");
  over.mutable_replace()->set_id(12);
  over.set_request_id("r-4");
  ExpectEveryFieldSet(over);
  restore = FromProto(over);
  EXPECT_EQ(restore.target, server::SnapshotRestore::Target::kReplace);
  EXPECT_TRUE(restore.replace == server::SessionRef::WithId(12));
  back.Clear();
  ToProto(restore, &back);
  ExpectSameMessage(back, over);
}

TEST(RoundTripTest, ExportHeaderWithItsClients) {
  server::SessionHeader header;
  header.format_version = 1;
  header.name = "arm";
  header.options = SomeOptions().SerializeAsString();
  header.agent_state = std::string("\x00\x01weights", 9);
  header.logged_transitions = 4096;
  header.clients = {{"robot", 17, 3}, {"logger", 2, 40}};
  header.request_id = "r-5";
  header.compacted_repeats = 12;
  header.compacted_reward_min = -7.5;
  header.compacted_reward_max = 0.25;
  header.repeated_transitions = {3, 90};
  v1::SessionHeader m;
  m.set_format_version(1);
  m.set_name("arm");
  *m.mutable_options() = SomeOptions();
  m.set_agent_state(std::string("\x00\x01weights", 9));
  m.set_logged_transitions(4096);
  v1::ClientWatermark* robot = m.add_clients();
  robot->set_client_id("robot");
  robot->set_control_step(17);
  robot->set_ingest_sequence(3);
  v1::ClientWatermark* logger = m.add_clients();
  logger->set_client_id("logger");
  logger->set_control_step(2);
  logger->set_ingest_sequence(40);
  m.set_request_id("r-5");
  m.set_compacted_repeats(12);
  m.set_compacted_reward_min(-7.5);
  m.set_compacted_reward_max(0.25);
  m.add_repeated_transitions(3);
  m.add_repeated_transitions(90);
  // An agent state and clients in chunks are the export stream's
  // (server/service/session_stream.h).
  ExpectBothWaysChecked(header, m, {"agent_state_size", "client_count"});
}

bool SamePrediction(const Prediction& a, const Prediction& b) {
  return a.verdict == b.verdict && a.reason == b.reason && a.failed_output == b.failed_output &&
         a.mean == b.mean && a.interval == b.interval && a.k == b.k && a.dof == b.dof &&
         a.outliers.size() == b.outliers.size() && a.neighbors == b.neighbors;
}

TEST(RoundTripTest, ForwardPrediction) {
  const std::vector<std::string> names = {"theta", ""};
  Prediction p;
  p.verdict = Verdict::kAccepted;
  p.reason = "within its limits";
  p.failed_output = 1;
  p.mean = {0.5, -0.25, -1.5};
  p.interval = {0.125, 0.0625, 0.25};
  p.k = 9;
  p.dof = 6;
  p.outliers = {0, 0};  // the API carries their number, not their ids
  v1::Prediction m;
  m.set_verdict(v1::VERDICT_ACCEPTED);
  m.set_accepted(true);
  m.set_reason("within its limits");
  m.set_failed_output("state[1]");
  m.add_next_state(0.5);
  m.add_next_state(-0.25);
  m.add_next_state_interval(0.125);
  m.add_next_state_interval(0.0625);
  m.set_reward(-1.5);
  m.set_reward_interval(0.25);
  m.set_k(9);
  m.set_dof(6);
  m.set_outliers(2);
  // Core's Prediction has no planning reward nor termination: the full answer below carries them.
  ExpectEveryFieldSet(m, {"planning_reward", "termination_probability", "termination_interval",
                          "goal_share", "failure_share"});
  EXPECT_TRUE(SamePrediction(FromProto(m, /*is_forward=*/true, names), p));
  v1::Prediction out;
  ToProto(p, /*is_forward=*/true, names, &out);
  ExpectSameMessage(out, m);
  v1::Prediction again;
  ToProto(FromProto(m, /*is_forward=*/true, names), /*is_forward=*/true, names, &again);
  ExpectSameMessage(again, m);

  // The learned model's full answer: the reward as planning uses it, the termination probability
  // with its interval, the goal and failure shares.
  const ForwardAnswer full{p, -1.25, 0.375, 0.5, 0.125, 0.25};
  v1::Prediction full_m = m;
  full_m.set_planning_reward(-1.25);
  full_m.set_termination_probability(0.375);
  full_m.set_termination_interval(0.5);
  full_m.set_goal_share(0.125);
  full_m.set_failure_share(0.25);
  ExpectEveryFieldSet(full_m);
  v1::Prediction full_out;
  ToProto(full, names, &full_out);
  ExpectSameMessage(full_out, full_m);
  const ForwardAnswer back = ForwardAnswerFromProto(full_m, names);
  EXPECT_TRUE(SamePrediction(back.prediction, p));
  EXPECT_EQ(back.reward, -1.25);
  EXPECT_EQ(back.termination_probability, 0.375);
  EXPECT_EQ(back.termination_interval, 0.5);
  EXPECT_EQ(back.goal_share, 0.125);
  EXPECT_EQ(back.failure_share, 0.25);

  // A named dimension, the reward and the termination come back to their places.
  p.verdict = Verdict::kIntervalTooWide;
  p.failed_output = TerminationOutput(2);
  ToProto(p, /*is_forward=*/true, names, &out);
  EXPECT_EQ(out.failed_output(), "termination");
  for (int output : {0, 2, 3}) {
    p.failed_output = output;
    ToProto(p, /*is_forward=*/true, names, &out);
    EXPECT_TRUE(SamePrediction(FromProto(out, /*is_forward=*/true, names), p)) << output;
  }
}

TEST(RoundTripTest, LeadIn) {
  const std::vector<std::string> names = {"theta", "omega"};
  Prediction p;
  p.verdict = Verdict::kIntervalTooWide;
  p.reason = "wide";
  p.failed_output = 1;
  p.mean = {0.5, -0.25};
  p.interval = {0.125, 9.0};
  p.k = 5;
  v1::LeadIn m;
  m.set_action(2);
  m.set_verdict(v1::VERDICT_INTERVAL_TOO_WIDE);
  m.set_reason("wide");
  m.set_failed_output("omega");
  m.add_state(0.5);
  m.add_state(-0.25);
  m.add_state_interval(0.125);
  m.add_state_interval(9.0);
  m.set_k(5);
  // false: the verdict is not an acceptance; the rest is the full answer's, below.
  ExpectEveryFieldSet(
      m, {"accepted", "reward_answered", "reward", "reward_interval", "termination_probability",
          "termination_interval", "goal_share", "failure_share"});
  int action = -1;
  EXPECT_TRUE(SamePrediction(FromProto(m, names, &action), p));
  EXPECT_EQ(action, 2);
  v1::LeadIn out;
  ToProto(p, 2, names, &out);
  ExpectSameMessage(out, m);
  v1::LeadIn again;
  ToProto(FromProto(m, names, &action), action, names, &again);
  ExpectSameMessage(again, m);

  // The full answer: the lead-in transition's reward and termination probability.
  const LeadInAnswer full{2, p, true, -0.5, 0.25, 0.125, 0.75, 0.0625, 0.03125};
  v1::LeadIn full_m = m;
  full_m.set_reward_answered(true);
  full_m.set_reward(-0.5);
  full_m.set_reward_interval(0.25);
  full_m.set_termination_probability(0.125);
  full_m.set_termination_interval(0.75);
  full_m.set_goal_share(0.0625);
  full_m.set_failure_share(0.03125);
  ExpectEveryFieldSet(full_m, {"accepted"});
  v1::LeadIn full_out;
  ToProto(full, names, &full_out);
  ExpectSameMessage(full_out, full_m);
  const LeadInAnswer back = LeadInAnswerFromProto(full_m, names);
  EXPECT_EQ(back.action, 2);
  EXPECT_TRUE(SamePrediction(back.state, p));
  EXPECT_TRUE(back.reward_answered);
  EXPECT_EQ(back.reward, -0.5);
  EXPECT_EQ(back.reward_interval, 0.25);
  EXPECT_EQ(back.termination_probability, 0.125);
  EXPECT_EQ(back.termination_interval, 0.75);
  EXPECT_EQ(back.goal_share, 0.0625);
  EXPECT_EQ(back.failure_share, 0.03125);
}

}  // namespace
}  // namespace dynamem
