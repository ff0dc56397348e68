// The conversions of dynamem_wire: core's SessionConfig -> v1 -> core gives the same config, a
// v1 message with every field set -> core -> v1 gives the same message, and core's Prediction
// becomes the API's Prediction and LeadIn field by field.
#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "core/rl/agent_factory.h"
#include "core/rl/remote_task.h"
#include "core/sim/pendulum.h"
#include "dynamem/v1/dynamem.pb.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "proto/convert/options.h"
#include "proto/convert/predictions.h"

namespace dynamem {
namespace {

void ExpectSameTask(const RemoteTaskOptions& a, const RemoteTaskOptions& b) {
  EXPECT_EQ(a.space.lower, b.space.lower);
  EXPECT_EQ(a.space.upper, b.space.upper);
  EXPECT_EQ(a.space.periodic, b.space.periodic);
  EXPECT_EQ(a.names, b.names);
  EXPECT_EQ(a.actions, b.actions);
  EXPECT_EQ(a.goal_lower, b.goal_lower);
  EXPECT_EQ(a.goal_upper, b.goal_upper);
}

void ExpectSameModel(const LearnedModelOptions& a, const LearnedModelOptions& b) {
  EXPECT_EQ(a.k, b.k);
  EXPECT_EQ(a.norm, b.norm);
  EXPECT_EQ(a.state_scales, b.state_scales);
  EXPECT_EQ(a.action_scales, b.action_scales);
  EXPECT_EQ(a.confidence, b.confidence);
  EXPECT_EQ(a.interval_limit, b.interval_limit);
  EXPECT_EQ(a.reward_interval_limit, b.reward_interval_limit);
  EXPECT_EQ(a.known_reward, b.known_reward);
  EXPECT_EQ(a.reject_outliers, b.reject_outliers);
  EXPECT_EQ(a.outlier_threshold, b.outlier_threshold);
  EXPECT_EQ(a.capacity, b.capacity);
}

void ExpectSameAgent(const AgentConfig& a, const AgentConfig& b) {
  EXPECT_EQ(a.kind, b.kind);
  EXPECT_EQ(a.limit, b.limit);
  EXPECT_EQ(a.td.rule, b.td.rule);
  EXPECT_EQ(a.td.alpha, b.td.alpha);
  EXPECT_EQ(a.td.gamma, b.td.gamma);
  EXPECT_EQ(a.td.epsilon.initial, b.td.epsilon.initial);
  EXPECT_EQ(a.td.epsilon.decay, b.td.epsilon.decay);
  EXPECT_EQ(a.td.epsilon.minimum, b.td.epsilon.minimum);
  EXPECT_EQ(a.td.planning.max_transitions, b.td.planning.max_transitions);
  EXPECT_EQ(a.td.planning.max_seconds, b.td.planning.max_seconds);
  EXPECT_EQ(a.td.seed, b.td.seed);
  EXPECT_EQ(a.q.tiles, b.q.tiles);
  EXPECT_EQ(a.q.num_tilings, b.q.num_tilings);
  EXPECT_EQ(a.q.displacement, b.q.displacement);
  EXPECT_EQ(a.q.hash_size, b.q.hash_size);
  EXPECT_EQ(a.q.init_low, b.q.init_low);
  EXPECT_EQ(a.q.init_high, b.q.init_high);
  EXPECT_EQ(a.q.seed, b.q.seed);
  EXPECT_EQ(a.ps.queue_capacity, b.ps.queue_capacity);
  EXPECT_EQ(a.ps.min_priority, b.ps.min_priority);
  ExpectSameModel(a.model, b.model);
}

void ExpectRoundTrip(const SessionConfig& config) {
  absl::StatusOr<v1::SessionOptions> options = ToProto(config);
  ASSERT_TRUE(options.ok()) << options.status();
  absl::StatusOr<SessionConfig> back = FromProto(*options);
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectSameTask(config.task, back->task);
  ExpectSameModel(config.model, back->model);
  ASSERT_EQ(config.agent.has_value(), back->agent.has_value());
  if (config.agent.has_value()) ExpectSameAgent(*config.agent, *back->agent);
}

SessionConfig PendulumConfig(AgentKind kind) {
  const PendulumTask task = *PendulumTask::Create();
  AgentConfig agent;
  agent.kind = kind;
  agent.q.seed = 11;
  agent.td.seed = 13;
  const PendulumTaskOptions& o = task.options();
  absl::StatusOr<SessionConfig> config =
      MakeSessionConfig(task, {"theta", "omega"}, {-o.goal_theta, -o.goal_omega},
                        {o.goal_theta, o.goal_omega}, agent);
  EXPECT_TRUE(config.ok()) << config.status();
  return *config;
}

TEST(OptionsTest, LabConfigsRoundTrip) {
  for (AgentKind kind : {AgentKind::kSarsa, AgentKind::kQLearning, AgentKind::kDyna, AgentKind::kPs,
                         AgentKind::kLaDyna}) {
    SCOPED_TRACE(static_cast<int>(kind));
    ExpectRoundTrip(PendulumConfig(kind));
  }
}

TEST(OptionsTest, ModelOnlyConfigRoundTrips) {
  SessionConfig config = PendulumConfig(AgentKind::kSarsa);
  config.agent.reset();
  ExpectRoundTrip(config);
  EXPECT_EQ(ToProto(config)->agent().algorithm(), v1::ALGORITHM_NONE);
}

TEST(OptionsTest, ConfigWithEveryValueChangedRoundTrips) {
  SessionConfig config = PendulumConfig(AgentKind::kPs);
  config.task.space.periodic = {true, false};
  config.model.k = 9;
  config.model.norm = Norm::kL2;
  config.model.state_scales = {1.0, 0.25};
  config.model.action_scales = {0.5};
  config.model.confidence = 0.9;
  config.model.reward_interval_limit = 4.0;
  config.model.reject_outliers = true;
  config.model.outlier_threshold = 2.5;
  config.model.capacity = 5000;
  AgentConfig& agent = *config.agent;
  agent.model = config.model;
  agent.td.rule = TdRule::kQLearning;
  agent.td.alpha = 0.5;
  agent.td.gamma = 0.9;
  agent.td.epsilon.initial = 0.2;
  agent.td.epsilon.decay = 0.99;
  agent.td.epsilon.minimum = 0.01;
  agent.td.planning.max_transitions = 7;
  agent.td.planning.max_seconds = 1.0;
  agent.q.tiles = {12, 14};
  agent.q.num_tilings = 8;
  agent.q.displacement = TileDisplacement::kUniform;
  agent.q.hash_size = 4096;
  agent.q.init_low = -1.0;
  agent.q.init_high = 1.0;
  agent.ps.queue_capacity = 77;
  agent.ps.min_priority = 0.125;
  ExpectRoundTrip(config);
}

v1::SessionOptions EveryFieldSet() {
  v1::SessionOptions options;
  for (const char* name : {"x", "v"}) {
    v1::StateDimension* dim = options.add_state();
    dim->set_name(name);
    dim->set_lower(-2.0);
    dim->set_upper(3.0);
    dim->set_periodic(std::string(name) == "x");
  }
  for (double u : {-1.0, 0.0, 1.0}) {
    v1::Action* action = options.add_actions();
    action->add_values(u);
    action->add_values(2 * u);
  }
  options.mutable_goal()->add_lower(-0.5);
  options.mutable_goal()->add_lower(-std::numeric_limits<double>::infinity());
  options.mutable_goal()->add_upper(0.5);
  options.mutable_goal()->add_upper(0.25);
  v1::ModelOptions* m = options.mutable_model();
  m->set_k(10);
  m->set_norm(v1::NORM_LINF);
  m->add_state_scales(2.0);
  m->add_state_scales(0.5);
  m->add_action_scales(1.5);
  m->add_action_scales(3.0);
  m->set_confidence(0.99);
  m->add_interval_limit(0.75);
  m->add_interval_limit(std::numeric_limits<double>::infinity());
  m->set_reward_interval_limit(8.0);
  m->set_reject_outliers(true);
  m->set_outlier_threshold(3.0);
  m->set_capacity(100000);
  v1::AgentOptions* a = options.mutable_agent();
  a->set_algorithm(v1::ALGORITHM_LOOK_AHEAD_DYNA);
  a->set_rule(v1::TD_RULE_Q_LEARNING);
  a->set_alpha(0.25);
  a->set_gamma(0.95);
  a->mutable_exploration()->set_initial(0.3);
  a->mutable_exploration()->set_decay(0.999);
  a->mutable_exploration()->set_minimum(0.05);
  a->mutable_planning()->set_model_steps(20);
  a->mutable_planning()->set_time_us(1e6);
  a->mutable_tile_coding()->add_tiles(16);
  a->mutable_tile_coding()->add_tiles(8);
  a->mutable_tile_coding()->set_tilings(10);
  a->mutable_tile_coding()->set_displacement(v1::TILE_DISPLACEMENT_UNIFORM);
  a->mutable_tile_coding()->set_hash_size(65536);
  a->mutable_tile_coding()->set_init_low(-0.5);
  a->mutable_tile_coding()->set_init_high(0.5);
  a->mutable_prioritized_sweeping()->set_queue_capacity(500);
  a->mutable_prioritized_sweeping()->set_min_priority(0.001);
  a->set_seed(42);
  return options;
}

TEST(OptionsTest, EveryFieldSetRoundTrips) {
  const v1::SessionOptions options = EveryFieldSet();
  absl::StatusOr<SessionConfig> config = FromProto(options);
  ASSERT_TRUE(config.ok()) << config.status();
  absl::StatusOr<v1::SessionOptions> back = ToProto(*config);
  ASSERT_TRUE(back.ok()) << back.status();
  std::string diff;
  google::protobuf::util::MessageDifferencer differencer;
  differencer.ReportDifferencesToString(&diff);
  EXPECT_TRUE(differencer.Compare(options, *back)) << diff;
}

TEST(OptionsTest, ModelOnlyOptionsRoundTrip) {
  v1::SessionOptions options = EveryFieldSet();
  options.clear_agent();
  options.mutable_agent()->set_algorithm(v1::ALGORITHM_NONE);
  absl::StatusOr<SessionConfig> config = FromProto(options);
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_FALSE(config->agent.has_value());
  absl::StatusOr<v1::SessionOptions> back = ToProto(*config);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(options, *back));
}

TEST(OptionsTest, ToProtoRefusesWhatTheApiCannotExpress) {
  SessionConfig exact = PendulumConfig(AgentKind::kSarsa);
  exact.agent->kind = AgentKind::kDynaExact;
  EXPECT_EQ(ToProto(exact).status().code(), absl::StatusCode::kInvalidArgument);
  SessionConfig known = PendulumConfig(AgentKind::kSarsa);
  known.model.known_reward = true;
  EXPECT_EQ(ToProto(known).status().code(), absl::StatusCode::kInvalidArgument);
  SessionConfig seeds = PendulumConfig(AgentKind::kSarsa);
  seeds.agent->td.seed = seeds.agent->q.seed;
  EXPECT_EQ(ToProto(seeds).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(OptionsTest, FromProtoNamesTheField) {
  v1::SessionOptions options = EveryFieldSet();
  options.mutable_state(1)->set_upper(-5.0);
  EXPECT_EQ(FromProto(options).status().message(),
            "options.state[1] needs finite lower < upper, got lower -2, upper -5");
}

Prediction TooWide() {
  Prediction p;
  p.verdict = Verdict::kIntervalTooWide;
  p.failed_output = 1;
  p.mean = {0.5, -1.5, -2.0};  // the next state, then the reward
  p.interval = {0.125, 4.0, 0.25};
  p.k = 8;
  p.dof = 4;
  p.outliers = {3, 9};
  return p;
}

TEST(PredictionsTest, ForwardAnswerNamesTheDimensionOverItsLimit) {
  const std::vector<std::string> names = {"theta", "omega"};
  v1::Prediction out;
  ToProto(TooWide(), /*is_forward=*/true, names, &out);
  EXPECT_EQ(out.verdict(), v1::VERDICT_INTERVAL_TOO_WIDE);
  EXPECT_FALSE(out.accepted());
  EXPECT_EQ(out.failed_output(), "omega");
  EXPECT_EQ(std::vector<double>(out.next_state().begin(), out.next_state().end()),
            (std::vector<double>{0.5, -1.5}));
  EXPECT_EQ(std::vector<double>(out.next_state_interval().begin(), out.next_state_interval().end()),
            (std::vector<double>{0.125, 4.0}));
  EXPECT_EQ(out.reward(), -2.0);
  EXPECT_EQ(out.reward_interval(), 0.25);
  EXPECT_EQ(out.k(), 8u);
  EXPECT_EQ(out.dof(), 4u);
  EXPECT_EQ(out.outliers(), 2u);
}

TEST(PredictionsTest, UnnamedDimensionsAndTheRewardAreNamedByPlace) {
  Prediction p = TooWide();
  v1::Prediction out;
  ToProto(p, /*is_forward=*/true, std::vector<std::string>{"", ""}, &out);
  EXPECT_EQ(out.failed_output(), "state[1]");
  p.failed_output = 2;
  ToProto(p, /*is_forward=*/true, std::vector<std::string>{"", ""}, &out);
  EXPECT_EQ(out.failed_output(), "reward");
}

TEST(PredictionsTest, NoAnswerCarriesItsReasonAndNoValues) {
  Prediction p;
  p.reason = "too few samples";
  v1::Prediction out;
  ToProto(p, /*is_forward=*/true, std::vector<std::string>{"x"}, &out);
  EXPECT_EQ(out.verdict(), v1::VERDICT_NO_ANSWER);
  EXPECT_EQ(out.reason(), "too few samples");
  EXPECT_TRUE(out.next_state().empty());
  EXPECT_TRUE(out.failed_output().empty());
}

TEST(PredictionsTest, LeadInIsTheStateOfItsAction) {
  Prediction p = TooWide();
  p.mean.pop_back();  // a lead-in predicts the state only
  p.interval.pop_back();
  v1::LeadIn out;
  ToProto(p, /*action=*/2, std::vector<std::string>{"theta", "omega"}, &out);
  EXPECT_EQ(out.action(), 2);
  EXPECT_EQ(out.verdict(), v1::VERDICT_INTERVAL_TOO_WIDE);
  EXPECT_EQ(out.failed_output(), "omega");
  EXPECT_EQ(std::vector<double>(out.state().begin(), out.state().end()),
            (std::vector<double>{0.5, -1.5}));
  EXPECT_EQ(std::vector<double>(out.state_interval().begin(), out.state_interval().end()),
            (std::vector<double>{0.125, 4.0}));
  EXPECT_EQ(out.k(), 8u);
}

}  // namespace
}  // namespace dynamem
