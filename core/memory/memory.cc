#include "core/memory/memory.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/memory/sample_store.h"
#include "core/memory/scan.h"
#include "core/util/validate.h"

namespace dynamem {
namespace {

// Bounds the id gap AddWithId may open, so that a bad id cannot make the id map huge.
constexpr SampleId kMaxIdGap = SampleId{1} << 24;

}  // namespace

absl::Status MemoryOptions::Validate() const {
  if (input_dim < 1 || input_dim > 4096) {
    return absl::InvalidArgumentError(
        absl::StrCat("input_dim: must be in [1, 4096], got ", input_dim));
  }
  if (output_dim < 1 || output_dim > 4096) {
    return absl::InvalidArgumentError(
        absl::StrCat("output_dim: must be in [1, 4096], got ", output_dim));
  }
  if (capacity > (size_t{1} << 31)) {
    return absl::InvalidArgumentError(
        absl::StrCat("capacity: must be at most 2^31 (0 = unbounded), got ", capacity));
  }
  return metric.Validate(input_dim);
}

absl::StatusOr<std::unique_ptr<Memory>> Memory::Create(const MemoryOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  return std::unique_ptr<Memory>(new Memory(options));
}

Memory::Memory(const MemoryOptions& options)
    : options_(options),
      metric_(options.metric, options.input_dim),
      store_(std::make_unique<SampleStore>(options.input_dim, options.output_dim)) {
  if (options.search != SearchStrategy::kScan) {
    index_ = std::make_unique<KdTree>(store_.get(), &metric_);
  }
}

Memory::~Memory() = default;

absl::StatusOr<SampleId> Memory::Add(absl::Span<const double> input,
                                     absl::Span<const double> output,
                                     std::vector<SampleId>* evicted) {
  const SampleId id = store_->next_id();
  if (absl::Status s = AddWithId(id, input, output, evicted); !s.ok()) return s;
  return id;
}

absl::Status Memory::AddWithId(SampleId id, absl::Span<const double> input,
                               absl::Span<const double> output, std::vector<SampleId>* evicted) {
  if (absl::Status s = CheckFiniteVector(input, options_.input_dim, "input"); !s.ok()) return s;
  if (absl::Status s = CheckFiniteVector(output, options_.output_dim, "output"); !s.ok()) return s;
  if (id < store_->next_id() || id == kNoId) {
    return absl::InvalidArgumentError(
        absl::StrCat("id: must be >= ", store_->next_id(), " (ids only grow), got ", id));
  }
  if (store_->size() > 0 && id - store_->next_id() > kMaxIdGap) {
    return absl::InvalidArgumentError(
        absl::StrCat("id: ", id, " skips more than ", kMaxIdGap, " ids past ", store_->next_id()));
  }
  if (options_.capacity > 0 && store_->size() >= options_.capacity) {
    const SampleId oldest = store_->OldestId();
    EraseSample(oldest);
    if (evicted != nullptr) evicted->push_back(oldest);
  }
  const Slot slot = store_->Insert(id, input.data(), output.data());
  if (index_ != nullptr) index_->Insert(slot);
  return absl::OkStatus();
}

void Memory::EraseSample(SampleId id) {
  const Slot slot = store_->Erase(id);
  if (index_ != nullptr) {
    index_->Remove(slot);
  } else {
    store_->Release(slot);
  }
}

absl::Status Memory::Remove(SampleId id) {
  if (store_->Find(id) == kNoSlot) {
    return absl::NotFoundError(absl::StrCat("id: sample ", id, " is not in the memory"));
  }
  EraseSample(id);
  return absl::OkStatus();
}

bool Memory::Contains(SampleId id) const { return store_->Find(id) != kNoSlot; }

absl::Span<const double> Memory::input(SampleId id) const {
  return {store_->input(store_->Find(id)), size_t(options_.input_dim)};
}

absl::Span<const double> Memory::output(SampleId id) const {
  return {store_->output(store_->Find(id)), size_t(options_.output_dim)};
}

size_t Memory::size() const { return store_->size(); }
SampleId Memory::next_id() const { return store_->next_id(); }
const MemoryOptions& Memory::options() const { return options_; }

void Memory::FindNearest(absl::Span<const double> query, int k, std::vector<Neighbor>* out) const {
  const bool scan = index_ == nullptr || index_->deferred() ||
                    (options_.search == SearchStrategy::kAuto &&
                     PreferScan(options_.input_dim, store_->size(), k));
  if (scan) {
    ScanNearest(*store_, metric_, query.data(), k, out);
  } else {
    index_->FindNearest(query.data(), k, out);
  }
}

size_t Memory::IndexBytes() const {
  return store_->OverheadBytes() + (index_ != nullptr ? index_->IndexBytes() : 0);
}

void Memory::RebuildIndex() {
  if (index_ != nullptr) index_->Rebuild();
}

void Memory::DeferIndexing() {
  if (index_ != nullptr) index_->DeferIndexing();
}

void Memory::IndexDeferred() {
  if (index_ == nullptr) return;
  if (options_.capacity > 0) {
    index_->InsertDeferred();
  } else {
    index_->Rebuild();
  }
}

bool Memory::indexing_deferred() const { return index_ != nullptr && index_->deferred(); }

KdTreeStats Memory::index_stats() const {
  return index_ != nullptr ? index_->stats() : KdTreeStats{};
}

}  // namespace dynamem
