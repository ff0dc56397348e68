// Memory: the store of observed samples (input vector -> output vector) with its kd-tree index,
// the "memory" of memory-based modeling (thesis Sections 3-2 and 3-3-1).
//
// Ownership: a Memory owns its samples and its index. Neighbor pointers and spans returned by
// accessors point into the Memory and stay valid until the next mutation (Add, Remove, eviction).
// Thread safety: thread-compatible. Concurrent const calls (FindNearest, accessors) are safe;
// any mutation needs exclusive access (the caller holds the lock; core/ holds none).
#ifndef DYNAMEM_CORE_MEMORY_MEMORY_H_
#define DYNAMEM_CORE_MEMORY_MEMORY_H_

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/memory/kd_tree.h"
#include "core/memory/knn_kernel.h"
#include "core/memory/metric.h"
#include "core/memory/neighbor.h"
#include "core/memory/sample_store.h"

namespace dynamem {

// How nearest neighbours are searched.
enum class SearchStrategy {
  kAuto,  // chosen per query from the dimension and the memory size (see kd_tree.h)
  kTree,  // always the kd-tree
  kScan,  // always a linear scan over the samples
};

struct MemoryOptions {
  // Length of every input vector (state and action). Required, >= 1.
  int input_dim = 0;
  // Length of every output vector (next state, reward, extra targets). Required, >= 1.
  int output_dim = 0;
  // Maximum number of samples; when full, adding a sample evicts the oldest one (FIFO, thesis
  // Section 3-2). 0 means unbounded.
  size_t capacity = 0;
  // Distance measure over inputs.
  MetricOptions metric;
  // Search strategy; the default picks the faster of tree and scan.
  SearchStrategy search = SearchStrategy::kAuto;

  // Checks every field; the message names the field and its allowed range.
  absl::Status Validate() const;
};

class Memory {
 public:
  static absl::StatusOr<std::unique_ptr<Memory>> Create(const MemoryOptions& options);
  ~Memory();
  Memory(const Memory&) = delete;
  Memory& operator=(const Memory&) = delete;

  // Adds a sample and returns its id. At capacity the oldest sample is evicted first; its id is
  // appended to `evicted` when given. INVALID_ARGUMENT on a wrong length or a non-finite value.
  absl::StatusOr<SampleId> Add(absl::Span<const double> input, absl::Span<const double> output,
                               std::vector<SampleId>* evicted = nullptr);
  // Adds a sample under a given id (restoring a stored memory). `id` must be >= next_id();
  // ids skipped over are simply absent.
  absl::Status AddWithId(SampleId id, absl::Span<const double> input,
                         absl::Span<const double> output, std::vector<SampleId>* evicted = nullptr);
  // Removes a sample. NOT_FOUND if `id` is not in the memory.
  absl::Status Remove(SampleId id);

  bool Contains(SampleId id) const;
  // Precondition: Contains(id).
  absl::Span<const double> input(SampleId id) const;
  absl::Span<const double> output(SampleId id) const;

  size_t size() const;
  // The id the next Add will return.
  SampleId next_id() const;
  const MemoryOptions& options() const;

  // The exact K nearest samples to `query` (input_dim values, precondition), nearest first.
  // Ties in distance are broken by the smaller (older) id, so the answer is unique and equals
  // the brute-force answer. Returns min(k, size()) neighbours in `out` (cleared first).
  void FindNearest(absl::Span<const double> query, int k, std::vector<Neighbor>* out) const;

  // Calls fn(id, input, output) for every sample, in increasing id order.
  template <typename Fn>
  void ForEach(Fn&& fn) const;

  // Bytes used by the index structures beyond the sample values and ids themselves.
  size_t IndexBytes() const;

  // Rebuilds the kd-tree over all samples now (a full, synchronous build): after a bulk load,
  // before a phase of queries. Online use never needs it (the index rebuilds incrementally).
  // Ends DeferIndexing.
  void RebuildIndex();
  // Bulk loading (replaying a log): from here until RebuildIndex, Add, AddWithId and Remove
  // store, assign ids and evict exactly as always but leave the kd-tree alone, and RebuildIndex
  // then builds it once over all samples (one median-split static tree: several times less work
  // than indexing every sample online). Queries meanwhile stay exact, by a linear scan. Answers
  // after RebuildIndex equal those of a memory filled online (they are exact, ties by id, so the
  // tree's shape does not show). No effect under SearchStrategy::kScan.
  void DeferIndexing();
  // Ends DeferIndexing the way that suits the memory: without a capacity as RebuildIndex (one
  // main tree); with a capacity by indexing the deferred samples as Add does, into the dynamic
  // tree, which takes the evictions to come in place (a main tree would be tombstoned away by
  // them and rebuilt every quarter capacity). Answers are the same either way.
  void IndexDeferred();
  bool indexing_deferred() const;
  // Counters of the kd-tree (rebuilds, dynamic and tombstoned samples); zeros under kScan.
  KdTreeStats index_stats() const;

 private:
  explicit Memory(const MemoryOptions& options);
  // Drops a sample from the store and the index (the index releases its slot when unused).
  void EraseSample(SampleId id);

  MemoryOptions options_;
  CompiledMetric metric_;
  std::unique_ptr<SampleStore> store_;
  // Null under SearchStrategy::kScan, which needs no index.
  std::unique_ptr<KdTree> index_;
};

template <typename Fn>
void Memory::ForEach(Fn&& fn) const {
  const SampleStore& s = *store_;
  s.ForEachById([&](Slot slot) {
    fn(s.id(slot), absl::Span<const double>(s.input(slot), s.input_dim()),
       absl::Span<const double>(s.output(slot), s.output_dim()));
  });
}

}  // namespace dynamem

#endif  // DYNAMEM_CORE_MEMORY_MEMORY_H_
