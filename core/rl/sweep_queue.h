// SweepQueue: the priority queue of prioritized sweeping (thesis Algorithm 4): (state, action)
// pairs keyed by |delta|, popped highest first, ties in the order they were pushed, and bounded
// in size by dropping the lowest-priority pair (among equal lowest ones, the newest). Its contents
// can be saved as bytes and restored exactly (agent checkpoints). A value type owned by its
// agent; not thread-safe.
#ifndef DYNAMEM_CORE_RL_SWEEP_QUEUE_H_
#define DYNAMEM_CORE_RL_SWEEP_QUEUE_H_

#include <cstddef>
#include <cstdint>
#include <set>

#include "absl/container/inlined_vector.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/util/checkpoint_codec.h"

namespace dynamem {

struct SweepEntry {
  double priority = 0.0;
  int action = 0;
  absl::InlinedVector<double, 4> state;
};

class SweepQueue {
 public:
  // `capacity` >= 1 pairs (asserted).
  explicit SweepQueue(size_t capacity);

  // Inserts the pair; when the queue then holds more than capacity pairs, the lowest one (which
  // may be the pair just pushed) is dropped and counted.
  void Push(absl::Span<const double> state, int action, double priority);
  // Moves the highest-priority pair into `*entry`; false when the queue is empty.
  bool Pop(SweepEntry* entry);

  size_t size() const { return entries_.size(); }
  bool empty() const { return entries_.empty(); }
  size_t capacity() const { return capacity_; }
  // Pairs dropped by the bound so far.
  int64_t dropped() const { return dropped_; }

  // Appends every pair (with its push order) and the counters to `out`; not the capacity, which
  // is the owner's option.
  void Save(CheckpointWriter& out) const;
  // The queue Save wrote, bounded by `capacity`, popping and dropping exactly as the saved one
  // would. DATA_LOSS when the bytes are truncated or malformed (a non-finite or negative
  // priority, a repeated push order); INVALID_ARGUMENT when they hold more than `capacity`
  // pairs, or pairs whose state has other than `state_dim` values or whose action is outside
  // [0, num_actions).
  static absl::StatusOr<SweepQueue> Restore(CheckpointReader& in, size_t capacity, int state_dim,
                                            int num_actions);

 private:
  struct Node {
    SweepEntry entry;
    uint64_t sequence;  // push order, for deterministic ties
  };
  struct HigherFirst {
    bool operator()(const Node& a, const Node& b) const {
      if (a.entry.priority != b.entry.priority) return a.entry.priority > b.entry.priority;
      return a.sequence < b.sequence;
    }
  };

  size_t capacity_;
  uint64_t next_sequence_ = 0;
  int64_t dropped_ = 0;
  std::set<Node, HigherFirst> entries_;  // begin() is the highest, prev(end()) the lowest
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_SWEEP_QUEUE_H_
