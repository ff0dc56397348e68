// Transition: one real transition of a robot, (s, a, r, s') and whether s' ended the episode.
// The daemon's log stores it (server/store/), its sessions learn from it (server/session/) and
// dynamem_wire converts it to and from dynamem.v1.Transition (proto/convert/transitions.h), so it
// lives here, a header of plain values that each of them may include. Sizes and values are the
// user's to check (a session does, against its task). Plain value.
#ifndef DYNAMEM_CORE_RL_TRANSITION_H_
#define DYNAMEM_CORE_RL_TRANSITION_H_

#include <cstdint>
#include <vector>

namespace dynamem {

struct Transition {
  std::vector<double> state;
  int32_t action = 0;  // an index into the task's actions
  double reward = 0;
  std::vector<double> next_state;
  bool terminal = false;  // the episode ended in next_state

  friend bool operator==(const Transition& a, const Transition& b) {
    return a.state == b.state && a.action == b.action && a.reward == b.reward &&
           a.next_state == b.next_state && a.terminal == b.terminal;
  }
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_TRANSITION_H_
