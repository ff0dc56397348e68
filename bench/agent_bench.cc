// agent_bench: the agents' computation per real time step on the DCSC pendulum with the thesis'
// settings (Table 4-3's measure), in-process, with the LLR memory held at 5e4 transitions (FIFO
// capacity 5e4, filled with pendulum transitions, then 300 trials of the agent's own learning
// before timing). Only the agent's Start, Step
// and End are timed (manual time); the simulator's step is not. BM_ModelTransition runs Dyna with
// N_m = 30 model transitions per step and divides the step time by 30 (the real update and the
// model's insertion are amortized over the 30): the cost of one model transition (random pair, LLR
// answer, TD update).
#include <chrono>
#include <memory>
#include <random>
#include <utility>
#include <vector>

#include "benchmark/benchmark.h"
#include "core/rl/agent_factory.h"
#include "core/rl/dyna_agent.h"
#include "core/rl/environment.h"
#include "core/rl/learned_model.h"
#include "core/rl/look_ahead_dyna_agent.h"
#include "core/rl/prioritized_sweeping_agent.h"
#include "core/rl/tile_coded_q.h"
#include "core/sim/pendulum.h"

namespace dynamem {
namespace {

constexpr size_t kMemory = 50000;

class Loop {
 public:
  Loop(AgentKind kind, int transitions_per_step)
      : dynamics_(*PendulumDynamics::Create()),
        task_(*PendulumTask::Create()),
        env_(*SimulatedEnvironment::Create(dynamics_, task_)),
        rng_(1) {
    TdAgentOptions td;
    td.planning.max_transitions = transitions_per_step;
    td.rule = kind == AgentKind::kQLearning ? TdRule::kQLearning : TdRule::kSarsa;
    std::unique_ptr<LinearQFunction> q = *MakeTileCodedQ(task_, TileCodedQOptions());
    if (kind == AgentKind::kSarsa) {
      agent_ = *TdAgent::Create(td, std::move(q));
    } else {
      std::unique_ptr<Model> model = FilledModel(UsesLeadIns(kind));
      if (kind == AgentKind::kDyna) {
        agent_ = *DynaAgent::Create(td, std::move(q), std::move(model), task_);
      } else if (kind == AgentKind::kPs) {
        agent_ = *PrioritizedSweepingAgent::Create(td, PrioritizedSweepingOptions(), std::move(q),
                                                   std::move(model), task_);
      } else {
        agent_ = *LookAheadDynaAgent::Create(td, std::move(q), std::move(model), task_);
      }
    }
    // Learn for 300 trials first (the memory stays at its capacity), so that the timed steps
    // follow a policy that swings up, as in most of a thesis run.
    while (agent_->counters().trials < 300 || running_) Step();
  }

  // One real step; returns the agent's wall time, s.
  double Step() {
    using Clock = std::chrono::steady_clock;
    Clock::duration spent{};
    if (!running_) {
      if (!env_.Reset(rng_).ok()) std::abort();
      const Clock::time_point t0 = Clock::now();
      action_ = *agent_->Start(env_.state());
      spent += Clock::now() - t0;
      running_ = true;
    }
    const StepOutcome outcome = *env_.Step(action_);
    const Clock::time_point t0 = Clock::now();
    if (outcome.ended()) {
      if (!agent_->End(outcome.reward, env_.state(), outcome.terminal).ok()) std::abort();
      running_ = false;
    } else {
      action_ = *agent_->Step(outcome.reward, env_.state());
    }
    spent += Clock::now() - t0;
    return std::chrono::duration<double>(spent).count();
  }

  const TdAgent& agent() const { return *agent_; }

 private:
  // The LLR model at its capacity of 5e4 distinct transitions: 500 trajectories of 100 steps
  // from states uniform over the state space under random actions (a learning run repeats its
  // trajectories, and exact repeats are not stored, so learning alone would take long to fill it).
  // Only prioritized sweeping keeps the lead-in memory, as in `dynamem lab pendulum`.
  std::unique_ptr<Model> FilledModel(bool lead_ins) {
    LearnedModelOptions options;
    options.interval_limit = *IntervalLimitValues(IntervalLimit::kTile, 2);
    options.lead_ins = lead_ins;
    options.capacity = kMemory;
    std::unique_ptr<LearnedModel> model = *LearnedModel::Create(task_, options);
    std::mt19937_64 rng(2);
    std::uniform_int_distribution<int> random_action(0, task_.num_actions() - 1);
    std::vector<double> s(2), next(2);
    while (model->size() < kMemory) {
      SampleUniformState(task_.state_space(), rng, absl::MakeSpan(s));
      for (int k = 0; k < 100 && model->size() < kMemory; ++k) {
        const int a = random_action(rng);
        if (!dynamics_.Step(s, task_.action(a), absl::MakeSpan(next)).ok()) std::abort();
        if (!model->Observe(s, a, task_.Reward(s, a, next), next, false).ok()) std::abort();
        s = next;
      }
    }
    return model;
  }

  PendulumDynamics dynamics_;
  PendulumTask task_;
  SimulatedEnvironment env_;
  std::mt19937_64 rng_;
  std::unique_ptr<TdAgent> agent_;
  int action_ = -1;
  bool running_ = false;
};

void RunSteps(benchmark::State& state, AgentKind kind, int transitions_per_step, double per_unit) {
  Loop loop(kind, transitions_per_step);
  const AgentCounters before = loop.agent().counters();
  for (auto _ : state) state.SetIterationTime(loop.Step() * per_unit);
  const AgentCounters& after = loop.agent().counters();
  const double steps = static_cast<double>(after.real_updates - before.real_updates);
  state.counters["model_updates_per_step"] = (after.model_updates - before.model_updates) / steps;
  state.counters["discarded_per_step"] = (after.model_discarded - before.model_discarded) / steps;
  state.counters["trials"] = static_cast<double>(after.trials - before.trials);
}

void BM_SarsaStep(benchmark::State& state) { RunSteps(state, AgentKind::kSarsa, 3, 1.0); }
void BM_DynaStep(benchmark::State& state) { RunSteps(state, AgentKind::kDyna, 3, 1.0); }
void BM_LaDynaStep(benchmark::State& state) { RunSteps(state, AgentKind::kLaDyna, 3, 1.0); }
void BM_PsStep(benchmark::State& state) { RunSteps(state, AgentKind::kPs, 3, 1.0); }
void BM_ModelTransition(benchmark::State& state) {
  RunSteps(state, AgentKind::kDyna, 30, 1.0 / 30);
}

BENCHMARK(BM_SarsaStep)->UseManualTime()->Unit(benchmark::kMicrosecond)->Iterations(200000);
BENCHMARK(BM_DynaStep)->UseManualTime()->Unit(benchmark::kMicrosecond)->Iterations(200000);
BENCHMARK(BM_LaDynaStep)->UseManualTime()->Unit(benchmark::kMicrosecond)->Iterations(200000);
BENCHMARK(BM_PsStep)->UseManualTime()->Unit(benchmark::kMicrosecond)->Iterations(200000);
BENCHMARK(BM_ModelTransition)->UseManualTime()->Unit(benchmark::kMicrosecond)->Iterations(20000);

}  // namespace
}  // namespace dynamem

BENCHMARK_MAIN();
