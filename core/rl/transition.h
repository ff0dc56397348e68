// Transition: one real transition of a robot, (s, a, r, s') and whether s' ended the episode
// (and how: a goal or a failure).
// The daemon's log stores it (server/store/), its sessions learn from it (server/session/) and
// dynamem_wire converts it to and from dynamem.v1.Transition (proto/convert/transitions.h), so it
// lives here, a header of plain values that each of them may include. Sizes and values are the
// user's to check (a session does, against its task). Plain value.
#ifndef DYNAMEM_CORE_RL_TRANSITION_H_
#define DYNAMEM_CORE_RL_TRANSITION_H_

#include <cstdint>
#include <vector>

namespace dynamem {

// How a transition that ended its episode ended it: in a goal, by a failure, or not said (the
// robot reported only that the episode ended).
enum class Ending : uint8_t { kUnsaid = 0, kGoal = 1, kFailure = 2 };

// Whether a transition ended its episode, and how. A bool converts to it (ended or not, how
// unsaid), so that a caller that knows only whether the episode ended passes that. Plain value.
struct Termination {
  constexpr Termination(bool ended) : terminal(ended) {}  // NOLINT(google-explicit-constructor)
  constexpr Termination(Ending how) : terminal(true), ending(how) {}  // NOLINT(google-explicit-*)
  bool terminal = false;
  Ending ending = Ending::kUnsaid;  // kUnsaid unless terminal
};

struct Transition {
  std::vector<double> state;
  int32_t action = 0;  // an index into the task's actions
  double reward = 0;
  std::vector<double> next_state;
  bool terminal = false;            // the episode ended in next_state
  Ending ending = Ending::kUnsaid;  // when terminal: in a goal or by a failure; else kUnsaid

  Termination termination() const { return terminal ? Termination(ending) : Termination(false); }

  friend bool operator==(const Transition& a, const Transition& b) {
    return a.state == b.state && a.action == b.action && a.reward == b.reward &&
           a.next_state == b.next_state && a.terminal == b.terminal && a.ending == b.ending;
  }
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_TRANSITION_H_
