// A robot's control loop through dynamemd, with the simulated DCSC pendulum standing in for the
// robot: connect, create the session (or find it), then per episode Start, Step ... End, the
// server's agent learning from every step and answering every action. A broken connection is
// mended by Reconnect(), which resends what the server has not yet stored.
//
//   build/bin/robot_loop_example [HOST:PORT] [SESSION] [EPISODES]
//
// Against a daemon with --auth_tokens, the token comes from the environment: DYNAMEM_TOKEN.
#include <cstdlib>
#include <iostream>
#include <random>
#include <string>

#include "client/cli/server_flags.h"
#include "client/cli/train_simulators.h"
#include "client/lib/client.h"

namespace {

int Fail(const absl::Status& status) {
  std::cerr << "robot_loop_example: " << status.message() << "\n";
  return 1;
}

// End answers no action; as one, -1.
absl::StatusOr<int> NoAction(const absl::Status& status) {
  if (!status.ok()) return status;
  return -1;
}

}  // namespace

int main(int argc, char** argv) {
  dynamem::ClientOptions options;
  if (argc > 1) options.address = argv[1];
  const std::string name = argc > 2 ? argv[2] : "robot-loop-example";
  const int episodes = argc > 3 ? std::atoi(argv[3]) : 20;

  absl::StatusOr<std::unique_ptr<dynamem::Client>> client = dynamem::Client::Connect(options);
  if (!client.ok()) return Fail(client.status());
  // The robot, and the session that describes it (its states, actions, goal, agent).
  absl::StatusOr<std::unique_ptr<dynamem::TrainSimulator>> simulator =
      dynamem::TrainSimulator::Create(dynamem::TrainEnv::kPendulum);
  if (!simulator.ok()) return Fail(simulator.status());
  dynamem::TrainAgent agent;
  agent.kind = dynamem::AgentKind::kPs;
  absl::StatusOr<dynamem::v1::SessionOptions> session_options = (*simulator)->SessionOptions(agent);
  if (!session_options.ok()) return Fail(session_options.status());
  absl::StatusOr<dynamem::v1::Session> session = (*client)->CreateSession(name, *session_options);
  if (!session.ok() && !absl::IsAlreadyExists(session.status())) return Fail(session.status());
  dynamem::ControlLoopOptions loop_options;
  loop_options.client_id = dynamem::UniqueClientId("robot-loop-example");
  absl::StatusOr<std::unique_ptr<dynamem::ControlLoop>> opened =
      (*client)->OpenControl(dynamem::SessionName(name), loop_options);
  if (!opened.ok()) return Fail(opened.status());
  dynamem::ControlLoop& loop = **opened;
  dynamem::Environment& robot = (*simulator)->environment();
  std::mt19937_64 rng(1);
  // A call that failed on a broken stream is answered again by Reconnect.
  const auto mend = [&loop](absl::StatusOr<int> answer) {
    return dynamem::IsStreamBreak(answer.status()) ? loop.Reconnect() : answer;
  };

  for (int episode = 0; episode < episodes; ++episode) {
    if (absl::Status s = robot.Reset(rng); !s.ok()) return Fail(s);
    absl::StatusOr<int> action = mend(loop.Start(robot.state()));
    double total = 0.0;
    while (action.ok()) {
      absl::StatusOr<dynamem::StepOutcome> outcome = robot.Step(*action);  // act, wait Ts, look
      if (!outcome.ok()) return Fail(outcome.status());
      total += outcome->reward;
      if (outcome->ended()) {
        action = mend(NoAction(loop.End(outcome->reward, robot.state(), outcome->terminal)));
        break;
      }
      action = mend(loop.Step(outcome->reward, robot.state()));
    }
    if (!action.ok()) return Fail(action.status());
    std::cout << "episode " << episode << ": reward " << total << ", durable up to step "
              << loop.durable_step() << " of " << loop.last_step() << "\n";
  }
  const absl::Status closed = loop.Close();
  return closed.ok() ? 0 : Fail(closed);
}
