#include "core/rl/runner.h"

#include <algorithm>
#include <chrono>

#include "absl/strings/str_cat.h"

namespace dynamem {
namespace {

using Clock = std::chrono::steady_clock;

double MicrosecondsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::micro>(Clock::now() - start).count();
}

}  // namespace

absl::Status RunOptions::Validate() const {
  if (num_trials < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("RunOptions.num_trials must be >= 1, got ", num_trials));
  }
  return absl::OkStatus();
}

absl::StatusOr<TrialRecord> RunTrial(Environment& environment, Agent& agent, std::mt19937_64& rng) {
  if (absl::Status s = environment.Reset(rng); !s.ok()) return s;
  const AgentCounters before = agent.counters();
  TrialRecord record;
  double total_us = 0.0;
  Clock::time_point start = Clock::now();
  absl::StatusOr<int> action = agent.Start(environment.state());
  if (!action.ok()) return action.status();
  double carried_us = MicrosecondsSince(start);  // Start's time joins the first step's
  while (true) {
    absl::StatusOr<StepOutcome> outcome = environment.Step(*action);
    if (!outcome.ok()) return outcome.status();
    record.reward += outcome->reward;
    ++record.steps;
    start = Clock::now();
    if (outcome->ended()) {
      if (absl::Status s = agent.End(outcome->reward, environment.state(), outcome->terminal);
          !s.ok()) {
        return s;
      }
    } else {
      action = agent.Step(outcome->reward, environment.state());
      if (!action.ok()) return action.status();
    }
    const double step_us = MicrosecondsSince(start) + carried_us;
    carried_us = 0.0;
    total_us += step_us;
    record.max_step_us = std::max(record.max_step_us, step_us);
    if (outcome->ended()) {
      record.reached_goal = outcome->terminal;
      break;
    }
  }
  const AgentCounters& after = agent.counters();
  record.real_updates = after.real_updates - before.real_updates;
  record.model_updates = after.model_updates - before.model_updates;
  record.model_discarded = after.model_discarded - before.model_discarded;
  record.mean_step_us = total_us / record.steps;
  return record;
}

absl::StatusOr<std::vector<TrialRecord>> RunTrials(Environment& environment, Agent& agent,
                                                   const RunOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  std::mt19937_64 rng(options.seed);
  std::vector<TrialRecord> records;
  records.reserve(options.num_trials);
  for (int t = 0; t < options.num_trials; ++t) {
    absl::StatusOr<TrialRecord> record = RunTrial(environment, agent, rng);
    if (!record.ok()) return record.status();
    records.push_back(*record);
  }
  return records;
}

FirstGoal FindFirstGoal(absl::Span<const TrialRecord> records) {
  FirstGoal first;
  for (size_t t = 0; t < records.size(); ++t) {
    first.steps += records[t].steps;
    if (records[t].reached_goal) {
      first.trial = static_cast<int>(t);
      return first;
    }
  }
  first.steps = 0;
  return first;
}

}  // namespace dynamem
