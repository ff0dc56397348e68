// Another client's steps and batches do not wait for a long plan, through the real daemon
// (dynamemd on a free loopback port, raw stubs): while one robot's step plans for 20 s, a second
// robot's Control steps and a logger's Ingest batch on the same session answer, each in a small
// part of the plan's time, and the session has learned every step answered, in order.
#include <chrono>
#include <string>
#include <vector>

#include "absl/time/clock.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "gtest/gtest.h"
#include "tests/testing/daemon_test.h"
#include "tests/testing/pendulum_sessions.h"

namespace dynamem {
namespace {

using testing::PendulumSession;
using testing::PendulumStartRequest;
using testing::PendulumStepRequest;
using testing::PendulumTransitions;
using testing::Ref;

class PlanCutTest : public testing::DaemonTest {
 protected:
  PlanCutTest() : DaemonTest("plan_cut_test") {}
};

double SecondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

TEST_F(PlanCutTest, AnotherClientsStepsAndBatchesDoNotWaitForAPlan) {
  ASSERT_EQ(daemon_->Stop(), 0);
  Start({"--max_planning_time_us=30000000"});
  constexpr double kPlanSeconds = 20;
  v1::SessionOptions options = PendulumSession(v1::ALGORITHM_DYNA);
  options.mutable_agent()->mutable_planning()->clear_model_steps();  // as many as fit the time
  options.mutable_agent()->mutable_planning()->set_time_us(kPlanSeconds * 1e6);
  {
    grpc::ClientContext context;
    v1::CreateSessionRequest request;
    request.set_name("p");
    *request.mutable_options() = options;
    v1::Session session;
    const grpc::Status created = stub_->CreateSession(&context, request, &session);
    ASSERT_TRUE(created.ok()) << created.error_message() << daemon_->log();
  }
  const PendulumDynamics dynamics = *PendulumDynamics::Create({});
  // The planner's second step is answered before its learning, whose plan then runs.
  grpc::ClientContext planner_context;
  auto planner = stub_->Control(&planner_context);
  double planner_state[2] = {3.0, 0.0};
  v1::ControlResponse planned;
  ASSERT_TRUE(planner->Write(PendulumStartRequest("p", "planner", 1, planner_state)) &&
              planner->Read(&planned));
  const auto plan_started = std::chrono::steady_clock::now();
  ASSERT_TRUE(planner->Write(PendulumStepRequest(dynamics, 2, planned.action(), planner_state)) &&
              planner->Read(&planned));
  absl::SleepFor(absl::Milliseconds(300));

  // Another robot's start, then a logger's batch: each cuts the plan that runs (the planner's,
  // then the robot's own start plan) at its next model transition.
  grpc::ClientContext robot_context;
  auto robot = stub_->Control(&robot_context);
  double state[2] = {-2.0, 0.0};
  v1::ControlResponse response;
  const auto robot_started = std::chrono::steady_clock::now();
  ASSERT_TRUE(robot->Write(PendulumStartRequest("p", "robot", 1, state)) && robot->Read(&response));
  const double first_answer = SecondsSince(robot_started);
  {
    grpc::ClientContext context;
    auto stream = stub_->Ingest(&context);
    v1::IngestRequest request;
    *request.mutable_session() = Ref("p");
    request.set_client_id("logger");
    request.set_sequence(1);
    for (const v1::Transition& t : PendulumTransitions(3, 9)) *request.add_transitions() = t;
    const auto sent = std::chrono::steady_clock::now();
    v1::IngestResponse acked;
    ASSERT_TRUE(stream->Write(request) && stream->Read(&acked));
    EXPECT_EQ(acked.durable_sequence(), 1u);
    EXPECT_LT(SecondsSince(sent), kPlanSeconds / 10) << "the batch waited for the plan";
    stream->WritesDone();
    ASSERT_TRUE(stream->Finish().ok());
  }
  EXPECT_LT(first_answer, kPlanSeconds / 10) << "the robot's step waited for the plan";
  EXPECT_LT(SecondsSince(plan_started), kPlanSeconds / 2);

  // Every step answered is learned, in the order answered: the planner's two, the robot's
  // start, and the logger's batch.
  const v1::Stats stats = Stats("p");
  EXPECT_EQ(stats.real_updates(), 1u + 3u);
  EXPECT_EQ(stats.logged_transitions(), 1u + 3u);
  robot->WritesDone();
  EXPECT_TRUE(robot->Finish().ok());
  planner->WritesDone();
  EXPECT_TRUE(planner->Finish().ok());
}

}  // namespace
}  // namespace dynamem
