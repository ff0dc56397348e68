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
#include "core/rl/session_defaults.h"
#include "core/sim/pendulum.h"
#include "dynamem/v1/dynamem.pb.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "proto/convert/options.h"
#include "proto/convert/predictions.h"

namespace dynamem {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

void ExpectSameTask(const RemoteTaskOptions& a, const RemoteTaskOptions& b) {
  EXPECT_EQ(a.space.lower, b.space.lower);
  EXPECT_EQ(a.space.upper, b.space.upper);
  EXPECT_EQ(a.space.periodic, b.space.periodic);
  EXPECT_EQ(a.names, b.names);
  EXPECT_EQ(a.actions, b.actions);
  EXPECT_EQ(a.goal_lower, b.goal_lower);
  EXPECT_EQ(a.goal_upper, b.goal_upper);
  ASSERT_EQ(a.goals.size(), b.goals.size());
  for (size_t g = 0; g < a.goals.size(); ++g) {
    EXPECT_EQ(a.goals[g].lower, b.goals[g].lower);
    EXPECT_EQ(a.goals[g].upper, b.goals[g].upper);
  }
  EXPECT_EQ(a.safe.lower, b.safe.lower);
  EXPECT_EQ(a.safe.upper, b.safe.upper);
  EXPECT_EQ(a.reward.kind, b.reward.kind);
  EXPECT_EQ(a.reward.step, b.reward.step);
  EXPECT_EQ(a.reward.goal, b.reward.goal);
  EXPECT_EQ(a.reward.failure, b.reward.failure);
  EXPECT_EQ(a.reward.state_weights, b.reward.state_weights);
  EXPECT_EQ(a.reward.action_weights, b.reward.action_weights);
}

void ExpectSameModel(const LearnedModelOptions& a, const LearnedModelOptions& b) {
  EXPECT_EQ(a.k, b.k);
  EXPECT_EQ(a.norm, b.norm);
  EXPECT_EQ(a.state_scales, b.state_scales);
  EXPECT_EQ(a.action_scales, b.action_scales);
  EXPECT_EQ(a.confidence, b.confidence);
  EXPECT_EQ(a.interval_limit, b.interval_limit);
  EXPECT_EQ(a.reward_interval_limit, b.reward_interval_limit);
  EXPECT_EQ(a.termination_interval_limit, b.termination_interval_limit);
  EXPECT_EQ(a.known_reward, b.known_reward);
  EXPECT_EQ(a.reject_outliers, b.reject_outliers);
  EXPECT_EQ(a.outlier_threshold, b.outlier_threshold);
  EXPECT_EQ(a.capacity, b.capacity);
  EXPECT_EQ(a.learn_termination, b.learn_termination);
  EXPECT_EQ(a.clamp_reward, b.clamp_reward);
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
  EXPECT_EQ(a.dyna.start, b.dyna.start);
  EXPECT_EQ(a.dyna.perturbation, b.dyna.perturbation);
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
  config.model.termination_interval_limit = 0.25;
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
  agent.dyna.start = PlanningStart::kVisited;
  agent.dyna.perturbation = 0.25;
  config.task.goals = {StateBox{{0.5, -kInf}, {kInf, 1.0}}};
  config.task.safe = StateBox{{-2.0, -kInf}, {2.0, kInf}};
  config.task.reward.kind = RewardKind::kQuadratic;
  config.task.reward.state_weights = {5.0, 0.1};
  config.task.reward.action_weights = {1.0};
  config.task.reward.failure = -100.0;
  config.model.known_reward = true;
  config.model.learn_termination = true;
  config.model.clamp_reward = true;
  agent.model = config.model;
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
  a->set_planning_start(v1::PLANNING_START_UNIFORM);
  a->set_planning_perturbation(0.125);
  m->set_learn_termination(false);
  m->set_clamp_reward(false);
  m->set_termination_interval_limit(0.3);
  v1::Box* goal = options.add_goals();
  goal->add_lower(1.0);
  goal->add_lower(-kInf);
  goal->add_upper(kInf);
  goal->add_upper(0.0);
  options.mutable_safe()->add_lower(-1.5);
  options.mutable_safe()->add_lower(-kInf);
  options.mutable_safe()->add_upper(1.5);
  options.mutable_safe()->add_upper(kInf);
  options.mutable_reward()->mutable_constant()->set_step(-1.0);
  options.mutable_reward()->set_goal_reward(10.0);
  options.mutable_reward()->set_failure_reward(-50.0);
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

// A planning budget of time alone plans as many model steps as fit: it comes back as time alone.
TEST(OptionsTest, ATimeBudgetAloneRoundTrips) {
  v1::SessionOptions options = EveryFieldSet();
  options.mutable_agent()->mutable_planning()->clear_model_steps();
  absl::StatusOr<SessionConfig> config = FromProto(options);
  ASSERT_TRUE(config.ok()) << config.status();
  absl::StatusOr<v1::SessionOptions> back = ToProto(*config);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_FALSE(back->agent().planning().has_model_steps());
  EXPECT_EQ(back->agent().planning().time_us(), 1e6);
  EXPECT_TRUE(FromProto(*back).ok());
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
  options = EveryFieldSet();
  options.mutable_model()->set_termination_interval_limit(-0.5);
  EXPECT_EQ(FromProto(options).status().message(),
            "options.model.termination_interval_limit must be >= 0 (inf allowed), got -0.5");
}

// A robot's options with only its state space, actions and algorithm: 4 state dimensions and
// one input per action.
v1::SessionOptions Robot4d(v1::Algorithm algorithm) {
  v1::SessionOptions options;
  for (int d = 0; d < 4; ++d) {
    options.add_state()->set_lower(-1.0);
    options.mutable_state(d)->set_upper(1.0);
  }
  options.add_actions()->add_values(-10.0);
  options.add_actions()->add_values(10.0);
  options.mutable_agent()->set_algorithm(algorithm);
  return options;
}

TEST(OptionsTest, UnsetFieldsTakeTheDefaultsSizedToTheSession) {
  absl::StatusOr<SessionConfig> ps = FromProto(Robot4d(v1::ALGORITHM_PRIORITIZED_SWEEPING));
  ASSERT_TRUE(ps.ok()) << ps.status();
  EXPECT_EQ(ps->model.k, 12);  // 2 (4 + 1 + 1)
  EXPECT_TRUE(ps->model.interval_limit.empty());
  EXPECT_TRUE(ps->model.learn_termination);
  EXPECT_TRUE(ps->model.clamp_reward);
  EXPECT_FALSE(ps->model.known_reward);
  EXPECT_EQ(ps->agent->td.alpha, kModelBasedAlpha);
  EXPECT_EQ(ps->agent->q.tiles, (std::vector<int>{15, 15, 15, 15}));
  EXPECT_EQ(ps->agent->dyna.start, PlanningStart::kVisited);
  EXPECT_EQ(ps->agent->dyna.perturbation, kDefaultPlanningPerturbation);
  ExpectSameModel(ps->model, ps->agent->model);
  // Written out, they are what a stored session shows and reads back.
  absl::StatusOr<v1::SessionOptions> stored = ToProto(*ps);
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(stored->model().k(), 12u);
  EXPECT_TRUE(stored->model().learn_termination());
  EXPECT_EQ(stored->agent().alpha(), kModelBasedAlpha);
  EXPECT_EQ(stored->agent().planning_start(), v1::PLANNING_START_VISITED);
  ExpectRoundTrip(*ps);

  absl::StatusOr<SessionConfig> sarsa = FromProto(Robot4d(v1::ALGORITHM_SARSA));
  ASSERT_TRUE(sarsa.ok()) << sarsa.status();
  EXPECT_EQ(sarsa->agent->td.alpha, 0.8);  // the thesis' step size for model-free agents
}

TEST(OptionsTest, BoxesAndDeclaredRewardsBecomeTheTasks) {
  v1::SessionOptions options = Robot4d(v1::ALGORITHM_DYNA);
  for (int d = 0; d < 4; ++d) {
    options.mutable_safe()->add_lower(d % 2 == 0 ? -0.5 : -kInf);
    options.mutable_safe()->add_upper(d % 2 == 0 ? 0.5 : kInf);
  }
  options.mutable_reward()->mutable_constant()->set_step(0.0);
  options.mutable_reward()->set_failure_reward(-1.0);
  absl::StatusOr<SessionConfig> config = FromProto(options);
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_TRUE(config->model.known_reward);
  const RemoteTask task(config->task);
  const std::vector<double> inside = {0.4, 0.9, -0.4, -0.9}, outside = {0.6, 0.0, 0.0, 0.0};
  EXPECT_FALSE(task.IsTerminal(inside));
  EXPECT_TRUE(task.IsFailure(outside));
  EXPECT_TRUE(task.IsTerminal(outside));
  EXPECT_EQ(task.Reward(inside, 0, inside), 0.0);
  EXPECT_EQ(task.Reward(inside, 0, outside), -1.0);
}

TEST(OptionsTest, NewFieldsAreRefusedByTheirPath) {
  const auto field_of = [](const v1::SessionOptions& options) {
    const absl::Status status = FromProto(options).status();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    return std::string(status.message().substr(0, status.message().find(' ')));
  };
  v1::SessionOptions options = Robot4d(v1::ALGORITHM_DYNA);
  options.mutable_agent()->set_planning_perturbation(1.5);
  EXPECT_EQ(field_of(options), "options.agent.planning_perturbation");

  options = Robot4d(v1::ALGORITHM_DYNA);
  options.add_goals()->add_lower(0.0);
  EXPECT_EQ(field_of(options), "options.goals[0]");

  options = Robot4d(v1::ALGORITHM_DYNA);
  for (int d = 0; d < 4; ++d) {
    options.mutable_safe()->add_lower(d == 2 ? std::nan("") : -1.0);
    options.mutable_safe()->add_upper(1.0);
  }
  EXPECT_EQ(field_of(options), "options.safe");

  // A closed box no finite state can lie in: a goal never reached, a safe box always left.
  for (const double bound : {kInf, -kInf}) {
    options = Robot4d(v1::ALGORITHM_DYNA);
    v1::Box* goal = options.add_goals();
    for (int d = 0; d < 4; ++d) {
      goal->add_lower(d == 1 ? bound : -1.0);
      goal->add_upper(d == 1 ? bound : 1.0);
    }
    EXPECT_EQ(field_of(options), "options.goals[0]") << bound;
  }

  options = Robot4d(v1::ALGORITHM_DYNA);
  options.mutable_reward();
  EXPECT_EQ(field_of(options), "options.reward");
  options.mutable_reward()->mutable_quadratic()->add_state_weights(1.0);
  EXPECT_EQ(field_of(options), "options.reward.quadratic.state_weights");
  for (int d = 0; d < 3; ++d) options.mutable_reward()->mutable_quadratic()->add_state_weights(1.0);
  options.mutable_reward()->mutable_quadratic()->add_action_weights(-1.0);
  EXPECT_EQ(field_of(options), "options.reward.quadratic.action_weights[0]");
  options.mutable_reward()->mutable_quadratic()->set_action_weights(0, 1.0);
  options.mutable_reward()->set_failure_reward(kInf);
  EXPECT_EQ(field_of(options), "options.reward.failure_reward");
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

TEST(PredictionsTest, FullAnswersCarryThePlanningRewardAndTheTermination) {
  ForwardAnswer forward;
  forward.prediction = TooWide();
  forward.reward = -1.0;  // the fit's -2 clamped
  forward.termination_probability = 0.25;
  v1::Prediction p;
  ToProto(forward, std::vector<std::string>{"theta", "omega"}, &p);
  EXPECT_EQ(p.reward(), -2.0);
  EXPECT_EQ(p.planning_reward(), -1.0);
  EXPECT_EQ(p.termination_probability(), 0.25);
  forward.prediction = Prediction();  // no answer: no values
  v1::Prediction none;
  ToProto(forward, std::vector<std::string>{"theta", "omega"}, &none);
  EXPECT_EQ(none.planning_reward(), 0.0);
  EXPECT_EQ(none.termination_probability(), 0.0);

  LeadInAnswer lead_in;
  lead_in.action = 1;
  lead_in.state = TooWide();
  lead_in.state.mean.pop_back();
  lead_in.state.interval.pop_back();
  lead_in.reward_answered = true;
  lead_in.reward = -0.5;
  lead_in.reward_interval = 0.125;
  lead_in.termination_probability = 0.75;
  v1::LeadIn out;
  ToProto(lead_in, std::vector<std::string>{"theta", "omega"}, &out);
  EXPECT_EQ(out.action(), 1);
  EXPECT_EQ(out.failed_output(), "omega");
  EXPECT_TRUE(out.reward_answered());
  EXPECT_EQ(out.reward(), -0.5);
  EXPECT_EQ(out.reward_interval(), 0.125);
  EXPECT_EQ(out.termination_probability(), 0.75);
}

}  // namespace
}  // namespace dynamem
