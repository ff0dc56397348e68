// Agent checkpoints (TdAgent::SaveState / RestoreState): a restored agent, its model rebuilt by
// replaying the real transitions as a host does, goes on exactly as the saved one; damaged or
// mismatched bytes are rejected with the agent left as it was.
#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "agent_run_testing.h"
#include "core/rl/agent_factory.h"
#include "core/rl/environment.h"
#include "core/rl/learned_model.h"
#include "core/rl/prioritized_sweeping_agent.h"
#include "core/rl/runner.h"
#include "core/sim/pendulum.h"
#include "core/util/checkpoint_codec.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

class AgentCheckpointTest : public ::testing::Test {
 protected:
  AgentCheckpointTest() : dynamics_(*PendulumDynamics::Create()), task_(*PendulumTask::Create()) {}

  std::unique_ptr<TdAgent> Make(const AgentConfig& config) {
    absl::StatusOr<std::unique_ptr<TdAgent>> agent = MakeAgent(config, task_, &dynamics_);
    EXPECT_TRUE(agent.ok()) << agent.status();
    return *std::move(agent);
  }

  std::vector<TrialRecord> Run(Agent& agent, int trials, uint64_t seed) {
    SimulatedEnvironment env = *SimulatedEnvironment::Create(dynamics_, task_);
    RunOptions options;
    options.num_trials = trials;
    options.seed = seed;
    absl::StatusOr<std::vector<TrialRecord>> records = RunTrials(env, agent, options);
    EXPECT_TRUE(records.ok()) << records.status();
    return *std::move(records);
  }

  std::string Save(const TdAgent& agent) {
    std::string bytes;
    EXPECT_TRUE(agent.SaveState(&bytes).ok());
    return bytes;
  }

  // A small prioritized-sweeping agent (2 tilings of 3 x 3 tiles, a queue of 8) trained for two
  // trials: every part of a checkpoint, a few kilobytes.
  std::unique_ptr<TdAgent> SmallTrainedPs() {
    std::unique_ptr<TdAgent> agent = Make(SmallConfig(AgentKind::kPs));
    Run(*agent, 2, 1);
    EXPECT_EQ(dynamic_cast<const PrioritizedSweepingAgent&>(*agent).queue().size(), 8u);
    return agent;
  }

  static AgentConfig SmallConfig(AgentKind kind) {
    AgentConfig config;
    config.kind = kind;
    config.q.tiles = {3, 3};
    config.q.num_tilings = 2;
    config.ps.queue_capacity = 8;
    return config;
  }

  const PendulumDynamics dynamics_;
  const PendulumTask task_;
};

// Gives damaged checkpoint bytes (without their checksum) the size and checksum of
// td_agent.cc's layout, so that restoring them reaches the parser behind the seal.
std::string Reseal(std::string unsealed) {
  std::string size;
  CheckpointWriter(&size).PutU64(unsealed.size() + 8);
  unsealed.replace(12, 8, size);
  CheckpointWriter(&unsealed).PutU64(Fingerprint64(unsealed));
  return unsealed;
}

TEST_F(AgentCheckpointTest, RestoredAgentGoesOnExactlyAsTheSavedOne) {
  for (AgentKind kind : kEveryAgentKind) {
    SCOPED_TRACE(AgentKindName(kind));
    AgentConfig config;
    config.kind = kind;
    config.td.seed = 5;
    std::unique_ptr<TdAgent> saved = Make(config);
    RecordingAgent first(*saved);
    Run(first, 30, 1);
    const std::string bytes = Save(*saved);
    if (kind == AgentKind::kPs) {
      EXPECT_GT(dynamic_cast<const PrioritizedSweepingAgent&>(*saved).queue().size(), 0u);
    }

    // The fresh agent's own generator seed differs: the restored generator must replace it.
    config.td.seed = 6;
    std::unique_ptr<TdAgent> restored = Make(config);
    if (auto* model_based = dynamic_cast<ModelBasedAgent*>(restored.get())) {
      for (const Transition& t : first.transitions) {
        ASSERT_TRUE(model_based->mutable_model()
                        .Observe(t.state, t.action, t.reward, t.next_state, t.terminal)
                        .ok());
      }
    }
    ASSERT_TRUE(restored->RestoreState(bytes).ok());
    EXPECT_TRUE(Save(*restored) == bytes);
    EXPECT_EQ(restored->counters().trials, 30);
    EXPECT_EQ(restored->epsilon(), saved->epsilon());

    RecordingAgent go_on_saved(*saved), go_on_restored(*restored);
    const std::vector<TrialRecord> a = Run(go_on_saved, 10, 2);
    const std::vector<TrialRecord> b = Run(go_on_restored, 10, 2);
    for (int t = 0; t < 10; ++t) {
      EXPECT_EQ(b[t].reward, a[t].reward) << "trial " << t;
      EXPECT_EQ(b[t].steps, a[t].steps) << "trial " << t;
      EXPECT_EQ(b[t].model_updates, a[t].model_updates) << "trial " << t;
      EXPECT_EQ(b[t].model_discarded, a[t].model_discarded) << "trial " << t;
    }
    EXPECT_EQ(go_on_restored.actions, go_on_saved.actions);
    EXPECT_TRUE(WeightBits(*restored) == WeightBits(*saved));
    EXPECT_TRUE(Save(*restored) == Save(*saved));
  }
}

TEST_F(AgentCheckpointTest, EveryTruncationIsRejectedAndLeavesTheAgentUnchanged) {
  std::unique_ptr<TdAgent> agent = SmallTrainedPs();
  const std::string bytes = Save(*agent);
  for (size_t n = 0; n < bytes.size(); ++n) {
    const absl::Status s = agent->RestoreState(absl::string_view(bytes).substr(0, n));
    ASSERT_EQ(s.code(), absl::StatusCode::kDataLoss) << n << ": " << s;
  }
  // Behind a valid seal too: each cut of the contents is found by the parser.
  const std::string unsealed = bytes.substr(0, bytes.size() - 8);
  for (size_t n = 20; n < unsealed.size(); ++n) {
    const absl::Status s = agent->RestoreState(Reseal(unsealed.substr(0, n)));
    ASSERT_EQ(s.code(), absl::StatusCode::kDataLoss) << n << ": " << s;
  }
  EXPECT_TRUE(Save(*agent) == bytes);
  ASSERT_TRUE(agent->RestoreState(bytes).ok());
}

TEST_F(AgentCheckpointTest, ByteFlipsAreRejectedAndLeaveTheAgentUnchanged) {
  std::unique_ptr<TdAgent> agent = SmallTrainedPs();
  const std::string bytes = Save(*agent);
  for (size_t i = 0; i < bytes.size(); ++i) {
    std::string damaged = bytes;
    damaged[i] ^= static_cast<char>(1 + i % 255);
    const absl::Status s = agent->RestoreState(damaged);
    ASSERT_EQ(s.code(), absl::StatusCode::kDataLoss) << "byte " << i << ": " << s;
  }
  std::mt19937_64 rng(17);
  for (int trial = 0; trial < 300; ++trial) {
    std::string damaged = bytes;
    const int flips = 2 + static_cast<int>(rng() % 8);
    for (int f = 0; f < flips; ++f)
      damaged[rng() % damaged.size()] ^= static_cast<char>(1 + rng() % 255);
    EXPECT_EQ(agent->RestoreState(damaged).code(), absl::StatusCode::kDataLoss) << trial;
  }
  EXPECT_TRUE(Save(*agent) == bytes);
}

TEST_F(AgentCheckpointTest, DamageBehindAValidSealNeverHalfRestores) {
  // Random bytes of the contents changed and the seal recomputed: some damage still parses (a
  // weight is any double), but a rejected checkpoint must leave every part of the agent as it
  // was, and nothing may read out of bounds (run under ASan).
  std::unique_ptr<TdAgent> agent = SmallTrainedPs();
  std::unique_ptr<TdAgent> other = Make(SmallConfig(AgentKind::kPs));
  Run(*other, 3, 9);
  const std::string bytes = Save(*other);
  const std::string unsealed = bytes.substr(0, bytes.size() - 8);
  std::mt19937_64 rng(23);
  int rejected = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    std::string damaged = unsealed;
    const int flips = 1 + static_cast<int>(rng() % 4);
    for (int f = 0; f < flips; ++f) {
      damaged[20 + rng() % (damaged.size() - 20)] ^= static_cast<char>(1 + rng() % 255);
    }
    const std::string before = Save(*agent);
    if (!agent->RestoreState(Reseal(damaged)).ok()) {
      ++rejected;
      ASSERT_TRUE(Save(*agent) == before) << trial;
    }
  }
  EXPECT_GT(rejected, 0);
}

TEST_F(AgentCheckpointTest, MismatchedCheckpointsAreRejectedAndLeaveTheAgentUnchanged) {
  std::unique_ptr<TdAgent> ps = SmallTrainedPs();
  std::unique_ptr<TdAgent> dyna = Make(SmallConfig(AgentKind::kDyna));
  AgentConfig other_tiles = SmallConfig(AgentKind::kPs);
  other_tiles.q.tiles = {4, 3};
  std::unique_ptr<TdAgent> wider = Make(other_tiles);
  AgentConfig small_queue = SmallConfig(AgentKind::kPs);
  small_queue.ps.queue_capacity = 4;
  std::unique_ptr<TdAgent> shorter = Make(small_queue);
  const std::string ps_bytes = Save(*ps), dyna_bytes = Save(*dyna);
  std::string other_version = ps_bytes.substr(0, ps_bytes.size() - 8);
  other_version[8] = 2;

  const struct {
    TdAgent* agent;
    std::string bytes;
    const char* says;
  } cases[] = {
      {wider.get(), ps_bytes, "num_features"},
      {dyna.get(), ps_bytes, "planning state"},
      {ps.get(), dyna_bytes, "no sweep queue"},
      {shorter.get(), ps_bytes, "capacity"},
      {ps.get(), Reseal(other_version), "format version 2"},
  };
  for (const auto& c : cases) {
    const std::string before = Save(*c.agent);
    const absl::Status s = c.agent->RestoreState(c.bytes);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
    EXPECT_NE(s.message().find(c.says), std::string::npos) << s;
    EXPECT_TRUE(Save(*c.agent) == before) << c.says;
  }
  EXPECT_EQ(ps->RestoreState("").code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(ps->RestoreState(std::string(64, 'x')).code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(ps->SaveState(nullptr).code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace dynamem
