#include "core/rl/sweep_queue.h"

#include <cassert>
#include <cmath>
#include <iterator>
#include <utility>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"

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

void SweepQueue::Save(CheckpointWriter& out) const {
  out.PutU64(next_sequence_);
  out.PutI64(dropped_);
  out.PutU64(entries_.size());
  for (const Node& node : entries_) {
    out.PutU64(node.sequence);
    out.PutDouble(node.entry.priority);
    out.PutU32(static_cast<uint32_t>(node.entry.action));
    out.PutU32(static_cast<uint32_t>(node.entry.state.size()));
    for (double x : node.entry.state) out.PutDouble(x);
  }
}

absl::StatusOr<SweepQueue> SweepQueue::Restore(CheckpointReader& in, size_t capacity, int state_dim,
                                               int num_actions) {
  SweepQueue queue(capacity);
  uint64_t size;
  if (absl::Status s = in.ReadU64("SweepQueue next_sequence", &queue.next_sequence_); !s.ok()) {
    return s;
  }
  if (absl::Status s = in.ReadI64("SweepQueue dropped", &queue.dropped_); !s.ok()) return s;
  if (absl::Status s = in.ReadU64("SweepQueue size", &size); !s.ok()) return s;
  // Bounded so that the next Push neither wraps the push order (ties would pop out of order)
  // nor overflows the drop count.
  if (queue.next_sequence_ > kMaxCheckpointCount) {
    return absl::DataLossError(absl::StrCat(
        "SweepQueue::Restore: next_sequence must be below 2^62, got ", queue.next_sequence_));
  }
  if (queue.dropped_ < 0 || static_cast<uint64_t>(queue.dropped_) > kMaxCheckpointCount) {
    return absl::DataLossError(
        absl::StrCat("SweepQueue::Restore: dropped must be in [0, 2^62), got ", queue.dropped_));
  }
  if (size > capacity) {
    return absl::InvalidArgumentError(absl::StrCat("SweepQueue::Restore: the queue holds ", size,
                                                   " pairs, more than its capacity ", capacity));
  }
  absl::flat_hash_set<uint64_t> sequences;
  for (uint64_t i = 0; i < size; ++i) {
    Node node;
    uint32_t action, dim;
    if (absl::Status s = in.ReadU64("SweepQueue pair sequence", &node.sequence); !s.ok()) return s;
    if (absl::Status s = in.ReadDouble("SweepQueue pair priority", &node.entry.priority); !s.ok()) {
      return s;
    }
    if (absl::Status s = in.ReadU32("SweepQueue pair action", &action); !s.ok()) return s;
    if (absl::Status s = in.ReadU32("SweepQueue pair state size", &dim); !s.ok()) return s;
    if (!(std::isfinite(node.entry.priority) && node.entry.priority >= 0.0) ||
        node.sequence >= queue.next_sequence_ || !sequences.insert(node.sequence).second) {
      return absl::DataLossError(absl::StrCat(
          "SweepQueue::Restore: pair ", i, " has priority ", node.entry.priority,
          " and push order ", node.sequence, " (of ", queue.next_sequence_, ", each used once)"));
    }
    if (action >= static_cast<uint32_t>(num_actions) || dim != static_cast<uint32_t>(state_dim)) {
      return absl::InvalidArgumentError(
          absl::StrCat("SweepQueue::Restore: pair ", i, " has action ", action, " and ", dim,
                       " state values; this queue's pairs have actions in [0, ", num_actions,
                       ") and ", state_dim, " values"));
    }
    node.entry.action = static_cast<int>(action);
    node.entry.state.resize(dim);
    for (double& x : node.entry.state) {
      if (absl::Status s = in.ReadDouble("SweepQueue pair state", &x); !s.ok()) return s;
      if (!std::isfinite(x)) {
        return absl::DataLossError(
            absl::StrCat("SweepQueue::Restore: pair ", i, " has a non-finite state value"));
      }
    }
    queue.entries_.insert(std::move(node));
  }
  return queue;
}

}  // namespace dynamem
