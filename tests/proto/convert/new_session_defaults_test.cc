// The daemon's defaults are core's: FromProto of a robot's options that leave every field but
// the task, the algorithm and the seed unset gives, for SARSA, Dyna and PS on the cart-pole and
// the mountain car, the configuration NewSessionAgentConfig describes (compared as ToProto writes
// both out, and by the interval limit), so the in-process learning test
// (tests/core/rl/classic_control_learning_test.cc) measures what a daemon's session learns.
#include <string>

#include "absl/strings/str_cat.h"
#include "core/rl/agent_factory.h"
#include "core/rl/session_defaults.h"
#include "core/sim/cart_pole.h"
#include "core/sim/mountain_car.h"
#include "dynamem/v1/dynamem.pb.h"
#include "gtest/gtest.h"
#include "proto/convert/options.h"
#include "tests/testing/robot_options.h"

namespace dynamem {
namespace {

void ExpectSameDefaults(const BoxTask& task, const std::string& system) {
  constexpr uint64_t kSeed = 7;
  for (const auto& [algorithm, kind] :
       {std::pair{v1::ALGORITHM_SARSA, AgentKind::kSarsa},
        std::pair{v1::ALGORITHM_DYNA, AgentKind::kDyna},
        std::pair{v1::ALGORITHM_PRIORITIZED_SWEEPING, AgentKind::kPs}}) {
    const std::string run = absl::StrCat(system, " ", AgentKindName(kind));
    absl::StatusOr<SessionConfig> daemon =
        FromProto(::dynamem::testing::RobotOptions(task, algorithm, kSeed));
    ASSERT_TRUE(daemon.ok()) << run << ": " << daemon.status();
    absl::StatusOr<AgentConfig> core = NewSessionAgentConfig(kind, task);
    ASSERT_TRUE(core.ok()) << run << ": " << core.status();
    core->q.seed = kSeed;
    core->td.seed = kSeed + 2;
    EXPECT_EQ(core->limit, daemon->agent->limit) << run;
    EXPECT_EQ(core->model.interval_limit, daemon->agent->model.interval_limit) << run;
    const SessionConfig in_process{daemon->task, core->model, *core};
    absl::StatusOr<v1::SessionOptions> expected = ToProto(in_process);
    ASSERT_TRUE(expected.ok()) << run << ": " << expected.status();
    absl::StatusOr<v1::SessionOptions> chosen = ToProto(*daemon);
    ASSERT_TRUE(chosen.ok()) << run << ": " << chosen.status();
    EXPECT_EQ(chosen->DebugString(), expected->DebugString()) << run;
  }
}

TEST(NewSessionDefaultsTest, DaemonChoosesCoreDefaults) {
  ExpectSameDefaults(*MakeCartPoleTask(), "cart-pole");
  ExpectSameDefaults(*MakeMountainCarTask(), "mountain car");
}

}  // namespace
}  // namespace dynamem
