// A seeded storm of bad requests against the real dynamemd (on a free loopback port with a
// temporary database, as service_test.cc runs it): every RPC, the unary ones and the Control,
// Ingest, Export and Import streams, gets valid requests broken in every field (NaN, +-inf, huge
// numbers, wrong lengths, bad names and enums, out-of-range options, unknown sessions and
// snapshots), streams that break, switch session, resend or go back mid-stream, half-close early
// or are cancelled, and sessions deleted or replaced while streams use them. Each answer must be
// OK or a non-OK status with a message (never UNKNOWN, INTERNAL or DATA_LOSS); the daemon must
// survive; the "frozen" sessions, which get only requests that must fail (or resends that store
// nothing), must answer exactly as before the storm, before and after a restart; and every
// session must reload as it was.
//
// DYNAMEM_STORM_SEED and DYNAMEM_STORM_ITERATIONS override the seed and the length; a failure
// prints the seed and the iteration (the requests of a seed are the same on every run).
#include <algorithm>
#include <atomic>
#include <cfloat>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstdint>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "core/sim/pendulum.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/daemon_test.h"
#include "tests/testing/pendulum_sessions.h"

namespace dynamem {
namespace {

using ::testing::HasSubstr;
using testing::PendulumSession;
using testing::PendulumStartRequest;
using testing::PendulumStepRequest;
using testing::PendulumTransitions;
using testing::Ref;
using Doubles = google::protobuf::RepeatedField<double>;

constexpr uint64_t kDefaultSeed = 20261212;
constexpr uint64_t kDefaultIterations = 5000;
constexpr int kDim = 2;      // the pendulum's state: theta, omega
constexpr int kActions = 3;  // -3, 0, 3 V

uint64_t EnvOr(const char* name, uint64_t fallback) {
  const char* value = getenv(name);
  return value != nullptr && *value != '\0' ? strtoull(value, nullptr, 10) : fallback;
}

std::string CodeName(grpc::StatusCode code) {
  return absl::StatusCodeToString(static_cast<absl::StatusCode>(code));
}

class Rng {
 public:
  explicit Rng(uint64_t seed) : gen_(seed) {}
  int Int(int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(gen_); }
  bool Chance(double p) { return std::uniform_real_distribution<double>(0, 1)(gen_) < p; }
  double Uniform(double lo, double hi) {
    return std::uniform_real_distribution<double>(lo, hi)(gen_);
  }
  template <class T>
  T Pick(const std::vector<T>& v) {
    return v[Int(0, static_cast<int>(v.size()) - 1)];
  }

 private:
  std::mt19937_64 gen_;
};

double NonFinite(Rng& r) { return r.Pick<double>({NAN, -NAN, INFINITY, -INFINITY}); }
// Finite, hence valid where a field only asks for finite numbers, but far outside the box.
double Huge(Rng& r) { return r.Pick<double>({DBL_MAX, -DBL_MAX, 1e300, -1e300, 4.9e-324, -0.0}); }
int BadLength(Rng& r) { return r.Pick<int>({0, 1, 3, 100000}); }
int32_t BadAction(Rng& r) { return r.Pick<int32_t>({-1, kActions, 1000, INT32_MIN, INT32_MAX}); }
// Names that no session or snapshot can have.
std::string BadName(Rng& r) {
  return r.Pick<std::string>({"", std::string(129, 'x'), std::string(20000, 'y'), "has space",
                              "tab\tname", "caf\xc3\xa9", std::string("nul\0byte", 8), "\x7f"});
}

void FillValid(Rng& r, Doubles* v) {
  v->Clear();
  v->Add(r.Uniform(-M_PI, M_PI));
  v->Add(r.Uniform(-8, 8));
}

// Breaks the state vector `v` named `field` so that the request must fail; returns the words the
// error must name.
std::string BreakState(Rng& r, Doubles* v, const std::string& field) {
  if (r.Chance(0.4)) {
    const int n = BadLength(r);
    v->Clear();
    for (int i = 0; i < n; ++i) v->Add(r.Uniform(-1, 1));
    return field;
  }
  if (v->size() != kDim) FillValid(r, v);
  const int i = r.Int(0, kDim - 1);
  v->Set(i, NonFinite(r));
  return absl::StrCat(field, "[", i, "]");
}

v1::Transition ValidTransition(Rng& r) {
  v1::Transition t;
  FillValid(r, t.mutable_state());
  FillValid(r, t.mutable_next_state());
  t.set_action(r.Int(0, kActions - 1));
  t.set_reward(r.Uniform(-60, 0));
  t.set_terminal(r.Chance(0.05));
  return t;
}

// Breaks transition `t` (field prefix `field`); returns the words the error must name.
std::string BreakTransition(Rng& r, v1::Transition* t, const std::string& field) {
  switch (r.Int(0, 3)) {
    case 0:
      return BreakState(r, t->mutable_state(), field + ".state");
    case 1:
      return BreakState(r, t->mutable_next_state(), field + ".next_state");
    case 2:
      t->set_action(BadAction(r));
      return field + ".action";
    default:
      t->set_reward(NonFinite(r));
      return field + ".reward";
  }
}

// One mutation of a session's options: what it does, and the words of the error when it must
// fail ("" when the options may stay valid).
struct OptionMutation {
  std::function<void(Rng&, v1::SessionOptions*)> apply;
  std::string field;
};

// The algorithm, with the TD rule it implies (the pendulum's options name one).
void SetAlgorithm(v1::SessionOptions* o, v1::Algorithm algorithm) {
  o->mutable_agent()->set_algorithm(algorithm);
  o->mutable_agent()->clear_rule();
}

// Dimension i of the options' state, added (unbounded, unnamed) when an earlier mutation of the
// same request cleared it.
v1::StateDimension* Dimension(v1::SessionOptions* o, int i) {
  while (o->state_size() <= i) o->add_state();
  return o->mutable_state(i);
}

// Action i of the options with a value at least, added (or given one) when an earlier mutation
// of the same request cleared the actions or that action's values.
v1::Action* ActionAt(v1::SessionOptions* o, int i) {
  while (o->actions_size() <= i) o->add_actions();
  v1::Action* action = o->mutable_actions(i);
  if (action->values_size() == 0) action->add_values(0);
  return action;
}

// The state dimensions: none, too many, non-finite or empty bounds, repeated names.
std::vector<OptionMutation> StateMutations() {
  using O = v1::SessionOptions;
  return {
      {[](Rng&, O* o) { o->clear_state(); }, "options.state"},
      {[](Rng&, O* o) {
         for (int i = 0; i < 70; ++i) {
           v1::StateDimension* d = o->add_state();
           d->set_lower(0);
           d->set_upper(1);
         }
       },
       "options.state"},
      {[](Rng& r, O* o) { Dimension(o, 1)->set_lower(NonFinite(r)); }, "options.state[1]"},
      {[](Rng&, O* o) { Dimension(o, 0)->set_upper(o->state(0).lower()); }, "options.state[0]"},
      {[](Rng&, O* o) {
         Dimension(o, 1)->set_lower(-1e308);
         Dimension(o, 1)->set_upper(1e308);
       },
       "options.state[1]"},
      {[](Rng&, O* o) {
         Dimension(o, 0)->set_name("x");
         Dimension(o, 1)->set_name("x");
       },
       "options.state[1].name"},
  };
}

// The actions (none, too many, values missing, of the wrong length or non-finite) and the goal.
std::vector<OptionMutation> ActionAndGoalMutations() {
  using O = v1::SessionOptions;
  return {
      {[](Rng&, O* o) { o->clear_actions(); }, "options.actions"},
      {[](Rng&, O* o) {
         for (int i = 0; i < 1025; ++i) o->add_actions()->add_values(i);
       },
       "options.actions"},
      {[](Rng&, O* o) { ActionAt(o, 2)->clear_values(); }, "options.actions[2].values"},
      {[](Rng&, O* o) { ActionAt(o, 1)->add_values(1); }, "options.actions[1].values"},
      {[](Rng& r, O* o) { ActionAt(o, 1)->set_values(0, NonFinite(r)); },
       "options.actions[1].values[0]"},
      {[](Rng&, O* o) { o->mutable_goal()->add_lower(0); }, "options.goal"},
      {[](Rng&, O* o) {
         o->mutable_goal()->Clear();
         o->mutable_goal()->add_lower(NAN);
         o->mutable_goal()->add_lower(0);
         o->mutable_goal()->add_upper(1);
         o->mutable_goal()->add_upper(1);
       },
       "options.goal"},
  };
}

// The model's options, each out of its range.
std::vector<OptionMutation> ModelMutations() {
  using O = v1::SessionOptions;
  return {
      {[](Rng& r, O* o) {
         o->mutable_model()->set_k(r.Pick<uint32_t>({0, 1, 2, 4097, UINT32_MAX}));
       },
       "options.model.k"},
      {[](Rng& r, O* o) {
         o->mutable_model()->set_norm(static_cast<v1::Norm>(r.Pick<int>({-1, 4, 99})));
       },
       "options.model.norm"},
      {[](Rng&, O* o) { o->mutable_model()->add_state_scales(1); }, "options.model.state_scales"},
      {[](Rng& r, O* o) {
         o->mutable_model()->clear_state_scales();
         o->mutable_model()->add_state_scales(r.Pick<double>({0, -1, NAN, INFINITY}));
         o->mutable_model()->add_state_scales(1);
       },
       "options.model.state_scales[0]"},
      {[](Rng&, O* o) {
         o->mutable_model()->clear_action_scales();
         o->mutable_model()->add_action_scales(1);
         o->mutable_model()->add_action_scales(1);
       },
       "options.model.action_scales"},
      {[](Rng& r, O* o) {
         o->mutable_model()->set_confidence(r.Pick<double>({0, 1, -0.5, 2, NAN, INFINITY}));
       },
       "options.model.confidence"},
      {[](Rng&, O* o) { o->mutable_model()->add_interval_limit(1); },
       "options.model.interval_limit"},
      {[](Rng& r, O* o) {
         o->mutable_model()->clear_interval_limit();
         o->mutable_model()->add_interval_limit(r.Pick<double>({-1, NAN, -INFINITY}));
         o->mutable_model()->add_interval_limit(1);
       },
       "options.model.interval_limit[0]"},
      {[](Rng& r, O* o) {
         o->mutable_model()->set_reward_interval_limit(r.Pick<double>({-1, NAN}));
       },
       "options.model.reward_interval_limit"},
      {[](Rng& r, O* o) {
         o->mutable_model()->set_outlier_threshold(r.Pick<double>({0, 8.5, NAN, -INFINITY}));
       },
       "options.model.outlier_threshold"},
      {[](Rng& r, O* o) {
         o->mutable_model()->set_capacity(r.Pick<uint64_t>({(uint64_t{1} << 31) + 1, UINT64_MAX}));
       },
       "options.model.capacity"},
  };
}

// The agent's algorithm, TD rule, step sizes and exploration.
std::vector<OptionMutation> AgentMutations() {
  using O = v1::SessionOptions;
  return {
      {[](Rng& r, O* o) {
         o->mutable_agent()->set_algorithm(
             static_cast<v1::Algorithm>(r.Pick<int>({0, 7, -3, 1 << 20})));
       },
       "options.agent.algorithm"},
      {[](Rng& r, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_DYNA);
         o->mutable_agent()->set_rule(static_cast<v1::TdRule>(r.Pick<int>({3, -1})));
       },
       "options.agent.rule"},
      {[](Rng&, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_SARSA);
         o->mutable_agent()->set_rule(v1::TD_RULE_Q_LEARNING);
       },
       "options.agent.rule"},
      {[](Rng& r, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_SARSA);
         o->mutable_agent()->set_alpha(r.Pick<double>({0, 1.5, -1, NAN, INFINITY}));
       },
       "alpha"},
      {[](Rng& r, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_Q_LEARNING);
         o->mutable_agent()->set_gamma(r.Pick<double>({-0.1, 1.1, NAN}));
       },
       "gamma"},
      {[](Rng& r, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_DYNA);
         o->mutable_agent()->mutable_exploration()->set_initial(r.Pick<double>({-1, 2, NAN}));
       },
       "options.agent"},
      {[](Rng& r, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_PRIORITIZED_SWEEPING);
         o->mutable_agent()->mutable_exploration()->set_initial(0.1);
         o->mutable_agent()->mutable_exploration()->set_minimum(r.Pick<double>({0.5, -1, NAN}));
       },
       "options.agent"},
  };
}

// The agent's tile coding: tiles, tilings, displacement, hash size, initial weights.
std::vector<OptionMutation> TileCodingMutations() {
  using O = v1::SessionOptions;
  return {
      {[](Rng&, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_SARSA);
         o->mutable_agent()->mutable_tile_coding()->add_tiles(5);
       },
       "options.agent.tile_coding.tiles"},
      {[](Rng& r, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_SARSA);
         o->mutable_agent()->mutable_tile_coding()->clear_tiles();
         o->mutable_agent()->mutable_tile_coding()->add_tiles(10);
         o->mutable_agent()->mutable_tile_coding()->add_tiles(
             r.Pick<uint32_t>({0, 100001, UINT32_MAX}));
       },
       "options.agent.tile_coding.tiles[1]"},
      {[](Rng& r, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_SARSA);
         o->mutable_agent()->mutable_tile_coding()->set_tilings(
             r.Pick<uint32_t>({0, 1025, UINT32_MAX}));
       },
       "options.agent.tile_coding.tilings"},
      {[](Rng&, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_SARSA);
         o->mutable_agent()->mutable_tile_coding()->set_displacement(
             static_cast<v1::TileDisplacement>(9));
       },
       "options.agent.tile_coding.displacement"},
      {[](Rng& r, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_SARSA);
         o->mutable_agent()->mutable_tile_coding()->set_hash_size(
             r.Pick<uint32_t>({(1u << 28) + 1, UINT32_MAX}));
       },
       "options.agent.tile_coding.hash_size"},
      {[](Rng& r, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_SARSA);
         o->mutable_agent()->mutable_tile_coding()->set_init_low(
             r.Pick<double>({2, NAN, -INFINITY}));
       },
       "options.agent.tile_coding"},
  };
}

// The planning budgets of Dyna and LA Dyna and the prioritized-sweeping queue.
std::vector<OptionMutation> PlanningMutations() {
  using O = v1::SessionOptions;
  return {
      {[](Rng&, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_DYNA);
         o->mutable_agent()->mutable_planning()->set_model_steps(100001);
       },
       "options.agent.planning.model_steps"},
      {[](Rng& r, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_LOOK_AHEAD_DYNA);
         o->mutable_agent()->mutable_planning()->set_time_us(r.Pick<double>({0, -1, NAN, 2e9}));
       },
       "options.agent.planning.time_us"},
      {[](Rng& r, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_PRIORITIZED_SWEEPING);
         o->mutable_agent()->mutable_prioritized_sweeping()->set_queue_capacity(
             r.Pick<uint32_t>({0, 10000001}));
       },
       "options.agent.prioritized_sweeping.queue_capacity"},
      {[](Rng& r, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_PRIORITIZED_SWEEPING);
         o->mutable_agent()->mutable_prioritized_sweeping()->set_min_priority(
             r.Pick<double>({-1, NAN, INFINITY}));
       },
       "options.agent.prioritized_sweeping.min_priority"},
  };
}

// A weight table no machine holds: 2^28 weights for each of 1024 actions.
std::vector<OptionMutation> WeightTableMutations() {
  using O = v1::SessionOptions;
  return {
      {[](Rng& r, O* o) {
         SetAlgorithm(o, v1::ALGORITHM_SARSA);
         o->clear_actions();
         for (int i = 0; i < 1024; ++i) o->add_actions()->add_values(i);
         o->mutable_agent()->mutable_tile_coding()->set_hash_size(1u << 28);
       },
       "options.agent.tile_coding"},
  };
}

// Harmless ones: the options may stay valid.
std::vector<OptionMutation> HarmlessMutations() {
  using O = v1::SessionOptions;
  return {
      {[](Rng& r, O* o) { o->mutable_model()->set_capacity(r.Int(5, 50)); }, ""},
      {[](Rng& r, O* o) {
         o->mutable_model()->set_norm(r.Chance(0.5) ? v1::NORM_L2 : v1::NORM_LINF);
       },
       ""},
      {[](Rng&, O* o) { o->mutable_model()->set_reject_outliers(true); }, ""},
      {[](Rng& r, O* o) {
         o->mutable_agent()->set_seed(r.Pick<uint64_t>({0, UINT64_MAX, 12345}));
       },
       ""},
      {[](Rng&, O* o) { SetAlgorithm(o, v1::ALGORITHM_NONE); }, ""},
  };
}

// Every mutation, in a fixed order (a seed picks the same ones on every run).
std::vector<OptionMutation> OptionMutations() {
  std::vector<OptionMutation> all;
  for (const std::vector<OptionMutation>& group :
       {StateMutations(), ActionAndGoalMutations(), ModelMutations(), AgentMutations(),
        TileCodingMutations(), PlanningMutations(), WeightTableMutations(), HarmlessMutations()}) {
    all.insert(all.end(), group.begin(), group.end());
  }
  return all;
}

// An export's options (as its header states them) and its transitions, each as bytes.
struct ExportedLog {
  std::string options;
  std::vector<std::string> rows;
};
ExportedLog ExportedMemory(const std::vector<v1::SessionChunk>& chunks) {
  ExportedLog out;
  for (const v1::SessionChunk& chunk : chunks) {
    if (chunk.has_header()) out.options = chunk.header().options().ShortDebugString();
    for (const v1::Transition& t : chunk.transitions().transitions()) {
      out.rows.push_back(t.SerializeAsString());
    }
  }
  return out;
}

// Whether `after` is `before` or, for a session whose log a checkpoint compacted, its end.
bool SameLogOrItsEnd(const ExportedLog& before, const ExportedLog& after) {
  return before.options == after.options && after.rows.size() <= before.rows.size() &&
         std::equal(after.rows.begin(), after.rows.end(),
                    before.rows.end() - static_cast<std::ptrdiff_t>(after.rows.size()));
}

// The i-th query of ServiceStormTest::Predictions: a grid across the pendulum's states.
v1::PredictQuery GridQuery(int i) {
  v1::PredictQuery q;
  q.add_state(-3.1 + 0.155 * i);
  q.add_state(-8 + 0.4 * i);
  q.set_action(i % kActions);
  return q;
}

// Where two serialized answers of ServiceStormTest::Predictions first differ: the query and
// both predictions.
std::string FirstDifference(const std::string& a, const std::string& b) {
  v1::PredictResponse ra, rb;
  if (!ra.ParseFromString(a) || !rb.ParseFromString(b)) return "(unparsable answers)";
  for (int i = 0; i < std::max(ra.predictions_size(), rb.predictions_size()); ++i) {
    const std::string pa = i < ra.predictions_size() ? ra.predictions(i).ShortDebugString() : "";
    const std::string pb = i < rb.predictions_size() ? rb.predictions(i).ShortDebugString() : "";
    if (pa != pb) {
      return absl::StrCat("query ", i, " {", GridQuery(i).ShortDebugString(), "}: {", pa, "} vs {",
                          pb, "}");
    }
  }
  return "(equal)";
}

// What a frozen session answers: every read the storm must leave as it was.
struct Record {
  v1::Stats stats;
  std::string predictions, lead_ins, actions, clients;
};

// The counters that only learning moves (not the timings, nor the checkpoint time).
std::string LearnedCounters(const v1::Stats& s, bool with_session_counters) {
  std::string out =
      absl::StrCat("memory_samples ", s.memory_samples(), " repeats ", s.repeats(), " log_size ",
                   s.logged_transitions(), " real_updates ", s.real_updates(), " model_updates ",
                   s.model_updates(), " discarded ", s.discarded());
  // Steps, episodes and ingested count this run of the daemon only.
  if (with_session_counters) {
    absl::StrAppend(&out, " steps ", s.steps(), " episodes ", s.episodes(), " ingested ",
                    s.ingested(), " epsilon ", s.epsilon());
  }
  return out;
}

struct Frozen {
  std::string name;
  v1::Algorithm algorithm;
  uint64_t id = 0;
  uint64_t robot_last = 0;   // Control steps of client "robot"
  uint64_t logger_last = 0;  // Ingest batches of client "logger"
  // The last stream of "robot" / "logger" was cancelled by the client, which sees its end
  // before the daemon does: the next stream takes the client id over, as a reconnecting robot
  // does, instead of finding it still driven.
  bool robot_cancelled = false;
  bool logger_cancelled = false;
  Record before;
};

class ServiceStormTest : public testing::DaemonTest {
 protected:
  ServiceStormTest() : DaemonTest("service_storm_test") {}

  // A context with a deadline: a call that hangs fails the storm instead of the test runner.
  static void Prepare(grpc::ClientContext* context) {
    context->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  }

  // The rule for every answer: OK, or a code that a bad request may get, with a message.
  // ABORTED only where the call says a concurrent change may cause it (`may_abort`).
  void ExpectSane(const grpc::Status& status, const std::string& call, bool cancelled = false,
                  bool may_abort = false) {
    {
      absl::MutexLock lock(&counts_mu_);
      ++calls_;
      if (status.ok()) return;
      ++errors_;
      if (++codes_[CodeName(status.error_code())] == 1) {
        examples_[CodeName(status.error_code())] = status.error_message().substr(0, 160);
      }
    }
    EXPECT_FALSE(status.error_message().empty()) << call << ": " << CodeName(status.error_code());
    switch (status.error_code()) {
      case grpc::StatusCode::INVALID_ARGUMENT:
      case grpc::StatusCode::NOT_FOUND:
      case grpc::StatusCode::ALREADY_EXISTS:
      case grpc::StatusCode::FAILED_PRECONDITION:
      case grpc::StatusCode::OUT_OF_RANGE:
        return;
      case grpc::StatusCode::CANCELLED:
        if (cancelled) return;
        break;
      case grpc::StatusCode::ABORTED:
        if (may_abort) return;
        break;
      default:
        break;
    }
    ADD_FAILURE() << call << ": " << CodeName(status.error_code()) << ": " << status.error_message()
                  << "\n--- dynamemd log (tail) ---\n"
                  << LogTail();
  }
  void ExpectError(const grpc::Status& status, grpc::StatusCode code, const std::string& words,
                   const std::string& call) {
    ExpectSane(status, call);
    EXPECT_EQ(status.error_code(), code)
        << call << ": " << CodeName(status.error_code()) << ": " << status.error_message();
    if (!words.empty()) {
      EXPECT_THAT(status.error_message(), HasSubstr(words)) << call;
    }
  }
  std::string LogTail() const {
    const std::string log = daemon_->log();
    return log.size() > 4000 ? log.substr(log.size() - 4000) : log;
  }

  // ---- Valid calls, for the setup and the checks ----

  v1::Session Create(const std::string& name, const v1::SessionOptions& options) {
    grpc::ClientContext context;
    Prepare(&context);
    v1::CreateSessionRequest request;
    request.set_name(name);
    *request.mutable_options() = options;
    v1::Session session;
    const grpc::Status status = stub_->CreateSession(&context, request, &session);
    EXPECT_TRUE(status.ok()) << name << ": " << status.error_message();
    return session;
  }

  void IngestValid(const std::string& name, const std::vector<v1::Transition>& transitions,
                   int batch, uint64_t* last_seq) {
    grpc::ClientContext context;
    Prepare(&context);
    auto stream = stub_->Ingest(&context);
    for (size_t i = 0; i < transitions.size(); i += batch) {
      v1::IngestRequest request;
      *request.mutable_session() = Ref(name);
      request.set_client_id("logger");
      request.set_sequence(++*last_seq);
      for (size_t j = i; j < std::min(transitions.size(), i + batch); ++j) {
        *request.add_transitions() = transitions[j];
      }
      EXPECT_TRUE(stream->Write(request));
    }
    stream->WritesDone();
    for (v1::IngestResponse ack; stream->Read(&ack);) {
    }
    const grpc::Status status = stream->Finish();
    EXPECT_TRUE(status.ok()) << name << ": " << status.error_message();
  }

  // Pendulum episodes through one Control stream as client "robot".
  void ControlValid(const std::string& name, int episodes, int steps, uint64_t* last_step) {
    const PendulumDynamics dynamics = *PendulumDynamics::Create({});
    grpc::ClientContext context;
    Prepare(&context);
    auto stream = stub_->Control(&context);
    for (int e = 0; e < episodes; ++e) {
      double state[2] = {M_PI, 0.0};
      v1::ControlRequest request = PendulumStartRequest(name, "robot", ++*last_step, state);
      v1::ControlResponse response;
      ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
      for (int k = 0; k < steps; ++k) {
        request = PendulumStepRequest(dynamics, ++*last_step, response.action(), state);
        request.set_truncated(k + 1 == steps);
        ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
      }
    }
    stream->WritesDone();
    const grpc::Status status = stream->Finish();
    EXPECT_TRUE(status.ok()) << name << ": " << status.error_message();
  }

  v1::Stats Stats(const std::string& name) {
    grpc::ClientContext context;
    Prepare(&context);
    v1::GetStatsRequest request;
    *request.mutable_session() = Ref(name);
    v1::Stats stats;
    const grpc::Status status = stub_->GetStats(&context, request, &stats);
    EXPECT_TRUE(status.ok()) << name << ": " << status.error_message();
    return stats;
  }

  std::string Predictions(const std::string& name) {
    grpc::ClientContext context;
    Prepare(&context);
    v1::PredictRequest request;
    *request.mutable_session() = Ref(name);
    for (int i = 0; i < 40; ++i) *request.add_queries() = GridQuery(i);
    v1::PredictResponse response;
    const grpc::Status status = stub_->Predict(&context, request, &response);
    EXPECT_TRUE(status.ok()) << name << ": " << status.error_message();
    return response.SerializeAsString();
  }

  Record Capture(const Frozen& f) {
    Record r;
    r.stats = Stats(f.name);
    r.predictions = Predictions(f.name);
    for (int i = 0; i < 5; ++i) {
      grpc::ClientContext context;
      Prepare(&context);
      v1::LeadInRequest request;
      *request.mutable_session() = Ref(f.name);
      request.add_target(-2 + i);
      request.add_target(3 - i);
      v1::LeadInResponse response;
      const grpc::Status status = stub_->LeadIn(&context, request, &response);
      EXPECT_TRUE(status.ok()) << f.name << ": " << status.error_message();
      r.lead_ins += response.SerializeAsString();
    }
    if (f.algorithm != v1::ALGORITHM_NONE) {
      for (int i = 0; i < 12; ++i) {
        grpc::ClientContext context;
        Prepare(&context);
        v1::ActRequest request;
        *request.mutable_session() = Ref(f.name);
        request.add_state(-3 + 0.5 * i);
        request.add_state(6 - i);
        v1::ActResponse response;
        const grpc::Status status = stub_->Act(&context, request, &response);
        EXPECT_TRUE(status.ok()) << f.name << ": " << status.error_message();
        r.actions += response.SerializeAsString();
      }
    }
    for (const char* client : {"robot", "logger", "nobody"}) {
      grpc::ClientContext context;
      Prepare(&context);
      v1::GetClientRequest request;
      *request.mutable_session() = Ref(f.name);
      request.set_client_id(client);
      v1::ClientState response;
      const grpc::Status status = stub_->GetClient(&context, request, &response);
      EXPECT_TRUE(status.ok()) << f.name << ": " << status.error_message();
      r.clients += response.ShortDebugString() + ";";
    }
    return r;
  }

  void ExpectSameRecord(const Frozen& f, const Record& now, bool restarted) {
    EXPECT_EQ(LearnedCounters(now.stats, !restarted), LearnedCounters(f.before.stats, !restarted))
        << f.name;
    EXPECT_TRUE(now.predictions == f.before.predictions) << f.name << ": Predict changed";
    EXPECT_TRUE(now.lead_ins == f.before.lead_ins) << f.name << ": LeadIn changed";
    EXPECT_TRUE(now.actions == f.before.actions) << f.name << ": greedy Act changed";
    if (!restarted) {
      EXPECT_EQ(now.clients, f.before.clients) << f.name;
    }
  }

  std::vector<v1::SessionChunk> Export(const std::string& name) {
    grpc::ClientContext context;
    Prepare(&context);
    v1::ExportSessionRequest request;
    *request.mutable_session() = Ref(name);
    auto reader = stub_->ExportSession(&context, request);
    std::vector<v1::SessionChunk> chunks;
    for (v1::SessionChunk chunk; reader->Read(&chunk);) chunks.push_back(chunk);
    const grpc::Status status = reader->Finish();
    EXPECT_TRUE(status.ok()) << name << ": " << status.error_message();
    return chunks;
  }

  std::vector<v1::Session> List() {
    grpc::ClientContext context;
    Prepare(&context);
    v1::ListSessionsResponse list;
    const grpc::Status status = stub_->ListSessions(&context, {}, &list);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return {list.sessions().begin(), list.sessions().end()};
  }

  // ---- The storm ----

  // A session reference for a request: any session, or one that is not there.
  v1::SessionRef AnyRef(Rng& r, bool frozen_allowed) {
    v1::SessionRef ref;
    const int kind = r.Int(0, 9);
    if (kind <= 2 && frozen_allowed) {
      const Frozen& f = frozen_[r.Int(0, static_cast<int>(frozen_.size()) - 1)];
      if (r.Chance(0.5)) {
        ref.set_name(f.name);
      } else {
        ref.set_id(f.id);
      }
    } else if (kind <= 5) {
      ref.set_name(r.Pick(scratch_names_));
    } else if (kind == 6) {
      ref.set_name(BadName(r));
    } else if (kind == 7) {
      ref.set_name(absl::StrCat("nope-", r.Int(0, 1000)));
    } else if (kind == 8) {
      ref.set_id(
          r.Pick<uint64_t>({0, 1000000, uint64_t{1} << 63, UINT64_MAX, (uint64_t{1} << 32) + 1}));
    }  // else: unset
    return ref;
  }

  void StormGetSession(Rng& r) {
    grpc::ClientContext context;
    Prepare(&context);
    v1::GetSessionRequest request;
    *request.mutable_session() = AnyRef(r, true);
    v1::Session response;
    const grpc::Status status = stub_->GetSession(&context, request, &response);
    ExpectSane(status, "GetSession " + request.ShortDebugString().substr(0, 200));
    if (request.session().ref_case() == v1::SessionRef::REF_NOT_SET) {
      ExpectError(status, grpc::StatusCode::INVALID_ARGUMENT, "session", "GetSession unset");
    }
  }

  void StormListSessions(Rng& r) {
    grpc::ClientContext context;
    Prepare(&context);
    v1::ListSessionsResponse response;
    const grpc::Status status = stub_->ListSessions(&context, {}, &response);
    ExpectSane(status, "ListSessions");
    EXPECT_TRUE(status.ok());
  }

  void StormDeleteSession(Rng& r) {
    grpc::ClientContext context;
    Prepare(&context);
    v1::DeleteSessionRequest request;
    *request.mutable_session() = AnyRef(r, /*frozen_allowed=*/false);
    v1::DeleteSessionResponse response;
    ExpectSane(stub_->DeleteSession(&context, request, &response),
               "DeleteSession " + request.ShortDebugString().substr(0, 200));
  }

  bool DeleteScratch(const std::string& name) {
    grpc::ClientContext context;
    Prepare(&context);
    v1::DeleteSessionRequest request;
    *request.mutable_session() = Ref(name);
    v1::DeleteSessionResponse response;
    const grpc::Status status = stub_->DeleteSession(&context, request, &response);
    ExpectSane(status, "DeleteSession " + name);
    return status.ok();
  }

  v1::SessionOptions GoodOptions(Rng& r) {
    v1::SessionOptions options = PendulumSession(r.Pick<v1::Algorithm>(
        {v1::ALGORITHM_NONE, v1::ALGORITHM_SARSA, v1::ALGORITHM_Q_LEARNING, v1::ALGORITHM_DYNA,
         v1::ALGORITHM_PRIORITIZED_SWEEPING, v1::ALGORITHM_LOOK_AHEAD_DYNA}));
    if (r.Chance(0.3)) options.mutable_model()->set_capacity(r.Int(5, 100));  // k = 5 at least
    if (r.Chance(0.3)) {  // no interval limits: planning takes every model answer
      options.mutable_model()->clear_interval_limit();
      options.mutable_model()->clear_reward_interval_limit();
    }
    return options;
  }

  void StormCreateSession(Rng& r) {
    v1::CreateSessionRequest request;
    std::string words, applied;
    const int kind = r.Int(0, 9);
    if (kind == 0) {  // a scratch session with good options
      request.set_name(r.Pick(scratch_names_));
      *request.mutable_options() = GoodOptions(r);
    } else {
      request.set_name(absl::StrCat("c-", ++created_));
      *request.mutable_options() = GoodOptions(r);
      const int mutations = r.Chance(0.6) ? 1 : r.Int(2, 4);
      for (int i = 0; i < mutations; ++i) {
        const int pick = r.Int(0, static_cast<int>(option_mutations_.size()) - 1);
        const OptionMutation& m = option_mutations_[pick];
        m.apply(r, request.mutable_options());
        absl::StrAppend(&applied, " ", pick);
        if (mutations == 1) words = m.field;
      }
      if (r.Chance(0.1)) {
        request.set_name(BadName(r));
        words = mutations == 1 ? "name" : "";
      } else if (r.Chance(0.05)) {
        request.set_name(frozen_[0].name);
        words = "";
      }
    }
    grpc::ClientContext context;
    Prepare(&context);
    v1::Session response;
    const grpc::Status status = stub_->CreateSession(&context, request, &response);
    const std::string call =
        absl::StrCat("CreateSession '", request.name().substr(0, 40), "' mutations", applied,
                     ", single-mutation field '", words, "'");
    ExpectSane(status, call);
    if (!words.empty()) ExpectError(status, grpc::StatusCode::INVALID_ARGUMENT, words, call);
    if (status.ok() && kind != 0) {
      EXPECT_TRUE(DeleteScratch(request.name())) << call;
    }
  }

  // Act on a state broken (or far away, or valid) at `ref`: INVALID_ARGUMENT naming the
  // field when the session is `known`; an answer is an action and its Q values.
  void QueryAct(Rng& r, const v1::SessionRef& ref, bool known, grpc::ClientContext* context) {
    v1::ActRequest request;
    *request.mutable_session() = ref;
    FillValid(r, request.mutable_state());
    request.set_explore(r.Chance(0.5));
    std::string words;
    if (r.Chance(0.7)) {
      words = BreakState(r, request.mutable_state(), "state");
    } else if (r.Chance(0.5)) {
      request.set_state(r.Int(0, kDim - 1), Huge(r));  // finite: a valid state far away
    }
    v1::ActResponse response;
    const grpc::Status status = stub_->Act(context, request, &response);
    ExpectSane(status, "Act " + words);
    if (known && !words.empty()) {
      ExpectError(status, grpc::StatusCode::INVALID_ARGUMENT, words, "Act");
    }
    if (status.ok()) {
      EXPECT_GE(response.action(), 0);
      EXPECT_LT(response.action(), kActions);
      EXPECT_EQ(response.q_values_size(), kActions);
    }
  }

  // Predict of 0 to 50 queries, one broken (or far away), or more queries than allowed, at
  // `ref`: INVALID_ARGUMENT naming the field when the session is `known`; one prediction a query.
  void QueryPredict(Rng& r, const v1::SessionRef& ref, bool known, grpc::ClientContext* context) {
    v1::PredictRequest request;
    *request.mutable_session() = ref;
    const int n = r.Pick<int>({0, 1, 5, 50});
    for (int i = 0; i < n; ++i) {
      v1::PredictQuery* q = request.add_queries();
      FillValid(r, q->mutable_state());
      q->set_action(r.Int(0, kActions - 1));
    }
    std::string words;
    if (n > 0 && r.Chance(0.7)) {
      const int i = r.Int(0, n - 1);
      v1::PredictQuery* q = request.mutable_queries(i);
      const std::string field = absl::StrCat("queries[", i, "]");
      if (r.Chance(0.6)) {
        words = BreakState(r, q->mutable_state(), field + ".state");
      } else {
        q->set_action(BadAction(r));
        words = field + ".action";
      }
    } else if (n > 0 && r.Chance(0.5)) {
      request.mutable_queries(0)->set_state(1, Huge(r));
    } else if (r.Chance(0.1)) {
      for (int i = 0; i < 10001; ++i) *request.add_queries() = v1::PredictQuery();
      words = "queries";
    }
    v1::PredictResponse response;
    const grpc::Status status = stub_->Predict(context, request, &response);
    ExpectSane(status, "Predict " + words);
    if (known && !words.empty()) {
      ExpectError(status, grpc::StatusCode::INVALID_ARGUMENT, words, "Predict");
    }
    if (status.ok()) {
      EXPECT_EQ(response.predictions_size(), request.queries_size());
    }
  }

  // LeadIn to a target broken (or far away, or valid) at `ref`: INVALID_ARGUMENT naming the
  // field when the session is `known`; an answer has a lead-in for each action.
  void QueryLeadIn(Rng& r, const v1::SessionRef& ref, bool known, grpc::ClientContext* context) {
    v1::LeadInRequest request;
    *request.mutable_session() = ref;
    FillValid(r, request.mutable_target());
    std::string words;
    if (r.Chance(0.7)) {
      words = BreakState(r, request.mutable_target(), "target");
    } else if (r.Chance(0.5)) {
      request.set_target(0, Huge(r));
    }
    v1::LeadInResponse response;
    const grpc::Status status = stub_->LeadIn(context, request, &response);
    ExpectSane(status, "LeadIn " + words);
    if (known && !words.empty()) {
      ExpectError(status, grpc::StatusCode::INVALID_ARGUMENT, words, "LeadIn");
    }
    if (status.ok()) {
      EXPECT_EQ(response.lead_ins_size(), kActions);
    }
  }

  // GetStats of any reference, sane.
  void QueryStats(Rng& r, grpc::ClientContext* context) {
    v1::GetStatsRequest request;
    *request.mutable_session() = AnyRef(r, true);
    v1::Stats response;
    ExpectSane(stub_->GetStats(context, request, &response), "GetStats");
  }

  // GetClient at `ref` of a client id good or bad: INVALID_ARGUMENT naming client_id for a
  // bad one when the session is `known`.
  void QueryClient(Rng& r, const v1::SessionRef& ref, bool known, grpc::ClientContext* context) {
    v1::GetClientRequest request;
    *request.mutable_session() = ref;
    request.set_client_id(r.Pick<std::string>(
        {"robot", "logger", "", std::string(129, 'c'), std::string(128, 'c'), "caf\xc3\xa9"}));
    v1::ClientState response;
    const grpc::Status status = stub_->GetClient(context, request, &response);
    ExpectSane(status, "GetClient");
    if (known && (request.client_id().empty() || request.client_id().size() > 128)) {
      ExpectError(status, grpc::StatusCode::INVALID_ARGUMENT, "client_id", "GetClient");
    }
  }

  // Act, Predict, LeadIn, GetStats, GetClient: reads, of any session, with broken fields.
  void StormQuery(Rng& r) {
    v1::SessionRef ref = r.Chance(0.85)
                             ? Ref(frozen_[r.Int(0, static_cast<int>(frozen_.size()) - 1)].name)
                             : AnyRef(r, true);
    const bool known = ref.ref_case() == v1::SessionRef::kName &&
                       std::any_of(frozen_.begin(), frozen_.end(),
                                   [&](const Frozen& f) { return f.name == ref.name(); });
    grpc::ClientContext context;
    Prepare(&context);
    switch (r.Int(0, 4)) {
      case 0:
        return QueryAct(r, ref, known, &context);
      case 1:
        return QueryPredict(r, ref, known, &context);
      case 2:
        return QueryLeadIn(r, ref, known, &context);
      case 3:
        return QueryStats(r, &context);
      default:
        return QueryClient(r, ref, known, &context);
    }
  }

  // A Control request of a pendulum loop, valid whatever its step number.
  v1::ControlRequest ValidControl(Rng& r, uint64_t step) {
    v1::ControlRequest request;
    request.set_step(step);
    FillValid(r, request.mutable_state());
    if (r.Chance(0.3)) {
      request.set_episode_start(true);
    } else {
      FillValid(r, request.mutable_previous_state());
      request.set_previous_action(r.Int(0, kActions - 1));
      request.set_reward(r.Uniform(-60, 0));
      const int end = r.Int(0, 9);
      request.set_terminal(end == 0);
      request.set_truncated(end == 1);
    }
    return request;
  }

  // Breaks a Control request so that it must fail; returns the words of the error.
  std::string BreakControl(Rng& r, v1::ControlRequest* request) {
    switch (r.Int(0, 6)) {
      case 0:
        return BreakState(r, request->mutable_state(), "state");
      case 1:
        request->set_step(0);
        return "step";
      case 2:
        request->set_episode_start(true);
        request->set_terminal(r.Chance(0.5));
        request->set_truncated(!request->terminal());
        return "episode_start";
      case 3:
        request->set_episode_start(false);
        FillValid(r, request->mutable_previous_state());
        request->set_terminal(true);
        request->set_truncated(true);
        return "terminal and truncated";
      case 4:
        request->set_episode_start(false);
        request->set_terminal(false);
        request->set_truncated(false);
        request->set_previous_action(0);
        return BreakState(r, request->mutable_previous_state(), "previous_state");
      case 5:
        request->set_episode_start(false);
        request->set_terminal(false);
        request->set_truncated(false);
        FillValid(r, request->mutable_previous_state());
        request->set_previous_action(BadAction(r));
        return "previous_action";
      default:
        request->set_episode_start(false);
        request->set_terminal(false);
        request->set_truncated(false);
        FillValid(r, request->mutable_previous_state());
        request->set_previous_action(0);
        request->set_reward(NonFinite(r));
        return "reward";
    }
  }

  // A message of client "robot" to frozen session `f`: a resend of one of its steps (`resend`
  // set) or a message that must fail, whose error names `words`.
  v1::ControlRequest FrozenControlMessage(Rng& r, const Frozen& f, bool* resend,
                                          std::string* words) {
    if (f.robot_last > 0 && f.algorithm != v1::ALGORITHM_NONE && r.Chance(0.6)) {
      *resend = true;
      return ValidControl(r, static_cast<uint64_t>(r.Int(1, static_cast<int>(f.robot_last))));
    }
    v1::ControlRequest request = ValidControl(r, r.Int(1, 100000));
    *words = BreakControl(r, &request);
    return request;
  }

  // A message to a scratch session, step `*next_step` on: mostly the next step, or a step
  // back (a resend), one far away in its values, or a broken one.
  v1::ControlRequest ScratchControlMessage(Rng& r, uint64_t* next_step) {
    const int kind = r.Int(0, 9);
    if (kind <= 4) return ValidControl(r, (*next_step)++);
    if (kind == 5) {
      return ValidControl(r, *next_step > 3 ? *next_step - 3 : 1);  // backwards: a resend
    }
    if (kind == 6) {
      v1::ControlRequest request = ValidControl(r, (*next_step)++);
      request.set_state(r.Int(0, kDim - 1), Huge(r));
      if (!request.episode_start()) request.set_previous_state(0, Huge(r));
      if (r.Chance(0.5)) request.set_reward(r.Pick<double>({DBL_MAX, -DBL_MAX, -1e300}));
      return request;
    }
    v1::ControlRequest request = ValidControl(r, *next_step);
    BreakControl(r, &request);
    return request;
  }

  // Frozen session `f` answered `request`: only a resend may be answered (`may_answer`), as it
  // was, with the session's durable step unchanged. `words`: what the message broke.
  void ExpectAFrozenAnswer(const Frozen& f, const v1::ControlRequest& request,
                           const v1::ControlResponse& response, bool may_answer,
                           const std::string& words) {
    EXPECT_TRUE(may_answer) << "Control to frozen " << f.name
                            << " answered a message that must fail (" << words
                            << "): " << request.ShortDebugString().substr(0, 300);
    EXPECT_EQ(response.step(), request.step());
    EXPECT_GE(response.action(), -1);
    EXPECT_LT(response.action(), kActions);
    EXPECT_EQ(response.durable_step(), f.robot_last);
  }

  // A Control stream to a frozen session, not cancelled, finished with `status`: ended by the
  // server (`ended`), the message that must fail did, naming `words`; otherwise OK.
  void ExpectAFrozenStreamEnd(const grpc::Status& status, const std::string& call, bool ended,
                              const std::string& words) {
    if (ended) {
      EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
          << call << ": " << status.error_message();
      EXPECT_THAT(status.error_message(), HasSubstr(words)) << call;
    } else {
      EXPECT_TRUE(status.ok()) << call << ": " << status.error_message();
    }
  }

  // A Control stream. To a frozen session (as its client "robot") every message is a resend or
  // must fail, and the answers are checked exactly; to the others, anything goes.
  void StormControl(Rng& r) {
    const bool to_frozen = r.Chance(0.5);
    Frozen* f = to_frozen ? &frozen_[r.Int(0, static_cast<int>(frozen_.size()) - 1)] : nullptr;
    const std::string scratch = r.Pick(scratch_names_);
    grpc::ClientContext context;
    Prepare(&context);
    auto stream = stub_->Control(&context);
    const int messages = r.Int(0, 8);
    const int cancel_at = r.Chance(0.15) ? r.Int(0, messages) : -1;
    int delete_at = !to_frozen && r.Chance(0.2) ? r.Int(1, std::max(1, messages)) : -1;
    bool deleted = false, cancelled = false, ended = false;
    std::string client = to_frozen || r.Chance(0.8) ? "robot" : r.Pick<std::string>({"r2", "r3"});
    std::string expected_first_error, last_words, transcript;
    v1::SessionRef first_ref = to_frozen ? Ref(f->name) : Ref(scratch);
    if (!to_frozen && r.Chance(0.2)) {
      first_ref = AnyRef(r, /*frozen_allowed=*/false);
      delete_at = -1;  // the stream may be on another session
    }
    if (to_frozen && r.Chance(0.1)) {
      client = r.Pick<std::string>({"", std::string(129, 'q')});
      expected_first_error = "client_id";
    }
    uint64_t next_step = r.Pick<uint64_t>({1, 50, 1000, uint64_t{1} << 40});
    for (int m = 0; m < messages && !ended; ++m) {
      if (m == cancel_at) {
        context.TryCancel();
        cancelled = true;
      }
      if (m == delete_at) deleted = DeleteScratch(scratch) || deleted;
      std::string words;
      bool resend = false;
      v1::ControlRequest request = to_frozen ? FrozenControlMessage(r, *f, &resend, &words)
                                             : ScratchControlMessage(r, &next_step);
      if (m == 0) {
        *request.mutable_session() = first_ref;
        request.set_client_id(client);
        if (to_frozen && client == "robot" && f->robot_cancelled) request.set_take_over(true);
      } else if (r.Chance(0.2)) {
        *request.mutable_session() = AnyRef(r, true);  // ignored after the first message
        request.set_client_id(r.Chance(0.5) ? "other" : "");
      }
      last_words = words;
      absl::StrAppend(&transcript, "\n  ", request.ShortDebugString().substr(0, 400));
      v1::ControlResponse response;
      const bool answered = stream->Write(request) && stream->Read(&response);
      if (!answered) {
        ended = true;
        break;
      }
      if (to_frozen && !cancelled) {
        ExpectAFrozenAnswer(*f, request, response, resend && expected_first_error.empty(), words);
      }
      if (!to_frozen && deleted && !cancelled) {
        ADD_FAILURE() << "Control answered step " << request.step() << " of deleted " << scratch;
      }
      if (to_frozen && !words.empty()) break;
    }
    if (!ended && !cancelled) stream->WritesDone();
    const grpc::Status status = stream->Finish();
    if (to_frozen && client == "robot" && messages > 0) f->robot_cancelled = cancelled;
    const std::string call =
        absl::StrCat("Control to ", to_frozen ? f->name : scratch, " (messages ", messages,
                     ", cancel_at ", cancel_at, ", delete_at ", delete_at, "):", transcript);
    ExpectSane(status, call, cancelled);
    if (to_frozen && !cancelled) {
      ExpectAFrozenStreamEnd(status, call, ended,
                             expected_first_error.empty() ? last_words : expected_first_error);
    }
    if (!to_frozen && deleted && !cancelled && messages > 0) {
      // A stream on a deleted session ends NOT_FOUND (INVALID_ARGUMENT if its message was bad
      // as well: requests are checked before the session is).
      EXPECT_TRUE(status.error_code() == grpc::StatusCode::NOT_FOUND ||
                  status.error_code() == grpc::StatusCode::INVALID_ARGUMENT)
          << call << ": " << CodeName(status.error_code()) << ": " << status.error_message();
    }
  }

  // Breaks batch `b` of a stream to frozen session `f` so that it must fail: a transition, the
  // sequence, the client id, or the session (missing on the first batch, another one after).
  // The words its error must name.
  std::string BreakFrozenBatch(Rng& r, const Frozen& f, int b, v1::IngestRequest* request) {
    const int kind = r.Int(0, 5);
    request->set_sequence(r.Int(1, 100000));
    if (kind <= 2) {
      if (request->transitions_size() == 0) *request->add_transitions() = ValidTransition(r);
      const int i = r.Int(0, request->transitions_size() - 1);
      return BreakTransition(r, request->mutable_transitions(i),
                             absl::StrCat("transitions[", i, "]"));
    }
    if (kind == 3) {
      request->set_sequence(0);
      return "sequence";
    }
    if (kind == 4) {
      request->set_client_id(r.Pick<std::string>({"", std::string(129, 'l')}));
      return "client_id";
    }
    if (b == 0) {
      request->clear_session();
    } else {  // switching session mid-stream
      *request->mutable_session() = Ref(frozen_[(&f - frozen_.data() + 1) % frozen_.size()].name);
    }
    return "session";
  }

  // Numbers a batch to a scratch session `*next_seq` and varies it: a sequence back (a resend),
  // values far away, a broken transition, another session (true: the stream switched) or a
  // client id good or bad; mostly nothing.
  bool VaryScratchBatch(Rng& r, uint64_t* next_seq, v1::IngestRequest* request) {
    const int kind = r.Int(0, 9);
    request->set_sequence((*next_seq)++);
    if (kind == 0) {
      request->set_sequence(*next_seq > 3 ? *next_seq - 3 : 1);
    } else if (kind == 1 && request->transitions_size() > 0) {
      request->mutable_transitions(0)->set_state(0, Huge(r));
      request->mutable_transitions(0)->set_next_state(1, Huge(r));
      request->mutable_transitions(0)->set_reward(r.Pick<double>({DBL_MAX, -1e300, 4.9e-324}));
    } else if (kind == 2) {
      if (request->transitions_size() == 0) *request->add_transitions() = ValidTransition(r);
      BreakTransition(r, request->mutable_transitions(0), "transitions[0]");
    } else if (kind == 3) {
      *request->mutable_session() = AnyRef(r, /*frozen_allowed=*/false);
      return true;
    } else if (kind == 4) {
      request->set_client_id(r.Pick<std::string>({"", "l2", std::string(129, 'l')}));
    }
    return false;
  }

  // An Ingest stream; to a frozen session (as "logger") every batch is a resend or must fail.
  void StormIngest(Rng& r) {
    const bool to_frozen = r.Chance(0.5);
    Frozen* f = to_frozen ? &frozen_[r.Int(0, static_cast<int>(frozen_.size()) - 1)] : nullptr;
    const std::string scratch = r.Pick(scratch_names_);
    const std::string target = to_frozen ? f->name : scratch;
    grpc::ClientContext context;
    Prepare(&context);
    auto stream = stub_->Ingest(&context);
    const int batches = r.Int(0, 6);
    const int cancel_at = r.Chance(0.1) ? r.Int(0, batches) : -1;
    const int delete_at = !to_frozen && r.Chance(0.2) ? r.Int(1, std::max(1, batches)) : -1;
    bool cancelled = false, deleted_before_a_batch = false, write_failed = false, switched = false;
    int bad_at = -1, resends = 0;
    std::string words, transcript;
    uint64_t next_seq = r.Pick<uint64_t>({1, 100, uint64_t{1} << 40});
    for (int b = 0; b < batches && !write_failed; ++b) {
      if (b == cancel_at) {
        context.TryCancel();
        cancelled = true;
      }
      if (b == delete_at && DeleteScratch(scratch)) deleted_before_a_batch = true;
      v1::IngestRequest request;
      *request.mutable_session() = Ref(target);
      request.set_client_id("logger");
      if (b == 0 && to_frozen && f->logger_cancelled) request.set_take_over(true);
      const int n = r.Pick<int>({0, 1, 3, 20});
      for (int i = 0; i < n; ++i) *request.add_transitions() = ValidTransition(r);
      if (to_frozen) {
        if (f->logger_last > 0 && r.Chance(0.6)) {
          request.set_sequence(r.Int(1, static_cast<int>(f->logger_last)));
          ++resends;
        } else {
          bad_at = b;
          words = BreakFrozenBatch(r, *f, b, &request);
        }
      } else {
        switched = VaryScratchBatch(r, &next_seq, &request) || switched;
      }
      absl::StrAppend(&transcript, "\n  ", request.ShortDebugString().substr(0, 400));
      if (!stream->Write(request)) write_failed = true;
      if (to_frozen && bad_at >= 0) break;
      if (!to_frozen && r.Chance(0.1)) break;  // half-close early
    }
    if (!cancelled && !write_failed) stream->WritesDone();
    int acks = 0;
    for (v1::IngestResponse ack; stream->Read(&ack);) {
      ++acks;
      if (to_frozen) {
        EXPECT_EQ(ack.stored(), 0u) << target << ": a resend or a bad batch stored";
      }
    }
    const grpc::Status status = stream->Finish();
    if (to_frozen && batches > 0) f->logger_cancelled = cancelled;
    const std::string call =
        absl::StrCat("Ingest to ", target, " (batches ", batches, ", bad_at ", bad_at, " '", words,
                     "', cancel_at ", cancel_at, ", delete_at ", delete_at, "):", transcript);
    ExpectSane(status, call, cancelled);
    if (to_frozen && !cancelled) {
      if (bad_at < 0) {
        EXPECT_TRUE(status.ok()) << call << ": " << status.error_message();
        EXPECT_EQ(acks, resends) << call;
      } else {
        ExpectError(status, grpc::StatusCode::INVALID_ARGUMENT, words, call);
        EXPECT_LE(acks, bad_at) << call;
      }
    }
    if (deleted_before_a_batch && !cancelled && !switched && !racing_) {
      // The batches after the delete name a session that is gone: NOT_FOUND (or the error of a
      // bad batch), not a complaint that the stream switched sessions.
      EXPECT_FALSE(status.ok()) << call;
      EXPECT_THAT(status.error_message(), ::testing::Not(HasSubstr("first batch only")))
          << call << ": " << CodeName(status.error_code());
    }
  }

  void StormSnapshots(Rng& r) {
    grpc::ClientContext context;
    Prepare(&context);
    const std::vector<std::string> names = {"snap-0", "snap-1", "snap-2", "keep"};
    switch (r.Int(0, 4)) {
      case 0: {
        v1::CreateSnapshotRequest request;
        *request.mutable_session() = AnyRef(r, true);
        request.set_name(r.Chance(0.7) ? r.Pick(names) : BadName(r));
        v1::Snapshot response;
        const grpc::Status status = stub_->CreateSnapshot(&context, request, &response);
        ExpectSane(status, "CreateSnapshot");
        if (status.ok()) snapshots_.insert(request.name());
        return;
      }
      case 1: {
        v1::ListSnapshotsResponse response;
        const grpc::Status status = stub_->ListSnapshots(&context, {}, &response);
        ExpectSane(status, "ListSnapshots");
        EXPECT_TRUE(status.ok());
        return;
      }
      case 2: {
        v1::DeleteSnapshotRequest request;
        request.set_snapshot(r.Chance(0.6) ? r.Pick(names) : BadName(r));
        if (request.snapshot() == "keep") request.set_snapshot("snap-0");
        v1::DeleteSnapshotResponse response;
        const grpc::Status status = stub_->DeleteSnapshot(&context, request, &response);
        ExpectSane(status, "DeleteSnapshot");
        if (status.ok()) snapshots_.erase(request.snapshot());
        return;
      }
      default: {
        v1::RestoreSnapshotRequest request;
        const bool real = r.Chance(0.6);
        request.set_snapshot(real ? r.Pick(names) : r.Chance(0.5) ? BadName(r) : "snap-none");
        const int target = r.Int(0, 5);
        std::string words;
        if (target <= 1) {
          request.set_new_session(r.Pick(scratch_names_));
        } else if (target == 2) {
          request.set_new_session(r.Chance(0.5) ? BadName(r) : frozen_[0].name);
        } else if (target == 3) {
          *request.mutable_replace() = Ref(r.Pick(scratch_names_));
        } else if (target == 4) {
          // A frozen session only with a snapshot that is not there: it must stay as it is.
          const Frozen& f = frozen_[r.Int(0, static_cast<int>(frozen_.size()) - 1)];
          *request.mutable_replace() = Ref(f.name);
          request.set_snapshot(r.Chance(0.5) ? "snap-none" : "");
          words = request.snapshot().empty() ? "snapshot" : "snap-none";
        }  // else: no target
        v1::Session response;
        const grpc::Status status = stub_->RestoreSnapshot(&context, request, &response);
        ExpectSane(status, "RestoreSnapshot " + request.ShortDebugString().substr(0, 200));
        if (!words.empty()) {
          ExpectError(status,
                      words == "snapshot" ? grpc::StatusCode::INVALID_ARGUMENT
                                          : grpc::StatusCode::NOT_FOUND,
                      words, "RestoreSnapshot to a frozen session");
        }
        return;
      }
    }
  }

  // A string field that is not UTF-8 makes the request unparsable as proto3: gRPC refuses it
  // before the service sees it (1.51 answers UNIMPLEMENTED without a message, out of dynamemd's
  // hands), so only "not OK, and the daemon lives on" is asked here.
  void StormNonUtf8(Rng& r) {
    if (++non_utf8_calls_ > 20) return;  // each logs protobuf errors on both sides
    const std::string name = r.Pick<std::string>({"\xff", "not\xfe\xffutf8", "\xc3"});
    grpc::Status status;
    grpc::ClientContext context;
    Prepare(&context);
    if (r.Chance(0.5)) {
      v1::GetSessionRequest request;
      *request.mutable_session() = Ref(name);
      v1::Session response;
      status = stub_->GetSession(&context, request, &response);
    } else {
      v1::CreateSessionRequest request;
      request.set_name(name);
      *request.mutable_options() = PendulumSession(v1::ALGORITHM_NONE);
      v1::Session response;
      status = stub_->CreateSession(&context, request, &response);
    }
    {
      absl::MutexLock lock(&counts_mu_);
      ++calls_;
    }
    EXPECT_FALSE(status.ok());
    EXPECT_NE(status.error_code(), grpc::StatusCode::UNAVAILABLE) << LogTail();
  }

  // The race phase's writer of scratch sessions: creates, deletes and replaces them under the
  // other threads' streams and queries (snapshot "keep" only: the snapshot set stays as it is).
  void RaceAdmin(Rng& r) {
    const std::string name = r.Pick(scratch_names_);
    grpc::ClientContext context;
    Prepare(&context);
    switch (r.Int(0, 4)) {
      case 0: {
        v1::CreateSessionRequest request;
        request.set_name(name);
        *request.mutable_options() = GoodOptions(r);
        v1::Session response;
        ExpectSane(stub_->CreateSession(&context, request, &response), "race CreateSession");
        return;
      }
      case 1:
        DeleteScratch(name);
        return;
      case 2: {
        v1::RestoreSnapshotRequest request;
        request.set_snapshot("keep");
        if (r.Chance(0.5)) {
          request.set_new_session(name);
        } else {
          *request.mutable_replace() = Ref(name);
        }
        v1::Session response;
        ExpectSane(stub_->RestoreSnapshot(&context, request, &response), "race RestoreSnapshot");
        return;
      }
      case 3:
        StormExport(r);
        return;
      default:
        StormImport(r);
        return;
    }
  }

  void StormExport(Rng& r) {
    grpc::ClientContext context;
    Prepare(&context);
    v1::ExportSessionRequest request;
    *request.mutable_session() = AnyRef(r, true);
    auto reader = stub_->ExportSession(&context, request);
    const bool cancel = r.Chance(0.3);
    int chunks = 0;
    for (v1::SessionChunk chunk; reader->Read(&chunk);) {
      if (++chunks == 1) {
        EXPECT_TRUE(chunk.has_header());
      }
      if (cancel) {
        context.TryCancel();
        break;
      }
    }
    // Racing, the session may be replaced or deleted under the export, which then ends ABORTED.
    ExpectSane(reader->Finish(), "ExportSession", cancel, /*may_abort=*/racing_);
  }

  // Breaks the chunks of an export in the way `kind` (0 to 11) says: the header missing,
  // repeated or wrong, a transition broken, the options mutated, the agent's state cut, flipped
  // or padded with junk, nothing at all, or (10, 11) nothing changed. The words the error must
  // name, "" when the import may succeed.
  std::string BreakImport(Rng& r, int kind, std::vector<v1::SessionChunk>* chunks) {
    v1::SessionHeader* header = (*chunks)[0].mutable_header();
    switch (kind) {
      case 0:
        chunks->erase(chunks->begin());
        return "header";
      case 1:
        chunks->insert(chunks->begin() + 1, (*chunks)[0]);
        return "chunk 1";
      case 2:
        header->set_format_version(r.Pick<uint32_t>({0, 2, UINT32_MAX}));
        return "format_version";
      case 3:
        header->set_logged_transitions(header->logged_transitions() +
                                       r.Pick<uint64_t>({1, UINT64_MAX}));
        return "logged_transitions";
      case 4: {
        v1::TransitionBatch* batch = (*chunks)[1].mutable_transitions();
        const int i = r.Int(0, batch->transitions_size() - 1);
        BreakTransition(r, batch->mutable_transitions(i), "t");
        return "import";
      }
      case 5: {
        const OptionMutation& m = r.Pick(option_mutations_);
        m.apply(r, header->mutable_options());
        break;
      }
      case 6:  // the agent's state cut short
        header->set_agent_state(header->agent_state().substr(
            0, r.Int(0, static_cast<int>(header->agent_state().size()))));
        break;
      case 7:
        if (!header->agent_state().empty()) {  // one byte flipped
          std::string state = header->agent_state();
          const int at = r.Chance(0.5) ? r.Int(0, std::min<int>(64, state.size() - 1))
                                       : r.Int(0, static_cast<int>(state.size()) - 1);
          state[at] = static_cast<char>(state[at] ^ (1 << r.Int(0, 7)));
          header->set_agent_state(state);
        }
        break;
      case 8: {  // junk
        std::string junk(r.Int(0, 64), '\0');
        for (char& c : junk) c = static_cast<char>(r.Int(0, 255));
        header->set_agent_state(r.Chance(0.5) ? junk : header->agent_state() + junk);
        break;
      }
      case 9:
        chunks->clear();
        return "header";
      default:
        break;  // as exported, under another name: may be OK
    }
    return "";
  }

  void StormImport(Rng& r) {
    std::vector<v1::SessionChunk> chunks = r.Chance(0.5) ? export_model_ : export_agent_;
    // Edited below: the fields' checks are under test, not the checksums.
    for (v1::SessionChunk& chunk : chunks) chunk.clear_checksum();
    chunks[0].mutable_header()->set_name(r.Chance(0.8) ? r.Pick(scratch_names_) : BadName(r));
    const int kind = r.Int(0, 11);
    const std::string words = BreakImport(r, kind, &chunks);
    const bool cancel = r.Chance(0.1);
    const std::string import_name =
        !chunks.empty() && chunks[0].has_header() ? chunks[0].header().name() : "";
    bool existed = false;
    if (cancel && !import_name.empty()) {
      grpc::ClientContext get_context;
      Prepare(&get_context);
      v1::GetSessionRequest get;
      *get.mutable_session() = Ref(import_name);
      v1::Session session;
      existed = stub_->GetSession(&get_context, get, &session).ok();
    }
    grpc::ClientContext context;
    Prepare(&context);
    v1::Session response;
    auto writer = stub_->ImportSession(&context, &response);
    for (const v1::SessionChunk& chunk : chunks) {
      if (!writer->Write(chunk)) break;
    }
    if (cancel) {
      context.TryCancel();
    } else {
      writer->WritesDone();
    }
    const grpc::Status status = writer->Finish();
    const std::string call =
        absl::StrCat("ImportSession kind ", kind, " as '",
                     chunks.empty()           ? ""
                     : chunks[0].has_header() ? chunks[0].header().name().substr(0, 40)
                                              : "",
                     "'");
    ExpectSane(status, call, cancel);
    if (cancel && !existed && !import_name.empty() && !racing_) {
      // Cancelled, never half-closed: the import did not happen.
      grpc::ClientContext get_context;
      Prepare(&get_context);
      v1::GetSessionRequest get;
      *get.mutable_session() = Ref(import_name);
      v1::Session session;
      EXPECT_FALSE(stub_->GetSession(&get_context, get, &session).ok())
          << call << ": a cancelled import created its session (status "
          << CodeName(status.error_code()) << ")";
    }
    if (!words.empty() && !cancel && status.error_code() != grpc::StatusCode::ALREADY_EXISTS) {
      ExpectError(status, grpc::StatusCode::INVALID_ARGUMENT, "", call);
    }
  }

  // The frozen sessions: every algorithm, with and without agent, FIFO capacity, no limits;
  // each gets valid data (seeded from `seed`), then its record is captured. A snapshot of f-ps
  // and exports of f-model and f-q are kept for the storm to use.
  void CreateFrozenSessions(uint64_t seed) {
    v1::SessionOptions no_limits = PendulumSession(v1::ALGORITHM_DYNA);
    no_limits.mutable_model()->clear_interval_limit();
    no_limits.mutable_model()->clear_reward_interval_limit();
    v1::SessionOptions fifo = PendulumSession(v1::ALGORITHM_LOOK_AHEAD_DYNA);
    fifo.mutable_model()->set_capacity(150);
    const std::vector<std::pair<std::string, v1::SessionOptions>> sessions = {
        {"f-sarsa", PendulumSession(v1::ALGORITHM_SARSA)},
        {"f-q", PendulumSession(v1::ALGORITHM_Q_LEARNING)},
        {"f-ps", PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING)},
        {"f-model", PendulumSession(v1::ALGORITHM_NONE)},
        {"f-fifo", fifo},
        {"f-nolimit", no_limits},
    };
    uint64_t data_seed = seed;
    for (const auto& [name, options] : sessions) {
      Frozen f;
      f.name = name;
      f.algorithm = options.agent().algorithm();
      f.id = Create(name, options).id();
      IngestValid(name, PendulumTransitions(300, ++data_seed), 50, &f.logger_last);
      if (f.algorithm != v1::ALGORITHM_NONE) ControlValid(name, 2, 25, &f.robot_last);
      frozen_.push_back(std::move(f));
    }
    ASSERT_FALSE(HasFailure());
    EXPECT_EQ(Stats("f-fifo").memory_samples(), 150u);
    {
      grpc::ClientContext context;
      v1::CreateSnapshotRequest request;
      *request.mutable_session() = Ref("f-ps");
      request.set_name("keep");
      v1::Snapshot snapshot;
      ASSERT_TRUE(stub_->CreateSnapshot(&context, request, &snapshot).ok());
      snapshots_.insert("keep");
    }
    export_model_ = Export("f-model");
    export_agent_ = Export("f-q");
    ASSERT_GE(export_model_.size(), 2u);
    ASSERT_GE(export_agent_.size(), 2u);
    for (Frozen& f : frozen_) f.before = Capture(f);
  }

  // `iterations` requests of every kind, one after another, drawn from `seed`; stops at the
  // first failure.
  void RunStorm(uint64_t seed, uint64_t iterations) {
    Rng storm(seed);
    const std::vector<std::pair<const char*, std::function<void(Rng&)>>> ops = {
        {"GetSession", [this](Rng& r) { StormGetSession(r); }},
        {"ListSessions", [this](Rng& r) { StormListSessions(r); }},
        {"DeleteSession", [this](Rng& r) { StormDeleteSession(r); }},
        {"CreateSession", [this](Rng& r) { StormCreateSession(r); }},
        {"CreateSession", [this](Rng& r) { StormCreateSession(r); }},
        {"Query", [this](Rng& r) { StormQuery(r); }},
        {"Query", [this](Rng& r) { StormQuery(r); }},
        {"Query", [this](Rng& r) { StormQuery(r); }},
        {"Control", [this](Rng& r) { StormControl(r); }},
        {"Control", [this](Rng& r) { StormControl(r); }},
        {"Control", [this](Rng& r) { StormControl(r); }},
        {"Ingest", [this](Rng& r) { StormIngest(r); }},
        {"Ingest", [this](Rng& r) { StormIngest(r); }},
        {"Ingest", [this](Rng& r) { StormIngest(r); }},
        {"Snapshots", [this](Rng& r) { StormSnapshots(r); }},
        {"Snapshots", [this](Rng& r) { StormSnapshots(r); }},
        {"Export", [this](Rng& r) { StormExport(r); }},
        {"Import", [this](Rng& r) { StormImport(r); }},
        {"NonUtf8", [this](Rng& r) { StormNonUtf8(r); }},
    };
    for (uint64_t i = 0; i < iterations && !HasFailure(); ++i) {
      const auto [name, op] = storm.Pick(ops);
      SCOPED_TRACE(absl::StrCat("iteration ", i, ": ", name));
      op(storm);
    }
  }

  // Races: streams, queries and imports while another thread deletes, recreates and replaces
  // the scratch sessions (the frozen ones still get only requests that must fail); a tenth of
  // `iterations` rounds a thread, 20 at least.
  void RunRaces(uint64_t seed, uint64_t iterations) {
    const uint64_t rounds = std::max<uint64_t>(iterations / 10, 20);
    const std::vector<std::function<void(Rng&)>> kinds = {
        [this](Rng& r) { StormControl(r); }, [this](Rng& r) { StormIngest(r); },
        [this](Rng& r) { StormQuery(r); }, [this](Rng& r) { RaceAdmin(r); }};
    racing_ = true;
    std::vector<std::thread> threads;
    for (size_t t = 0; t < kinds.size(); ++t) {
      threads.emplace_back([&, t] {
        SCOPED_TRACE(absl::StrCat("race thread ", t));
        Rng rng(seed * 1000003 + t);
        for (uint64_t i = 0; i < rounds && !HasFailure(); ++i) kinds[t](rng);
      });
    }
    for (std::thread& t : threads) t.join();
    racing_ = false;
  }

  // The calls, errors and codes of the storm, with the first message of each code.
  void PrintCounts() {
    absl::MutexLock lock(&counts_mu_);
    std::cout << "storm: " << calls_ << " calls, " << errors_ << " errors:";
    for (const auto& [code, n] : codes_) std::cout << " " << code << " " << n;
    std::cout << std::endl;
    for (const auto& [code, message] : examples_)
      std::cout << "  " << code << ": " << message << "\n";
  }

  // What a session answers, to compare across a restart.
  struct Reads {
    std::string counters, predictions;
    ExportedLog memory;
  };
  // The reads of every listed session, by name.
  std::map<std::string, Reads> ReadEverySession() {
    std::map<std::string, Reads> reads;
    for (const v1::Session& s : List()) {
      Reads& r = reads[s.name()];
      r.counters = LearnedCounters(Stats(s.name()), false);
      r.memory = ExportedMemory(Export(s.name()));
      // Over samples of any size too: the model a restart replays from the log is the live one.
      r.predictions = Predictions(s.name());
    }
    return reads;
  }

  // Every listed session answers as `before` holds it, and none is missing or new.
  void ExpectEverySessionAsRead(const std::map<std::string, Reads>& before) {
    size_t listed = 0;
    for (const v1::Session& s : List()) {
      const auto it = before.find(s.name());
      if (it == before.end()) {
        ADD_FAILURE() << s.name() << " appeared across the restart";
        continue;
      }
      ++listed;
      const Reads& was = it->second;
      EXPECT_EQ(LearnedCounters(Stats(s.name()), false), was.counters)
          << s.name() << ": the counters changed across the restart";
      // The log (what Export streams), transition by transition, as it was; the shutdown's
      // checkpoint compacts a capacity-bounded one to what its memory still holds.
      const ExportedLog now = ExportedMemory(Export(s.name()));
      EXPECT_TRUE(SameLogOrItsEnd(was.memory, now))
          << s.name() << ": the exported memory changed across the restart";
      EXPECT_GE(now.rows.size(), Stats(s.name()).memory_samples()) << s.name();
      if (s.options().model().capacity() == 0) {
        EXPECT_EQ(now.rows.size(), was.memory.rows.size())
            << s.name() << ": an unbounded log shrank";
      }
      const std::string predictions = Predictions(s.name());
      EXPECT_TRUE(predictions == was.predictions)
          << s.name() << ": a prediction changed across the restart, "
          << FirstDifference(was.predictions, predictions);
    }
    EXPECT_EQ(listed, before.size()) << "sessions lost across the restart";
  }

  std::vector<Frozen> frozen_;
  const std::vector<std::string> scratch_names_ = {"s-0", "s-1", "s-2", "s-3"};
  const std::vector<OptionMutation> option_mutations_ = OptionMutations();
  std::set<std::string> snapshots_;
  std::vector<v1::SessionChunk> export_model_, export_agent_;
  int created_ = 0;
  int non_utf8_calls_ = 0;
  // The race phase: another thread may recreate a session deleted under a stream before the
  // daemon reads the stream's first batch.
  std::atomic<bool> racing_{false};
  absl::Mutex counts_mu_;  // the race phase's threads count too
  int64_t calls_ ABSL_GUARDED_BY(counts_mu_) = 0;
  int64_t errors_ ABSL_GUARDED_BY(counts_mu_) = 0;
  std::map<std::string, int> codes_ ABSL_GUARDED_BY(counts_mu_);
  // The first message of each code.
  std::map<std::string, std::string> examples_ ABSL_GUARDED_BY(counts_mu_);
};

TEST_F(ServiceStormTest, BadRequestsNeitherCrashNorLoseData) {
  const uint64_t seed = EnvOr("DYNAMEM_STORM_SEED", kDefaultSeed);
  const uint64_t iterations = EnvOr("DYNAMEM_STORM_ITERATIONS", kDefaultIterations);
  SCOPED_TRACE(absl::StrCat("DYNAMEM_STORM_SEED=", seed, " (of ", iterations, " iterations)"));
  std::cout << "storm seed " << seed << ", " << iterations << " iterations" << std::endl;
  const auto start = std::chrono::steady_clock::now();

  CreateFrozenSessions(seed);
  ASSERT_FALSE(HasFailure());
  RunStorm(seed, iterations);
  RunRaces(seed, iterations);
  PrintCounts();
  ASSERT_FALSE(HasFailure());

  // The frozen sessions answer as before; every session answers.
  for (const Frozen& f : frozen_) ExpectSameRecord(f, Capture(f), /*restarted=*/false);
  const std::map<std::string, Reads> before = ReadEverySession();
  EXPECT_GE(before.size(), frozen_.size());

  // A restart reloads everything as it was.
  ASSERT_EQ(daemon_->Stop(), 0) << LogTail();
  Start();
  for (const Frozen& f : frozen_) ExpectSameRecord(f, Capture(f), /*restarted=*/true);
  ExpectEverySessionAsRead(before);
  std::cout << "storm took "
            << std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count()
            << " s" << std::endl;
}

}  // namespace
}  // namespace dynamem
