// KdIndex: the kd-tree index of a Memory's inputs, exact K-NN under the L1 (default), L2 and
// Linf norms with per-dimension scales and exactly handled periodic dimensions (a "circular"
// kd-tree: each cell's lower bound in a periodic dimension is the distance the shorter way round).
//
// Ownership: borrows the SampleStore and the CompiledMetric (both must outlive it); indexes
// slots, never copies sample values. A removed slot leaves the dynamic tree that takes inserts
// at once and goes back to the store (SampleStore::Release); one that the main tree or a build
// in progress refers to stays tombstoned until no tree and no build refers to it.
// Thread safety: thread-compatible. FindNearest is const and keeps all scratch on its own stack,
// so concurrent queries are safe (the only state it writes is the search-order heuristic below,
// relaxed atomics that affect which tree is searched first, never the answer);
// Insert/Remove/Rebuild need exclusive access.
//
// Structure and rebuild rule (why: a 150 Hz robot loop must never stall on a rebuild):
//  - a static main tree: balanced (median splits on the dimension of largest scaled spread;
//    a build at once moves a median that repeats on both sides to the end of its run, so that
//    a discrete input such as an action separates), bucketed (leaves of about 10 slots),
//    complete and in preorder, each node keeping its split index, over a permutation of uint32
//    slots; each node keeps the max of its left side and the min of its right side (nanoflann's
//    divlow / divhigh), so the gap between them is pruned too, stored as floats rounded outward
//    (cells stay supersets of their points, so pruning stays exact);
//  - dynamic trees holding the samples inserted since the main tree was built; a full leaf
//    (20 slots) is split at the median of its points (below depth 48; deeper or identical points
//    chain leaves); an insert into a split's gap moves the nearer side's bound; every leaf keeps
//    the bounding box of its points, which prunes leaves that trajectories fill as thin slabs;
//  - removal from the dynamic tree that takes inserts is in place: the sample's leaf is found by
//    descending with its input, the chain's last slot takes its place, a leaf left empty goes
//    with its parent (the sibling takes the parent's place), and two sibling leaves that hold
//    at most 18 slots together merge, so a FIFO memory's leaves stay filled; bounds and boxes
//    are not narrowed (supersets of their points, so pruning stays exact). A FIFO memory that
//    grew in one dynamic tree keeps it: its evictions never tombstone and never start a build;
//  - removed samples of the main tree (and of a dynamic tree frozen while a build runs) are
//    tombstoned (one bit per slot) and skipped by every search.
//  Queries search the dynamic trees (newest first) and the main tree, each nearer child first
//  with nanoflann's incremental bound, in the order that recent queries favour: the group
//  searched first sets the K-th distance that prunes the other, and which group holds the
//  neighbours depends on the queries. Online queries follow the trajectory being recorded and
//  find them among the newest samples; a Dyna query at a random state finds them mostly in the
//  main tree, which holds most samples (searched first, it cut the dynamic trees' share of the
//  visited points about 4x on the agent benchmark's memory). The order flips when the group
//  searched second supplied the nearest neighbour in 16 more queries than it did not (a
//  counter that never goes below 0), so an order that is right for most queries stays.
//  With periodic dimensions every tree also keeps its points' bounding box there, where the
//  search starts, so that one split already gives a cell shorter than the period.
//  Rebuild rule. A new main tree is built from every live sample when either
//   - the tombstones exceed a quarter of the live samples (a FIFO memory at capacity that has
//     a main tree, after a rebuild or a bulk load, starts a build every quarter capacity of
//     inserts; with the removals during a build, the tombstones stay below about 3/8 of the live
//     samples), or
//   - more than 1/16 of the live samples sit in chained leaf records of the dynamic tree
//     (leaves at depth 48 chain instead of splitting) and it holds at least half the live
//     samples. An insert order that keeps growing one region (sorted along a dimension)
//     chains most of its samples, and the rebuild flattens them; every chain record keeps its
//     own box, so a query scans a long chain's boxes, not its points, until then. The half
//     bounds the amortized build work to about twice a build's work per sample, as the size
//     rule before it did. An unbounded random walk keeps exploring and chains too (a 3-d walk
//     of 0.1 steps is rebuilt once by 4e4 samples); trajectories in a bounded state space
//     (episodes, as a robot's and the benchmarks') are not rebuilt.
//  So a memory that grows along such trajectories, and then evicts its oldest at capacity,
//  keeps every sample in one dynamic tree and queries search one tree: a main tree plus a
//  dynamic tree of half the density cost about twice one tree (both intersect the K-ball in as
//  many leaves), and the dynamic tree's leaf boxes and one-sided splits of equal values (a
//  discrete action dimension) prune better than the main tree.
//  Below 1024 live samples the new tree is built at once (as by Rebuild: each median by
//  std::nth_element over the node's gathered keys). Above, it is built incrementally: a
//  resumable builder (snapshot copy, then per node a resumable quickselect and a scan of its
//  left half for divlow) does a bounded amount of work on each Insert/Remove, sized so that it
//  finishes within (live samples / 8) mutations; meanwhile new samples go to a second dynamic
//  tree and queries search the main tree and both dynamic trees. At completion the new tree
//  replaces the main tree and the first dynamic tree, and the slots that nothing refers to any
//  more are released. (Rebuilding whenever the dynamic part reached 1/2, and 1/4 to 1/16, of
//  the live samples was measured: see docs/benchmarks.md.)
//
// Tie rule: neighbours are ordered by (distance, id); a cell is pruned only when its lower bound
// exceeds the current K-th distance by a relative 1e-12 (kPruneSlack), so equal-distance
// candidates are always examined and the answer equals BruteForceNearest, ties included.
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

struct KdIndexStats {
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

class KdIndex {
 public:
  KdIndex(SampleStore* store, const CompiledMetric* metric);
  ~KdIndex();
  KdIndex(const KdIndex&) = delete;
  KdIndex& operator=(const KdIndex&) = delete;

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
  KdIndexStats stats() const;

 private:
  struct StaticTree;
  class DynamicTree;
  class Builder;
  class Bits;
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
  // The search-order heuristic (see the file comment): main tree first or dynamic trees first,
  // and the count towards flipping it.
  mutable std::atomic<bool> main_first_{false};
  mutable std::atomic<int> order_votes_{0};
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_MEMORY_KD_TREE_H_
