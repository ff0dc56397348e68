// The kd-tree's parts (docs/architecture.md, "The kd-tree"): the static tree and its builder,
// the dynamic tree, the bit sets and the rebuild rule, shared by kd_tree.cc, kd_tree_builder.cc,
// kd_tree_dynamic.cc and kd_tree_search.cc; internal to core/memory (tests may use it).
// Ownership: the trees index slots of a SampleStore they borrow; nothing copies sample values.
// Thread safety: thread-compatible, as KdTree.
#ifndef DYNAMEM_CORE_MEMORY_KD_TREE_INTERNAL_H_
#define DYNAMEM_CORE_MEMORY_KD_TREE_INTERNAL_H_

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <vector>

#include "core/memory/knn_kernel.h"
#include "core/memory/sample_store.h"

namespace dynamem {
namespace kd_tree_internal {

constexpr int kLeafSize = 10;  // main tree: slots per leaf when every split halves
// Dynamic tree: slots per leaf record; 20 rather than 16 takes fewer index bytes per sample at
// the same query times (docs/benchmarks.md, BM_IndexBytes).
constexpr int kDynLeafSize = 20;
constexpr int kMaxDynDepth = 48;     // dynamic leaves this deep chain instead of splitting
constexpr int kMergeAtMost = 18;     // sibling dynamic leaves holding this many in all merge
constexpr size_t kSyncBelow = 1024;  // smaller memories rebuild at once (within ~0.2 ms)
constexpr size_t kMinPending = 32;   // never rebuild for fewer tombstones
// The rebuild rule's fractions (NeedsRebuild).
constexpr double kTombstoneFraction = 0.25;
constexpr double kChainedFraction = 1.0 / 16;
constexpr double kChainRebuildFraction = 0.5;
constexpr size_t kBuildSpread = 8;  // an incremental build ends within live / 8 mutations
constexpr int64_t kMinStepBudget = 256;
constexpr int kDimSamples = 32;  // points sampled per node to choose its split dimension
constexpr double kInf = std::numeric_limits<double>::infinity();

// Levels of the main tree over n slots: the fewest with leaves of <= kLeafSize slots when every
// split halves (a split-off run of repeated medians makes some leaves larger).
inline int LevelsFor(size_t n) {
  int levels = 0;
  while (((n + (size_t{1} << levels) - 1) >> levels) > size_t{kLeafSize}) ++levels;
  return levels;
}

// The lower bound of the circular distance from q to any point of [lo, hi] in a dimension of
// period p, less a margin covering the rounding of this computation and of AxisDistance, so
// that it never exceeds a computed point distance.
inline double CircularGap(double q, double lo, double hi, double p) {
  const double width = hi - lo;
  if (!(width < p)) return 0.0;  // also an unbounded side (width = inf)
  // t: q's offset above lo, taken into [0, p); fmod only when q is more than a period away.
  double t = q - lo;
  if (t < 0.0) t += p;
  if (!(t >= 0.0 && t < p)) {
    t = std::fmod(q - lo, p);
    if (t < 0.0) t += p;
  }
  if (t <= width) return 0.0;
  const double gap = std::min(t - width, p - t);
  const double margin = 1e-14 * (std::fabs(q) + std::fabs(lo) + std::fabs(hi) + p);
  return gap > margin ? gap - margin : 0.0;
}

// A split bound stored as a float, rounded outward (a side's max up, its min down), so that a
// cell stays a superset of its points: pruning stays exact at half the memory per bound.
inline float RoundUp(double x) {
  constexpr float kMax = std::numeric_limits<float>::max();
  if (x > kMax) return std::numeric_limits<float>::infinity();
  if (x < -kMax) return -kMax;
  float f = static_cast<float>(x);
  if (f < x) {
    // The next float up (std::nextafter is a libm call, too slow for every insert).
    if (f == 0.0f) return std::numeric_limits<float>::denorm_min();
    uint32_t bits;
    std::memcpy(&bits, &f, sizeof(f));
    bits = f > 0.0f ? bits + 1 : bits - 1;
    std::memcpy(&f, &bits, sizeof(f));
  }
  return f;
}
inline float RoundDown(double x) { return -RoundUp(-x); }

// A vector that grows by whole blocks, so that growing never copies what it holds: a dynamic
// tree of a million-sample memory must not stall an insert on a reallocation.
template <typename T>
class BlockVector {
 public:
  static constexpr size_t kBits = 8;
  T& operator[](size_t i) { return blocks_[i >> kBits][i & ((1 << kBits) - 1)]; }
  const T& operator[](size_t i) const { return blocks_[i >> kBits][i & ((1 << kBits) - 1)]; }
  size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  void push_back(const T& v) {
    if ((size_ >> kBits) == blocks_.size()) blocks_.emplace_back(new T[size_t{1} << kBits]);
    (*this)[size_++] = v;
  }
  T& back() { return (*this)[size_ - 1]; }
  // Frees the blocks too: a cleared dynamic tree holds no memory.
  void clear() {
    blocks_.clear();
    blocks_.shrink_to_fit();
    size_ = 0;
  }
  size_t Bytes() const {
    return (blocks_.size() << kBits) * sizeof(T) + blocks_.capacity() * sizeof(void*);
  }

 private:
  std::vector<std::unique_ptr<T[]>> blocks_;
  size_t size_ = 0;
};

// Rows of `width` values in blocks of 256 rows: like BlockVector, growing never copies, and
// a row is contiguous.
template <typename T>
class RowBlocks {
 public:
  static constexpr size_t kBits = 8;
  explicit RowBlocks(int width) : width_(width) {}
  T* row(size_t i) { return blocks_[i >> kBits].get() + (i & ((1 << kBits) - 1)) * width_; }
  const T* row(size_t i) const {
    return blocks_[i >> kBits].get() + (i & ((1 << kBits) - 1)) * width_;
  }
  T* push_back() {
    if ((rows_ >> kBits) == blocks_.size()) {
      blocks_.emplace_back(new T[(size_t{1} << kBits) * width_]);
    }
    return row(rows_++);
  }
  void clear() {
    blocks_.clear();
    blocks_.shrink_to_fit();
    rows_ = 0;
  }
  size_t Bytes() const {
    return (blocks_.size() << kBits) * width_ * sizeof(T) + blocks_.capacity() * sizeof(void*);
  }

 private:
  size_t width_;
  std::vector<std::unique_ptr<T[]>> blocks_;
  size_t rows_ = 0;
};

// The bounding box of a tree's points in its periodic dimensions (kept only when the metric
// has some): the search starts from it, so that a cell bounded by one split on a periodic
// dimension is already shorter than the period and its circular gap prunes.
struct PeriodicBox {
  std::vector<double> lo, hi;

  void Clear(const CompiledMetric& m) {
    lo.assign(m.periodic ? m.dim : 0, kInf);
    hi.assign(m.periodic ? m.dim : 0, -kInf);
  }
  void Extend(const double* x) {
    for (size_t d = 0; d < lo.size(); ++d) {
      lo[d] = std::min(lo[d], x[d]);
      hi[d] = std::max(hi[d], x[d]);
    }
  }
  size_t Bytes() const { return (lo.capacity() + hi.capacity()) * sizeof(double); }
};

// The rebuild rule (docs/architecture.md): a new main tree is built from every live sample when
// the tombstones exceed kTombstoneFraction of the `live` samples (and kMinPending), or when more
// than kChainedFraction of them sit in chained leaf records of the dynamic tree that takes
// inserts and that tree holds at least kChainRebuildFraction of them (`dynamic_size`).
bool NeedsRebuild(size_t live, size_t tombstones, size_t chained, size_t dynamic_size);

// A set of slots, one bit each (tombstones, the fresh slots, the deferred ones).
class Bits {
 public:
  bool Get(Slot s) const { return s < size_ && (words_[s >> 6] >> (s & 63)) & 1; }
  void Set(Slot s) {
    if (s >= size_) Grow(s);
    words_[s >> 6] |= uint64_t{1} << (s & 63);
  }
  void Clear(Slot s) {
    if (s < size_) words_[s >> 6] &= ~(uint64_t{1} << (s & 63));
  }
  void ClearAll() { std::fill(words_.begin(), words_.end(), 0); }
  size_t Bytes() const { return words_.capacity() * sizeof(uint64_t); }

 private:
  void Grow(Slot s) {
    words_.resize((size_t{s} >> 6) + 1, 0);
    size_ = static_cast<Slot>(words_.size() * 64);
  }
  std::vector<uint64_t> words_;
  Slot size_ = 0;
};

// The main tree: balanced, bucketed and complete, over a permutation of its slots; built by a
// Builder, never changed after, searched by KdTree::Search.
struct StaticTree {
  // An inner node: the slots of its range before perm index `mid` have values <= divlow in
  // dimension dim, those from mid on values >= divhigh (the max of the left and the min of the
  // right side, so that the gap between them is pruned too). mid halves the range unless the
  // median value repeats on both sides (see Builder::SplitOffTies).
  struct Node {
    float divlow;   // rounded up
    float divhigh;  // rounded down
    uint32_t dim;
    Slot mid;
  };
  std::vector<Slot> perm;
  int levels = 0;
  // The complete tree of 2^levels - 1 inner nodes in preorder: a node's left child follows it
  // and its right child follows the left subtree, so a subtree's last levels share cache
  // lines. Left uninitialized until the builder writes them: no stall on zeroing a large tree.
  std::unique_ptr<Node[]> nodes;
  size_t num_nodes = 0;
  PeriodicBox box;

  // The right child of the node `i` at `level` (its left child is i + 1).
  size_t RightChild(size_t i, int level) const { return i + (size_t{1} << (levels - level - 1)); }
  size_t Bytes() const {
    return perm.capacity() * sizeof(Slot) + num_nodes * sizeof(Node) + box.Bytes();
  }
};

// A tree that takes inserts and removals in place (docs/architecture.md, "The kd-tree").
class DynamicTree {
 public:
  // A child reference: >= 0 an inner node, < 0 the leaf record ~child (no node per leaf).
  using Child = int32_t;
  // An inner node: the left subtree's values in dimension `dim` are <= divlow, the right
  // subtree's >= divhigh (floats rounded outward, see RoundUp). An insert into the gap goes to
  // the nearer side and moves that side's bound, so the gap stays empty and the search prunes
  // it.
  struct Node {
    float divlow;
    float divhigh;
    Child left;
    Child right;
    uint32_t dim;
  };
  // A leaf record: its slots fill the array from the front, kNoSlot marks the free entries (no
  // count field: 4 bytes less a record, 0.4 bytes per sample).
  struct Leaf {
    Slot slots[kDynLeafSize];
    int32_t next;  // overflow chain, -1 at the end

    int32_t count() const {
      int32_t n = 0;
      while (n < kDynLeafSize && slots[n] != kNoSlot) ++n;
      return n;
    }
    void Clear() {
      std::fill_n(slots, kDynLeafSize, kNoSlot);
      next = -1;
    }
  };

  explicit DynamicTree(const CompiledMetric& metric);

  size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  // Slots in chain records after the first of their chain (past kMaxDynDepth, or identical
  // points): an insert order that keeps growing one region (sorted along a dimension) chains
  // most of its samples, and only a rebuild flattens them.
  size_t chained() const { return chained_; }
  Child root() const { return root_; }
  const BlockVector<Node>& nodes() const { return nodes_; }
  const BlockVector<Leaf>& leaves() const { return leaves_; }
  // The bounding box of a leaf record's points (dim lows, then dim highs); a chain's first
  // record covers the whole chain. Leaves filled along a trajectory are thin slabs of
  // unbounded cells, and their boxes prune where the cells cannot.
  const float* leaf_box(int32_t leaf) const { return leaf_boxes_.row(leaf); }
  const PeriodicBox& box() const { return box_; }
  size_t Bytes() const;
  void Clear(const CompiledMetric& metric);

  // Removes `slot` (in this tree, precondition; its input still readable) from its leaf: the
  // last slot of the chain takes its place, and a leaf left empty goes with its parent node,
  // whose other child takes the parent's place. Bounds and boxes are not narrowed (they stay
  // supersets of their points, so pruning stays exact); what they lose in tightness the
  // inserts that follow a robot's trajectories back into a region refill.
  void Erase(const SampleStore& store, Slot slot);

  void Insert(const SampleStore& store, const CompiledMetric& metric, Slot slot);

 private:
  enum class EraseResult { kNotFound, kErased, kLeafEmptied };

  // Looks for `slot` at input `x` in the subtree `*link` refers to. A value equal to both
  // bounds of a split (after their float rounding) may sit on either side: both are tried.
  EraseResult Erase(const SampleStore& store, const double* x, Slot slot, Child* link);

  // Two unchained leaf children that together hold at most kMergeAtMost slots become one leaf
  // in their parent's place: a memory whose old samples leave (FIFO) keeps its leaves filled
  // instead of accumulating thin ones (fewer index bytes per sample, BM_IndexBytes). Below a
  // full leaf, so that a merged leaf does not split again at the next insert.
  void MergeLeaves(Child* link);

  EraseResult EraseFromLeaf(const SampleStore& store, int32_t head, Slot slot);

  int32_t NewLeaf();

  Child NewNode(const Node& node);

  void ClearBox(float* box) const;

  void ExtendLeafBox(int32_t leaf, const double* x);

  // Appends to the chain starting at `leaf`. The first record's box covers the whole chain;
  // every later record has its own box too, so that a search prunes most of a long chain
  // record by record.
  void Append(const SampleStore& store, int32_t leaf, Slot slot);

  // Splits the full, unchained leaf that `link` refers to, plus `slot`, at the median of the
  // dimension of largest scaled spread; `link` then refers to the new node. False (nothing
  // changed) when all the points coincide.
  bool Split(const SampleStore& store, const CompiledMetric& metric, Child* link, Slot slot);

  int dim_;
  BlockVector<Node> nodes_;
  BlockVector<Leaf> leaves_;
  RowBlocks<float> leaf_boxes_;
  // Nodes and leaf records that Erase freed, reused before the vectors grow.
  std::vector<Child> free_nodes_;
  std::vector<int32_t> free_leaves_;
  PeriodicBox box_;
  Child root_ = 0;
  size_t size_ = 0;
  size_t chained_ = 0;
};

// Builds a StaticTree over every live slot not marked fresh, in bounded steps. The pivots of
// its quickselects come from a fixed-seed splitmix64 stream: the tree is a function of the data.
class Builder {
 public:
 public:
  Builder(const SampleStore& store, const CompiledMetric& metric, const Bits& dead,
          const Bits& fresh);

  // The work a build of the store's current samples takes, in Step budget units.
  static int64_t EstimatedWork(const SampleStore& store, const CompiledMetric& metric);

  // Does about `budget` units of work (one unit: a slot copied or a key read). True when
  // the tree is complete.
  bool Step(int64_t budget);

  // The whole build at once (no budget: a synchronous rebuild). Step's tree, but each node's
  // median is found by std::nth_element over (key, slot) pairs gathered once per node: one read
  // of the store per slot and level instead of one per comparison of the resumable quickselect,
  // whose reads of scattered slots miss the cache (2-3x faster at 1e6); and a median that
  // repeats on both sides is split off (SplitOffTies), which Step's budgeted passes do not do.
  // Precondition: no Step was done.
  void BuildAll();

  // Units of work done by every Step so far.
  int64_t work_done() const { return work_done_; }

  // A median value v that repeats on both sides of the halving point (a discrete input, such as
  // an action, split there) gives divlow = divhigh = v, and a query at v, the usual case for a
  // discrete input, must search both sides. Moves the split to one end of the run of v instead,
  // the end nearer the middle, when that keeps at least `min_side` (>= 1) slots on each side;
  // returns the split index and sets divlow_ and divhigh_. `keys` is partitioned around
  // keys[count / 2] (nth_element).
  template <typename KeySlot>
  Slot SplitOffTies(KeySlot* keys, Slot count, Slot min_side);

  StaticTree TakeTree() { return std::move(tree_); }
  // Tombstoned slots the snapshot left out: unreferenced once the new tree replaces the old.
  const std::vector<Slot>& unreferenced() const { return unreferenced_; }
  size_t Bytes() const;

 private:
  struct Task {
    uint32_t node;
    Slot begin;
    Slot end;
    int level;
  };

  double Key(size_t i) const { return store_.input(tree_.perm[i])[dim_]; }

  int64_t Copy(int64_t budget);

  // Pops a node, chooses its split dimension and starts the quickselect of its median.
  int64_t StartTask();

  // Pops a node into task_ and chooses its split dimension, dim_.
  int64_t PopTask();

  uint64_t NextRandom();

  // Hoare partition of [lo_, hi_] around the median of three random keys, moved to lo_ so
  // that the partition point j stays below hi_ and every round shrinks the range.
  void StartPartition();

  // Runs the current quickselect for about `budget` comparisons.
  int64_t Select(int64_t budget);

  // Scans the left half for its max for about `budget` keys; finishes the node at the end.
  int64_t ScanLeft(int64_t budget);

  void FinishTask();

  enum class Phase { kAdvanceI, kAdvanceJ, kSwap, kScanLeft };

  const SampleStore& store_;
  const CompiledMetric& metric_;
  const Bits& dead_;
  const Bits& fresh_;
  StaticTree tree_;
  std::vector<Slot> unreferenced_;
  bool copying_ = true;
  Slot cursor_ = 0;
  Slot copy_end_;
  std::vector<Task> tasks_;
  bool selecting_ = false;
  Task task_{};
  int dim_ = 0;
  Slot median_ = 0;
  Slot lo_ = 0, hi_ = 0, i_ = 0, j_ = 0;
  double pivot_ = 0.0;
  double divlow_ = 0.0;
  double divhigh_ = 0.0;
  Phase phase_ = Phase::kAdvanceI;
  uint64_t rng_ = 0x6b64747265655eedULL;
  int64_t work_done_ = 0;
};

}  // namespace kd_tree_internal
}  // namespace dynamem

#endif  // DYNAMEM_CORE_MEMORY_KD_TREE_INTERNAL_H_
