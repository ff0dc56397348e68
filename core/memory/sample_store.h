// SampleStore: contiguous storage of samples (input, output, id) in fixed-size blocks of slots,
// so that no sample costs a heap allocation, a stored sample never moves (the kd-tree indexes
// slots), and growing the store never copies what is already stored (no stall when a robot's
// memory passes a million samples).
//
// Ids are insertion sequence numbers; id -> slot is a deque indexed by (id - first id), so lookup
// is O(1) and the oldest live sample is at the front. A slot whose sample was erased is only
// reused after Release(slot): the index decides when nothing refers to it any more.
// Thread safety: thread-compatible (const calls concurrent, mutation exclusive).
#ifndef DYNAMEM_CORE_MEMORY_SAMPLE_STORE_H_
#define DYNAMEM_CORE_MEMORY_SAMPLE_STORE_H_

#include <cstddef>
#include <cstdint>
#include <deque>
#include <limits>
#include <memory>
#include <vector>

#include "core/memory/neighbor.h"

namespace dynamem {

using Slot = uint32_t;
inline constexpr Slot kNoSlot = std::numeric_limits<Slot>::max();
inline constexpr SampleId kNoId = std::numeric_limits<SampleId>::max();

class SampleStore {
 public:
  // Slots per block: 4096 samples, so a block of a 3-input memory is 96 KiB of inputs.
  static constexpr int kBlockBits = 12;
  static constexpr Slot kBlockSize = Slot{1} << kBlockBits;

  SampleStore(int input_dim, int output_dim);

  int input_dim() const { return input_dim_; }
  int output_dim() const { return output_dim_; }
  size_t size() const { return size_; }
  // One past the highest slot ever used: slots are in [0, slot_end()).
  Slot slot_end() const { return slot_end_; }
  // The id the next Insert without an explicit id gets.
  SampleId next_id() const { return next_id_; }

  // Stores a sample under `id` (>= next_id(), precondition) and returns its slot. Values are
  // copied; they must have input_dim / output_dim entries.
  Slot Insert(SampleId id, const double* input, const double* output);
  // Forgets `id` (precondition: live). Its slot keeps its values until Release(slot).
  Slot Erase(SampleId id);
  // Makes an erased slot reusable by a later Insert.
  void Release(Slot slot);

  // The slot of a live id, or kNoSlot.
  Slot Find(SampleId id) const {
    if (id < first_id_ || id - first_id_ >= slot_of_.size()) return kNoSlot;
    return slot_of_[id - first_id_];
  }
  // The live sample with the smallest id, or kNoId when empty.
  SampleId OldestId() const { return size_ == 0 ? kNoId : first_id_; }

  // Slot accessors. A slot is live when id(slot) != kNoId.
  const double* input(Slot s) const {
    return block_inputs_[s >> kBlockBits] + size_t(s & (kBlockSize - 1)) * input_dim_;
  }
  const double* output(Slot s) const {
    return blocks_[s >> kBlockBits]->outputs.get() + size_t(s & (kBlockSize - 1)) * output_dim_;
  }
  SampleId id(Slot s) const { return *id_address(s); }
  const SampleId* id_address(Slot s) const {
    return &blocks_[s >> kBlockBits]->ids[s & (kBlockSize - 1)];
  }

  // Calls fn(slot) for every live slot in increasing id order.
  template <typename Fn>
  void ForEachById(Fn&& fn) const {
    for (Slot s : slot_of_) {
      if (s != kNoSlot) fn(s);
    }
  }

  // Block view for scans: slots [b * kBlockSize, min((b + 1) * kBlockSize, slot_end())) keep
  // their inputs contiguously (input_dim values per slot) and their ids (kNoId = not live).
  size_t num_blocks() const { return blocks_.size(); }
  const double* block_inputs(size_t b) const { return block_inputs_[b]; }
  const SampleId* block_ids(size_t b) const { return blocks_[b]->ids.get(); }

  // Bytes of bookkeeping beyond the values and ids (the id -> slot map and the free list).
  size_t OverheadBytes() const;

 private:
  struct Block {
    std::unique_ptr<double[]> inputs;
    std::unique_ptr<double[]> outputs;
    std::unique_ptr<SampleId[]> ids;
  };
  void DropErasedFront();

  int input_dim_;
  int output_dim_;
  std::vector<std::unique_ptr<Block>> blocks_;
  // blocks_[b]->inputs.get(), flat: input() is the hot path of every search, one load shorter.
  std::vector<const double*> block_inputs_;
  Slot slot_end_ = 0;
  std::vector<Slot> free_slots_;
  // slot_of_[i] is the slot of id first_id_ + i, or kNoSlot when that id is absent.
  std::deque<Slot> slot_of_;
  SampleId first_id_ = 0;
  SampleId next_id_ = 0;
  size_t size_ = 0;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_MEMORY_SAMPLE_STORE_H_
