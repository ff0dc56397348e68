#include "core/rl/sweep_queue.h"

#include <cassert>
#include <iterator>
#include <utility>

namespace dynamem {

SweepQueue::SweepQueue(size_t capacity) : capacity_(capacity) { assert(capacity >= 1); }

void SweepQueue::Push(absl::Span<const double> state, int action, double priority) {
  Node node;
  node.entry.priority = priority;
  node.entry.action = action;
  node.entry.state.assign(state.begin(), state.end());
  node.sequence = next_sequence_++;
  entries_.insert(std::move(node));
  if (entries_.size() > capacity_) {
    entries_.erase(std::prev(entries_.end()));
    ++dropped_;
  }
}

bool SweepQueue::Pop(SweepEntry* entry) {
  if (entries_.empty()) return false;
  *entry = std::move(entries_.extract(entries_.begin()).value().entry);
  return true;
}

}  // namespace dynamem
