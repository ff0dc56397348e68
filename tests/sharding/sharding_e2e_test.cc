// Sessions sharded over 3 real dynamemd replicas behind the real HAProxy, on 127.0.0.1 (free
// ports, temporary databases, everything stopped by the test): 12 sessions created and trained
// through the proxy land on the owners proto/convert/replica.h gives them; a stopped replica
// leaves the others serving and its own sessions UNAVAILABLE, and is whole once back;
// `dynamem rebalance` to 4 replicas moves exactly the sessions whose owner changes, with every
// transition and the same predictions, while a ControlLoop on a moving session goes on through
// the proxy without losing a step; a rebalance from 3 replicas to 2 empties the one that leaves,
// likewise; a place given by SetReplica outlives a restart under unchanged flags. Skipped when
// /usr/sbin/haproxy is not installed.
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "client/lib/client.h"
#include "client/lib/control_loop.h"
#include "client/lib/ingest_stream.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "proto/convert/replica.h"
#include "proto/convert/status_details.h"
#include "tests/testing/dynamemd.h"
#include "tests/testing/files.h"
#include "tests/testing/haproxy.h"
#include "tests/testing/pendulum_sessions.h"
#include "tests/testing/run_dynamem.h"
#include "tests/testing/test_dir.h"

namespace dynamem {
namespace {

using testing::Dynamemd;
using testing::Haproxy;
using testing::kHaproxy;

constexpr int kSessions = 12;
constexpr int kStepsEach = 30;

std::string SessionNameAt(int i) { return absl::StrCat("robot-", i); }

std::unique_ptr<Client> ConnectTo(const std::string& address) {
  ClientOptions options;
  options.address = address;
  options.timeout = absl::Seconds(5);
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
  return client.ok() ? *std::move(client) : nullptr;
}

// Retries `call` until it is OK or 20 s have passed; its last status.
template <typename Call>
absl::Status Eventually(Call call) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  absl::Status status;
  while (!(status = call()).ok() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return status;
}

// kStepsEach Control steps of one episode from seeded pendulum states, then Close.
absl::Status Train(const Client& client, const std::string& name, uint64_t seed) {
  absl::StatusOr<std::unique_ptr<ControlLoop>> loop =
      client.OpenControl(SessionName(name), {"trainer"});
  if (!loop.ok()) return loop.status();
  const std::vector<v1::Transition> states = testing::PendulumTransitions(kStepsEach + 1, seed);
  const auto state = [&](int i) { return absl::MakeConstSpan(states[i].state()); };
  if (absl::StatusOr<int> a = (*loop)->Start(state(0)); !a.ok()) return a.status();
  for (int i = 1; i < kStepsEach; ++i) {
    if (absl::StatusOr<int> a = (*loop)->Step(-1.0, state(i)); !a.ok()) return a.status();
  }
  if (absl::Status s = (*loop)->End(-1.0, state(kStepsEach), false); !s.ok()) return s;
  return (*loop)->Close();
}

std::vector<v1::PredictQuery> Queries() {
  std::vector<v1::PredictQuery> queries;
  for (const v1::Transition& t : testing::PendulumTransitions(8, 99)) {
    v1::PredictQuery q;
    *q.mutable_state() = t.state();
    q.set_action(t.action());
    queries.push_back(std::move(q));
  }
  return queries;
}

bool SamePredictions(const std::vector<v1::Prediction>& a, const std::vector<v1::Prediction>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!google::protobuf::util::MessageDifferencer::Equals(a[i], b[i])) return false;
  }
  return true;
}

// A robot driving one session through the proxy with a ControlLoop, on its own thread, until
// Finish: across stream breaks it waits the retry delay the status gives and reconnects.
class Robot {
 public:
  Robot(const Client& through, std::string name) : through_(through), name_(std::move(name)) {
    thread_ = std::thread([this] { status_ = Run(); });
  }
  ~Robot() {
    if (thread_.joinable()) Finish().IgnoreError();  // a failed ASSERT left it running
  }
  // Stops it after its next step; its status, with the errors it went through.
  absl::Status Finish() {
    stop_ = true;
    thread_.join();
    if (status_.ok()) return status_;
    return absl::Status(status_.code(),
                        absl::StrCat(status_.message(), "\nafter: ", absl::StrJoin(seen_, "\n")));
  }
  // After Finish: the transitions it logged, and how many times its stream broke.
  uint64_t steps() const { return steps_; }
  int breaks() const { return breaks_.load(); }

 private:
  absl::Status Run() {
    absl::StatusOr<std::unique_ptr<ControlLoop>> loop =
        through_.OpenControl(SessionName(name_), {"robot"});
    if (!loop.ok()) return loop.status();
    const std::vector<v1::Transition> states = testing::PendulumTransitions(2000, 7);
    const auto state = [&](size_t i) { return absl::MakeConstSpan(states[i % 2000].state()); };
    absl::StatusOr<int> action = (*loop)->Start(state(0));
    for (size_t i = 1; !stop_.load() || !action.ok(); ++i) {
      if (action.ok()) {
        action = (*loop)->Step(-1.0, state(i));
      } else if (IsStreamBreak(action.status())) {
        ++breaks_;
        if (seen_.empty() || seen_.back() != action.status().ToString()) {
          seen_.push_back(action.status().ToString());
        }
        std::this_thread::sleep_for(
            absl::ToChronoMilliseconds(RetryDelayOf(action.status()).value_or(absl::Seconds(1))));
        action = (*loop)->Reconnect();
        if (action.ok() && *action < 0) action = 0;  // nothing resent: go on stepping
      } else {
        return action.status();
      }
      if (i > 100000) return absl::DeadlineExceededError("the robot never got through");
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    steps_ = (*loop)->last_step() - 1;  // the episode's first step is no transition
    return (*loop)->Close();
  }

  const Client& through_;
  const std::string name_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  std::atomic<int> breaks_{0};
  std::vector<std::string> seen_;  // the errors, in order (robot thread until joined)
  absl::Status status_;
  uint64_t steps_ = 0;
};

class ShardingTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (access(kHaproxy, X_OK) != 0) {
      GTEST_SKIP() << kHaproxy << " is not installed (deploy/install-deps.sh installs haproxy)";
    }
    dir_ = testing::TestDir("sharding");
  }

  // Starts replica `index` of `count` in its own folder (on `port`, 0: a free one).
  void StartReplica(uint32_t index, uint32_t count, int port = 0) {
    const std::string dir = absl::StrCat(dir_, "/replica", index);
    std::filesystem::create_directories(dir);
    absl::StatusOr<std::unique_ptr<Dynamemd>> daemon =
        Dynamemd::Start(dir, port,
                        {"--replicas", absl::StrCat(count), "--replica_index", absl::StrCat(index),
                         "--commit_delay_ms", "2"});
    ASSERT_TRUE(daemon.ok()) << daemon.status();
    if (replicas_.size() <= index) replicas_.resize(index + 1);
    replicas_[index] = *std::move(daemon);
  }
  std::vector<std::string> Addresses() const {
    std::vector<std::string> out;
    for (const auto& r : replicas_) out.push_back(r->address());
    return out;
  }
  // The names each replica holds, asked directly.
  std::vector<std::set<std::string>> Held() const {
    std::vector<std::set<std::string>> held;
    for (const auto& r : replicas_) {
      std::unique_ptr<Client> client = ConnectTo(r->address());
      std::set<std::string> names;
      if (client != nullptr) {
        absl::StatusOr<std::vector<v1::Session>> sessions = client->ListSessions();
        if (sessions.ok()) {
          for (const v1::Session& s : *sessions) names.insert(s.name());
        }
      }
      held.push_back(std::move(names));
    }
    return held;
  }
  // What the mapping says each of `count` replicas holds.
  static std::vector<std::set<std::string>> Expected(uint32_t count) {
    std::vector<std::set<std::string>> expected(count);
    for (int i = 0; i < kSessions; ++i) {
      expected[OwnerOf(SessionNameAt(i), count)].insert(SessionNameAt(i));
    }
    return expected;
  }

  // Starts `proxy` in front of the replicas and connects `through` to it once it serves.
  void ConnectThrough(Haproxy& proxy, std::unique_ptr<Client>* through) {
    ASSERT_TRUE(proxy.Start(Addresses()).ok());
    ASSERT_TRUE(Eventually([&] {
                  *through = ConnectTo(proxy.address());
                  return *through == nullptr ? absl::UnavailableError("proxy")
                                             : (*through)->ListSessions().status();
                }).ok());
  }

  // Created and trained through the proxy: each session on its owner only, of 3, which counts
  // its steps; another replica refuses it (reads and creates), naming the owner. Keeps the
  // predictions through the proxy.
  void ExpectEachSessionOnItsOwnerOnly(const Client& through) {
    for (int i = 0; i < kSessions; ++i) {
      ASSERT_TRUE(
          through.CreateSession(SessionNameAt(i), testing::PendulumSession(v1::ALGORITHM_SARSA))
              .ok());
      ASSERT_TRUE(Train(through, SessionNameAt(i), 100 + i).ok()) << SessionNameAt(i);
    }
    ASSERT_EQ(Held(), Expected(3));
    for (int i = 0; i < kSessions; ++i) {
      const std::string name = SessionNameAt(i);
      const uint32_t owner = OwnerOf(name, 3);
      std::unique_ptr<Client> direct = ConnectTo(replicas_[owner]->address());
      absl::StatusOr<v1::Stats> stats = direct->GetStats(SessionName(name));
      ASSERT_TRUE(stats.ok()) << stats.status();
      EXPECT_EQ(stats->steps(), static_cast<uint64_t>(kStepsEach)) << name;
      EXPECT_EQ(stats->logged_transitions(), static_cast<uint64_t>(kStepsEach)) << name;
      absl::StatusOr<std::vector<v1::Prediction>> p = through.Predict(SessionName(name), Queries());
      ASSERT_TRUE(p.ok()) << p.status();
      predictions_[name] = *p;
      // Another replica refuses it, naming the owner.
      std::unique_ptr<Client> other = ConnectTo(replicas_[(owner + 1) % 3]->address());
      absl::StatusOr<v1::Stats> refused = other->GetStats(SessionName(name));
      EXPECT_EQ(refused.status().code(), absl::StatusCode::kFailedPrecondition) << name;
      EXPECT_EQ(ReasonOf(refused.status()), reason::kWrongReplica);
      EXPECT_NE(refused.status().message().find(absl::StrCat("replica ", owner, " of 3")),
                std::string::npos)
          << refused.status();
      absl::StatusOr<v1::Session> forked =
          other->CreateSession(name, testing::PendulumSession(v1::ALGORITHM_SARSA));
      EXPECT_EQ(ReasonOf(forked.status()), reason::kWrongReplica);
    }
  }

  // Replica 1 stops: its sessions are UNAVAILABLE through the proxy, the others serve (and are
  // trained once more). Its port, to start it again where it listened.
  int ExpectALostReplicaToLeaveTheOthersServing(const Client& through) {
    const int port1 = replicas_[1]->port();
    EXPECT_EQ(replicas_[1]->Stop(), 0);
    for (int i = 0; i < kSessions; ++i) {
      const std::string name = SessionNameAt(i);
      absl::StatusOr<v1::Stats> stats = through.GetStats(SessionName(name));
      if (OwnerOf(name, 3) == 1) {
        EXPECT_EQ(stats.status().code(), absl::StatusCode::kUnavailable) << name << stats.status();
      } else {
        EXPECT_TRUE(stats.ok()) << name << stats.status();
        EXPECT_TRUE(Train(through, name, 200 + i).ok()) << name;
      }
    }
    return port1;
  }

  // Back on its volume (on `port1`), replica 1 is whole: every session has its transitions, the
  // ones it held their predictions. Keeps the transitions logged and the new predictions.
  void ExpectTheReplicaBackWhole(const Client& through, int port1) {
    ASSERT_NO_FATAL_FAILURE(StartReplica(1, 3, port1));
    for (int i = 0; i < kSessions; ++i) {
      const std::string name = SessionNameAt(i);
      absl::StatusOr<v1::Stats> stats;
      ASSERT_TRUE(
          Eventually([&] { return (stats = through.GetStats(SessionName(name))).status(); }).ok())
          << name << stats.status();
      const uint64_t trained = OwnerOf(name, 3) == 1 ? 1 : 2;
      EXPECT_EQ(stats->logged_transitions(), trained * kStepsEach) << name;
      logged_[name] = stats->logged_transitions();
      absl::StatusOr<std::vector<v1::Prediction>> p = through.Predict(SessionName(name), Queries());
      ASSERT_TRUE(p.ok());
      if (trained == 1) {
        EXPECT_TRUE(SamePredictions(*p, predictions_[name])) << name;
      } else {
        predictions_[name] = *p;
      }
    }
    ASSERT_EQ(Held(), Expected(3));
  }

  // The sessions whose owner of 3 is not their owner of 4.
  static std::set<std::string> MovingToFour() {
    std::set<std::string> moving;
    for (int i = 0; i < kSessions; ++i) {
      if (OwnerOf(SessionNameAt(i), 3) != OwnerOf(SessionNameAt(i), 4)) {
        moving.insert(SessionNameAt(i));
      }
    }
    return moving;
  }

  // A rebalance to `replicas_flag` whose switch of the proxy fails: the copies of `should_move`
  // are made, the old ones stay, and `dynamem sessions` lists them as moving.
  void ExpectAFailedSwitchToKeepTheOldCopies(const std::string& replicas_flag,
                                             const std::set<std::string>& should_move) {
    testing::RunResult failed = testing::RunDynamem(
        dir_,
        absl::StrCat("rebalance ", replicas_flag, " --work-dir ", dir_, " --switch-command false"));
    EXPECT_EQ(failed.exit_code, 2) << failed.out << failed.err;
    EXPECT_NE(failed.err.find("run rebalance again"), std::string::npos) << failed.err;
    testing::RunResult listing =
        testing::RunDynamem(dir_, absl::StrCat("sessions ", replicas_flag, " --json"));
    ASSERT_EQ(listing.exit_code, 0) << listing.err;
    for (const std::string& name : should_move) {
      EXPECT_NE(listing.out.find(absl::StrCat("\"name\":\"", name, "\"")), std::string::npos);
    }
    EXPECT_NE(listing.out.find("\"state\":\"moving\""), std::string::npos) << listing.out;
  }

  // Run again: it goes on, the proxy is switched to `four` and the old copies deleted; exactly
  // `should_move` moved.
  void ExpectTheRebalanceToMoveThem(const Haproxy& proxy, const std::vector<std::string>& four,
                                    const std::set<std::string>& should_move) {
    const std::string replicas_flag = absl::StrCat("--replicas ", absl::StrJoin(four, ","));
    testing::RunResult done =
        testing::RunDynamem(dir_, absl::StrCat("rebalance ", replicas_flag, " --work-dir ", dir_,
                                               " --settle-seconds 3 --switch-command '",
                                               proxy.ReloadCommand(four), "'"));
    ASSERT_EQ(done.exit_code, 0) << done.out << done.err;
    std::set<std::string> moved;
    for (const std::string& name : should_move) {
      if (done.out.find(absl::StrCat("moved ", name, ":")) != std::string::npos) {
        moved.insert(name);
      }
    }
    EXPECT_EQ(moved, should_move) << done.out;
    EXPECT_EQ(Held(), Expected(4));
  }

  // On its owner of `four`, every session has the transitions it had (the robot's `robot_steps`
  // more on `moving_robot`), and the others their predictions.
  void ExpectEveryTransitionAfterTheMove(const Client& through,
                                         const std::vector<std::string>& four,
                                         const std::string& moving_robot, uint64_t robot_steps) {
    for (int i = 0; i < kSessions; ++i) {
      const std::string name = SessionNameAt(i);
      std::unique_ptr<Client> owner = ConnectTo(four[OwnerOf(name, 4)]);
      absl::StatusOr<v1::Stats> stats = owner->GetStats(SessionName(name));
      ASSERT_TRUE(stats.ok()) << name << stats.status();
      if (name == moving_robot) {
        EXPECT_EQ(stats->logged_transitions(), logged_[name] + robot_steps) << name;
        continue;
      }
      EXPECT_EQ(stats->logged_transitions(), logged_[name]) << name;
      absl::StatusOr<std::vector<v1::Prediction>> p = through.Predict(SessionName(name), Queries());
      ASSERT_TRUE(p.ok()) << name << p.status();
      EXPECT_TRUE(SamePredictions(*p, predictions_[name])) << name;
    }
  }

  // Safe to run twice: nothing left to move.
  void ExpectASecondRunToMoveNothing(const std::string& replicas_flag) {
    testing::RunResult again =
        testing::RunDynamem(dir_, absl::StrCat("rebalance ", replicas_flag, " --work-dir ", dir_));
    ASSERT_EQ(again.exit_code, 0) << again.err;
    EXPECT_NE(again.out.find("0 sessions to move"), std::string::npos) << again.out;
    EXPECT_EQ(Held(), Expected(4));
  }

  std::string dir_;
  std::vector<std::unique_ptr<Dynamemd>> replicas_;
  // Through the proxy, by session name: the predictions and transitions logged last seen.
  std::map<std::string, std::vector<v1::Prediction>> predictions_;
  std::map<std::string, uint64_t> logged_;
};

TEST_F(ShardingTest, RoutesByNameSurvivesALostReplicaAndRebalances) {
  for (uint32_t i = 0; i < 3; ++i) ASSERT_NO_FATAL_FAILURE(StartReplica(i, 3));
  Haproxy proxy(dir_, testing::FreeLoopbackPort(), DYNAMEM_SOURCE_DIR, /*hard_stop_after_s=*/2);
  std::unique_ptr<Client> through;
  ASSERT_NO_FATAL_FAILURE(ConnectThrough(proxy, &through));
  ASSERT_NO_FATAL_FAILURE(ExpectEachSessionOnItsOwnerOnly(*through));
  const int port1 = ExpectALostReplicaToLeaveTheOthersServing(*through);
  ASSERT_FALSE(HasFailure());
  ASSERT_NO_FATAL_FAILURE(ExpectTheReplicaBackWhole(*through, port1));

  // Rebalance to 4 replicas while a robot drives a session that moves, through the proxy.
  ASSERT_NO_FATAL_FAILURE(StartReplica(3, 4));
  const std::set<std::string> should_move = MovingToFour();
  ASSERT_FALSE(should_move.empty());
  const std::string moving_robot = *should_move.begin();
  Robot robot(*through, moving_robot);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const std::vector<std::string> four = Addresses();
  const std::string replicas_flag = absl::StrCat("--replicas ", absl::StrJoin(four, ","));
  ExpectAFailedSwitchToKeepTheOldCopies(replicas_flag, should_move);
  ASSERT_NO_FATAL_FAILURE(ExpectTheRebalanceToMoveThem(proxy, four, should_move));

  // The robot goes on through the switched proxy, then stops: no step lost or doubled.
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  const absl::Status robot_status = robot.Finish();
  ASSERT_TRUE(robot_status.ok()) << robot_status;
  EXPECT_GT(robot.breaks(), 0);
  ASSERT_NO_FATAL_FAILURE(
      ExpectEveryTransitionAfterTheMove(*through, four, moving_robot, robot.steps()));
  ExpectASecondRunToMoveNothing(replicas_flag);
}

TEST_F(ShardingTest, ShrinksFromThreeReplicasToTwo) {
  for (uint32_t i = 0; i < 3; ++i) ASSERT_NO_FATAL_FAILURE(StartReplica(i, 3));
  Haproxy proxy(dir_, testing::FreeLoopbackPort(), DYNAMEM_SOURCE_DIR, /*hard_stop_after_s=*/2);
  std::unique_ptr<Client> through;
  ASSERT_NO_FATAL_FAILURE(ConnectThrough(proxy, &through));
  std::map<std::string, std::vector<v1::Prediction>> predictions;
  std::string leaving_robot;  // a session of the replica that leaves, driven while it moves
  for (int i = 0; i < kSessions; ++i) {
    const std::string name = SessionNameAt(i);
    ASSERT_TRUE(through->CreateSession(name, testing::PendulumSession(v1::ALGORITHM_SARSA)).ok());
    ASSERT_TRUE(Train(*through, name, 300 + i).ok()) << name;
    absl::StatusOr<std::vector<v1::Prediction>> p = through->Predict(SessionName(name), Queries());
    ASSERT_TRUE(p.ok()) << p.status();
    predictions[name] = *p;
    if (OwnerOf(name, 3) == 2 && leaving_robot.empty()) leaving_robot = name;
  }
  ASSERT_EQ(Held(), Expected(3));
  ASSERT_FALSE(leaving_robot.empty());

  Robot robot(*through, leaving_robot);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const std::vector<std::string> three = Addresses();
  const std::vector<std::string> two(three.begin(), three.begin() + 2);
  testing::RunResult done = testing::RunDynamem(
      dir_, absl::StrCat("rebalance --replicas ", absl::StrJoin(two, ","), " --leaving ", three[2],
                         " --work-dir ", dir_, " --settle-seconds 3 --switch-command '",
                         proxy.ReloadCommand(two), "'"));
  ASSERT_EQ(done.exit_code, 0) << done.out << done.err;
  EXPECT_NE(done.out.find(absl::StrCat("replica 2 (", three[2],
                                       ") holds no session: it can be "
                                       "stopped")),
            std::string::npos)
      << done.out;
  std::vector<std::set<std::string>> expected = Expected(2);
  expected.emplace_back();  // the leaving replica's
  EXPECT_EQ(Held(), expected);
  // It creates nothing any more; the replica stops, and the fleet of two serves every session.
  std::unique_ptr<Client> leaving = ConnectTo(three[2]);
  EXPECT_EQ(
      ReasonOf(leaving->CreateSession(leaving_robot, testing::PendulumSession(v1::ALGORITHM_SARSA))
                   .status()),
      reason::kWrongReplica);
  ASSERT_EQ(replicas_[2]->Stop(), 0);

  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  const absl::Status robot_status = robot.Finish();
  ASSERT_TRUE(robot_status.ok()) << robot_status;
  EXPECT_GT(robot.breaks(), 0);
  for (int i = 0; i < kSessions; ++i) {
    const std::string name = SessionNameAt(i);
    absl::StatusOr<v1::Stats> stats = through->GetStats(SessionName(name));
    ASSERT_TRUE(stats.ok()) << name << stats.status();
    if (name == leaving_robot) {
      EXPECT_EQ(stats->logged_transitions(), kStepsEach + robot.steps()) << name;
      continue;
    }
    EXPECT_EQ(stats->logged_transitions(), static_cast<uint64_t>(kStepsEach)) << name;
    absl::StatusOr<std::vector<v1::Prediction>> p = through->Predict(SessionName(name), Queries());
    ASSERT_TRUE(p.ok()) << name << p.status();
    EXPECT_TRUE(SamePredictions(*p, predictions[name])) << name;
  }
}

TEST_F(ShardingTest, SetReplicaOutlivesARestartUnderTheSameFlags) {
  ASSERT_NO_FATAL_FAILURE(StartReplica(0, 1));
  std::string elsewhere, fresh;  // names replica 1 of 2 owns: one held here, one not
  {
    std::unique_ptr<Client> client = ConnectTo(replicas_[0]->address());
    for (int i = 0; i < kSessions; ++i) {
      ASSERT_TRUE(
          client->CreateSession(SessionNameAt(i), testing::PendulumSession(v1::ALGORITHM_SARSA))
              .ok());
    }
    for (int i = 0; elsewhere.empty() || fresh.empty(); ++i) {
      if (OwnerOf(SessionNameAt(i), 2) != 1) continue;
      (i < kSessions ? elsewhere : fresh) = SessionNameAt(i);
    }
    v1::Replica place;
    place.set_count(2);
    place.set_index(0);
    ASSERT_TRUE(client->SetReplica(place).ok());
  }
  const int port = replicas_[0]->port();
  ASSERT_EQ(replicas_[0]->Stop(), 0);
  // The same flags (1 of 1): the place SetReplica gave holds.
  ASSERT_NO_FATAL_FAILURE(StartReplica(0, 1, port));
  {
    std::unique_ptr<Client> client = ConnectTo(replicas_[0]->address());
    absl::StatusOr<v1::Replica> place = client->GetReplica();
    ASSERT_TRUE(place.ok()) << place.status();
    EXPECT_EQ(place->count(), 2u);
    EXPECT_EQ(place->index(), 0u);
    absl::StatusOr<v1::Snapshot> moving = client->CreateSnapshot(SessionName(elsewhere), "s");
    EXPECT_EQ(moving.status().code(), absl::StatusCode::kUnavailable) << moving.status();
    EXPECT_EQ(ReasonOf(moving.status()), reason::kSessionMoving);
    // Named by its id, the session is as much on its way.
    absl::StatusOr<v1::Session> held = client->GetSession(SessionName(elsewhere));
    ASSERT_TRUE(held.ok()) << held.status();
    EXPECT_EQ(ReasonOf(client->CreateSnapshot(SessionId(held->id()), "by-id").status()),
              reason::kSessionMoving);
    absl::StatusOr<v1::Session> refused =
        client->CreateSession(fresh, testing::PendulumSession(v1::ALGORITHM_SARSA));
    EXPECT_EQ(ReasonOf(refused.status()), reason::kWrongReplica) << refused.status();
    EXPECT_NE(refused.status().message().find("replica 1 of 2"), std::string::npos);
    // A leaving place is kept too.
    v1::Replica leaving;
    leaving.set_count(2);
    leaving.set_index(2);
    ASSERT_TRUE(client->SetReplica(leaving).ok());
    leaving.set_index(3);
    EXPECT_EQ(FieldOf(client->SetReplica(leaving).status()), "replica.index");
  }
  ASSERT_EQ(replicas_[0]->Stop(), 0);
  ASSERT_NO_FATAL_FAILURE(StartReplica(0, 1, port));
  {
    std::unique_ptr<Client> client = ConnectTo(replicas_[0]->address());
    absl::StatusOr<v1::Replica> place = client->GetReplica();
    ASSERT_TRUE(place.ok()) << place.status();
    EXPECT_EQ(place->count(), 2u);
    EXPECT_EQ(place->index(), 2u);
    EXPECT_EQ(ReasonOf(client->CreateSnapshot(SessionName(SessionNameAt(0)), "s").status()),
              reason::kSessionMoving);
  }
  // Flags changed since: they hold, and the recorded place is gone for good.
  ASSERT_EQ(replicas_[0]->Stop(), 0);
  ASSERT_NO_FATAL_FAILURE(StartReplica(0, 3, port));
  ASSERT_EQ(replicas_[0]->Stop(), 0);
  ASSERT_NO_FATAL_FAILURE(StartReplica(0, 1, port));
  std::unique_ptr<Client> client = ConnectTo(replicas_[0]->address());
  absl::StatusOr<v1::Replica> place = client->GetReplica();
  ASSERT_TRUE(place.ok()) << place.status();
  EXPECT_EQ(place->count(), 1u);
  EXPECT_EQ(place->index(), 0u);
  EXPECT_FALSE(std::filesystem::exists(absl::StrCat(dir_, "/replica0/dynamem.db.replica")));
  EXPECT_TRUE(client->CreateSession(fresh, testing::PendulumSession(v1::ALGORITHM_SARSA)).ok());
}

}  // namespace
}  // namespace dynamem
