// KdTree: the kd-tree index of a Memory's inputs, exact K-NN under the L1 (default), L2 and
// Linf norms with per-dimension scales and exactly handled periodic dimensions. A static main
// tree plus dynamic trees that take inserts and removals in place, rebuilt incrementally within
// a bounded work per mutation; docs/architecture.md ("The kd-tree") gives the structure and the
// rebuild rule. Answers equal BruteForceNearest's, ties by (distance, id) included.
// Ownership: borrows the SampleStore and the CompiledMetric (both must outlive it); indexes
// slots, never copies sample values, and hands a removed slot back to the store
// (SampleStore::Release) once no tree and no build refers to it.
// Thread safety: thread-compatible. FindNearest is const and may run concurrently (its only
// write is the search-order heuristic's relaxed atomics, which never change the answer);
// Insert/Remove/Rebuild need exclusive access.
#ifndef DYNAMEM_CORE_MEMORY_KD_TREE_H_
#define DYNAMEM_CORE_MEMORY_KD_TREE_H_

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "core/memory/knn_kernel.h"
#include "core/memory/neighbor.h"
#include "core/memory/sample_store.h"

namespace dynamem {
namespace kd_tree_internal {
class Bits;
class Builder;
class DynamicTree;
struct StaticTree;
}  // namespace kd_tree_internal

struct KdTreeStats {
  uint64_t rebuilds = 0;              // main trees built, synchronous or incremental
  uint64_t incremental_rebuilds = 0;  // of which built across several mutations
  size_t main_size = 0;               // slots in the main tree (live and tombstoned)
  size_t dynamic_size = 0;            // slots in the dynamic trees
  size_t tombstones = 0;              // removed samples still referenced by a tree or a build
  bool building = false;              // an incremental build is in progress
  bool main_first = false;            // queries search the main tree before the dynamic trees
  // Build work units (a slot copied or a key read) done by the last Insert/Remove, and the
  // per-mutation budget of the current or last incremental build: what bounds an insert.
  int64_t last_mutation_work = 0;
  int64_t step_budget = 0;
};

// The SearchStrategy::kAuto rule for a K-NN query: a linear scan (ScanNearest) beats the tree
// below 256 samples, and for d >= 20 below 8 K^2 samples, where the K-neighbour ball overlaps
// most cells (measured in bench/kd_tree_bench.cc).
bool PreferScan(int dim, size_t size, int k);

class KdTree {
 public:
  KdTree(SampleStore* store, const CompiledMetric* metric);
  ~KdTree();
  KdTree(const KdTree&) = delete;
  KdTree& operator=(const KdTree&) = delete;

  // Indexes a slot just stored in the store.
  void Insert(Slot slot);
  // Forgets a slot whose id the store has just erased; the index releases the slot later.
  void Remove(Slot slot);
  // Builds the main tree from every live sample now (finishing any build in progress), leaving
  // no dynamic samples and no tombstones: for bulk loads before a phase of queries. Ends a
  // deferral (DeferIndexing).
  void Rebuild();
  // Bulk loading: until the next Rebuild, Insert only notes the slot (no tree holds it), Remove
  // of such a slot hands it back to the store at once (so a memory at capacity reuses its
  // slots), and no incremental build runs; Rebuild then builds one main tree over every live
  // sample, a fraction of the work of indexing each one online (dynamic-tree inserts and the
  // incremental rebuilds as the memory grows). FindNearest is not allowed meanwhile (its answer
  // would miss the deferred slots; Memory scans instead). Finishes a build in progress first.
  void DeferIndexing();
  // Ends a deferral by indexing each deferred slot as Insert does, in id order (into the
  // dynamic tree), instead of building one main tree as Rebuild does: for a memory at capacity,
  // whose evictions a dynamic tree takes in place while they would tombstone a main tree away
  // and rebuild it every quarter capacity. The usual rebuild rule is applied once, after the
  // last slot is in the tree (a build started part way through would snapshot the slots not
  // inserted yet too, and index them twice); a build it starts runs as after any Insert.
  void InsertDeferred();
  bool deferred() const { return deferred_; }

  // The exact K nearest live samples to `query` (dim values), nearest first, ties by smaller id.
  void FindNearest(const double* query, int k, std::vector<Neighbor>* out) const;

  // Bytes of the index structures (trees, bit sets, any build in progress).
  size_t IndexBytes() const;
  KdTreeStats stats() const;

 private:
  using Bits = kd_tree_internal::Bits;
  using Builder = kd_tree_internal::Builder;
  using DynamicTree = kd_tree_internal::DynamicTree;
  using StaticTree = kd_tree_internal::StaticTree;
  struct Search;

  // Puts a slot into the dynamic tree that takes inserts, without applying the rebuild rule.
  void IndexSlot(Slot slot);
  void AfterMutation();
  // Updates the search-order heuristic after a query that searched both tree groups.
  void LearnOrder(bool second_supplied_nearest) const;
  void StartBuild();
  void FinishBuild();

  SampleStore* store_;
  const CompiledMetric* metric_;
  std::unique_ptr<StaticTree> main_;
  // Samples inserted since main_ was built; while a build runs, active_ is frozen and new
  // samples go to pending_ (then active_ holds what was inserted before the build started).
  std::unique_ptr<DynamicTree> active_;
  std::unique_ptr<DynamicTree> pending_;
  std::unique_ptr<Bits> dead_;  // tombstoned slots
  // Slots of the dynamic tree that takes inserts: active_, or pending_ while a build runs (then
  // they are not in its snapshot). They are removed in place; every other slot is tombstoned.
  std::unique_ptr<Bits> fresh_;
  // Under DeferIndexing: the slots inserted since, in no tree.
  bool deferred_ = false;
  std::unique_ptr<Bits> unindexed_;
  std::unique_ptr<Builder> builder_;
  int64_t step_budget_ = 0;
  size_t tombstones_ = 0;
  uint64_t rebuilds_ = 0;
  uint64_t incremental_rebuilds_ = 0;
  int64_t last_mutation_work_ = 0;
  // The search-order heuristic (docs/architecture.md): main tree first or dynamic trees first,
  // and the count towards flipping it.
  mutable std::atomic<bool> main_first_{false};
  mutable std::atomic<int> order_votes_{0};
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_MEMORY_KD_TREE_H_
