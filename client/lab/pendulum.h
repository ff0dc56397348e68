// `dynamem lab pendulum`: the learning experiments of thesis Chapter 4 (Sections 4-2 and 4-4,
// Tables 4-2 and 4-3, Figs. 4-4 to 4-13, Appendix D) on the simulated DCSC pendulum. Returns a
// Status like every command (see client/cli/command.h); no state between invocations.
#ifndef DYNAMEM_CLIENT_LAB_PENDULUM_H_
#define DYNAMEM_CLIENT_LAB_PENDULUM_H_

#include <string>

#include "absl/status/status.h"
#include "absl/types/span.h"

namespace dynamem {

absl::Status RunLabPendulum(const std::string& path, absl::Span<const std::string> args);

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_LAB_PENDULUM_H_
