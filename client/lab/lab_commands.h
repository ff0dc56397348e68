// The `dynamem lab` experiments, which regenerate the thesis' figures as CSV + PNG: llr-1d
// (Section 3-4-1), two-link (3-4-2) and model-study (the memory-size study on a user's own logged
// transitions), see docs/results-modeling.md; pendulum (Chapter 4's learning experiments), see
// docs/results-learning.md. Each returns a Status; see command.h.
#ifndef DYNAMEM_CLIENT_LAB_LAB_COMMANDS_H_
#define DYNAMEM_CLIENT_LAB_LAB_COMMANDS_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/types/span.h"
#include "client/cli/command.h"

namespace dynamem {

absl::Status RunLabLlr1d(const std::string& path, absl::Span<const std::string> args);
absl::Status RunLabTwoLink(const std::string& path, absl::Span<const std::string> args);
absl::Status RunLabModelStudy(const std::string& path, absl::Span<const std::string> args);
absl::Status RunLabPendulumProbe(const std::string& path, absl::Span<const std::string> args);

// The table of `dynamem lab` subcommands.
const std::vector<Command>& LabCommands();

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_LAB_LAB_COMMANDS_H_
