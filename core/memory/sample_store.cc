#include "core/memory/sample_store.h"

#include <algorithm>
#include <cassert>

namespace dynamem {

SampleStore::SampleStore(int input_dim, int output_dim)
    : input_dim_(input_dim), output_dim_(output_dim) {}

Slot SampleStore::Insert(SampleId id, const double* input, const double* output) {
  assert(id >= next_id_ && id != kNoId);
  if (size_ == 0) {
    // Nothing live: start the id map at `id` rather than padding it with absent ids.
    slot_of_.clear();
    first_id_ = id;
  }
  while (first_id_ + slot_of_.size() < id) slot_of_.push_back(kNoSlot);

  Slot s;
  if (!free_slots_.empty()) {
    s = free_slots_.back();
    free_slots_.pop_back();
  } else {
    s = slot_end_++;
    if ((s >> kBlockBits) >= blocks_.size()) {
      auto block = std::make_unique<Block>();
      block->inputs.reset(new double[size_t(kBlockSize) * input_dim_]);
      block->outputs.reset(new double[size_t(kBlockSize) * output_dim_]);
      block->ids.reset(new SampleId[kBlockSize]);
      std::fill_n(block->ids.get(), kBlockSize, kNoId);
      block_inputs_.push_back(block->inputs.get());
      blocks_.push_back(std::move(block));
    }
  }
  Block& b = *blocks_[s >> kBlockBits];
  const size_t offset = s & (kBlockSize - 1);
  std::copy_n(input, input_dim_, b.inputs.get() + offset * input_dim_);
  std::copy_n(output, output_dim_, b.outputs.get() + offset * output_dim_);
  b.ids[offset] = id;
  slot_of_.push_back(s);
  next_id_ = id + 1;
  ++size_;
  return s;
}

Slot SampleStore::Erase(SampleId id) {
  const Slot s = Find(id);
  assert(s != kNoSlot);
  slot_of_[id - first_id_] = kNoSlot;
  blocks_[s >> kBlockBits]->ids[s & (kBlockSize - 1)] = kNoId;
  --size_;
  DropErasedFront();
  return s;
}

void SampleStore::Release(Slot slot) {
  assert(slot < slot_end_ && id(slot) == kNoId);
  free_slots_.push_back(slot);
}

void SampleStore::DropErasedFront() {
  while (!slot_of_.empty() && slot_of_.front() == kNoSlot) {
    slot_of_.pop_front();
    ++first_id_;
  }
  if (slot_of_.empty()) first_id_ = next_id_;
}

size_t SampleStore::OverheadBytes() const {
  return slot_of_.size() * sizeof(Slot) + free_slots_.capacity() * sizeof(Slot) +
         (blocks_.capacity() + block_inputs_.capacity()) * sizeof(void*);
}

}  // namespace dynamem
