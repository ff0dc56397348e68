#include "core/memory/kd_tree.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstring>
#include <limits>
#include <utility>

#include "absl/container/inlined_vector.h"

namespace dynamem {
namespace {

constexpr int kLeafSize = 10;  // main tree: slots per leaf when every split halves
// Dynamic tree: slots per leaf record. 20 rather than 16: the FIFO memory of BM_IndexBytes
// holds 15.3 instead of 16.3 index bytes per sample, the growing one 13.7 instead of 14.6, at
// the same online and agent query times (docs/benchmarks.md).
constexpr int kDynLeafSize = 20;
constexpr int kMaxDynDepth = 48;     // dynamic leaves this deep chain instead of splitting
constexpr int kMergeAtMost = 18;     // sibling dynamic leaves holding this many in all merge
constexpr size_t kSyncBelow = 1024;  // smaller memories rebuild at once (within ~0.2 ms)
constexpr size_t kMinPending = 32;   // never rebuild for fewer tombstones
// The rebuild rule (kd_tree.h): too many tombstones, or too many chained samples in a dynamic
// tree that holds enough of the live samples to pay for the build.
constexpr double kTombstoneFraction = 0.25;
constexpr double kChainedFraction = 1.0 / 16;
constexpr double kChainRebuildFraction = 0.5;
constexpr size_t kBuildSpread = 8;  // an incremental build ends within live / 8 mutations
constexpr int64_t kMinStepBudget = 256;
constexpr int kDimSamples = 32;  // points sampled per node to choose its split dimension
constexpr double kInf = std::numeric_limits<double>::infinity();

// Levels of the main tree over n slots: the fewest with leaves of <= kLeafSize slots when every
// split halves (a split-off run of repeated medians makes some leaves larger).
int LevelsFor(size_t n) {
  int levels = 0;
  while (((n + (size_t{1} << levels) - 1) >> levels) > size_t{kLeafSize}) ++levels;
  return levels;
}

// The lower bound of the circular distance from q to any point of [lo, hi] in a dimension of
// period p, less a margin covering the rounding of this computation and of AxisDistance, so
// that it never exceeds a computed point distance.
double CircularGap(double q, double lo, double hi, double p) {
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
float RoundUp(double x) {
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
float RoundDown(double x) { return -RoundUp(-x); }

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

}  // namespace

bool PreferScan(int dim, size_t size, int k) {
  // Measured (BM_AutoRule, BM_Static): on trajectory data the tree wins from a few hundred
  // samples up even at d = 24 for K = 10, but at d = 24, K = 40, N = 1e4 the K-neighbour ball
  // overlaps so many cells that the scan wins; that happens when size is below ~8 K^2.
  if (size < 256) return true;
  return dim >= 20 && size < size_t{8} * k * k;
}

class KdIndex::Bits {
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

struct KdIndex::StaticTree {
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

class KdIndex::DynamicTree {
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

  explicit DynamicTree(const CompiledMetric& metric) : dim_(metric.dim), leaf_boxes_(2 * dim_) {
    box_.Clear(metric);
  }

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
  size_t Bytes() const {
    return nodes_.Bytes() + leaves_.Bytes() + leaf_boxes_.Bytes() + box_.Bytes() +
           (free_nodes_.capacity() + free_leaves_.capacity()) * sizeof(int32_t);
  }
  void Clear(const CompiledMetric& metric) {
    nodes_.clear();
    leaves_.clear();
    leaf_boxes_.clear();
    free_nodes_ = {};
    free_leaves_ = {};
    box_.Clear(metric);
    root_ = 0;
    size_ = 0;
    chained_ = 0;
  }

  // Removes `slot` (in this tree, precondition; its input still readable) from its leaf: the
  // last slot of the chain takes its place, and a leaf left empty goes with its parent node,
  // whose other child takes the parent's place. Bounds and boxes are not narrowed (they stay
  // supersets of their points, so pruning stays exact); what they lose in tightness the
  // inserts that follow a robot's trajectories back into a region refill.
  void Erase(const SampleStore& store, Slot slot) {
    [[maybe_unused]] const EraseResult result = Erase(store, store.input(slot), slot, &root_);
    assert(result != EraseResult::kNotFound);
    if (--size_ == 0) {
      // Keeps the box: Clear would need the metric, and an empty tree is never searched.
      nodes_.clear();
      leaves_.clear();
      leaf_boxes_.clear();
      free_nodes_ = {};
      free_leaves_ = {};
      root_ = 0;
      chained_ = 0;
    }
  }

  void Insert(const SampleStore& store, const CompiledMetric& metric, Slot slot) {
    const double* x = store.input(slot);
    box_.Extend(x);
    if (size_++ == 0) {
      root_ = ~NewLeaf();
      Append(store, ~root_, slot);
      return;
    }
    Child* link = &root_;
    int depth = 0;
    while (*link >= 0) {
      Node& node = nodes_[*link];
      const double v = x[node.dim];
      bool left;
      if (v <= node.divlow) {
        left = true;
      } else if (v >= node.divhigh) {
        left = false;
      } else {
        left = v - node.divlow < node.divhigh - v;
        if (left) {
          node.divlow = RoundUp(v);
        } else {
          node.divhigh = RoundDown(v);
        }
      }
      link = left ? &node.left : &node.right;
      ++depth;
    }
    const int32_t leaf = ~*link;
    if (leaves_[leaf].count() < kDynLeafSize || leaves_[leaf].next >= 0 || depth >= kMaxDynDepth ||
        !Split(store, metric, link, slot)) {
      Append(store, leaf, slot);
    }
  }

 private:
  enum class EraseResult { kNotFound, kErased, kLeafEmptied };

  // Looks for `slot` at input `x` in the subtree `*link` refers to. A value equal to both
  // bounds of a split (after their float rounding) may sit on either side: both are tried.
  EraseResult Erase(const SampleStore& store, const double* x, Slot slot, Child* link) {
    if (*link < 0) return EraseFromLeaf(store, ~*link, slot);
    const int32_t index = *link;
    Node& node = nodes_[index];
    const double v = x[node.dim];
    for (Child* side : {&node.left, &node.right}) {
      if (side == &node.left ? !(v <= node.divlow) : !(v >= node.divhigh)) continue;
      const EraseResult result = Erase(store, x, slot, side);
      if (result == EraseResult::kNotFound) continue;
      if (result == EraseResult::kLeafEmptied) {
        free_leaves_.push_back(~*side);
        *link = side == &node.left ? node.right : node.left;
        free_nodes_.push_back(index);
      } else if (node.left < 0 && node.right < 0) {
        MergeLeaves(link);
      }
      return EraseResult::kErased;
    }
    return EraseResult::kNotFound;
  }

  // Two unchained leaf children that together hold at most kMergeAtMost slots become one leaf
  // in their parent's place: a memory whose old samples leave (FIFO) keeps its leaves filled
  // instead of accumulating thin ones (measured on the FIFO of BM_IndexBytes with leaves of 16:
  // 19.1 bytes per sample without merging, 17.3 merging at 12 slots, 16.7 at 14 or 16). Below
  // a full leaf, so that a merged leaf does not split again at the next insert.
  void MergeLeaves(Child* link) {
    const Node& node = nodes_[*link];
    Leaf& left = leaves_[~node.left];
    const Leaf& right = leaves_[~node.right];
    const int32_t left_count = left.count(), right_count = right.count();
    if (left.next >= 0 || right.next >= 0 || left_count + right_count > kMergeAtMost) return;
    float* box = leaf_boxes_.row(~node.left);
    const float* other = leaf_boxes_.row(~node.right);
    for (int d = 0; d < dim_; ++d) {
      box[d] = std::min(box[d], other[d]);
      box[dim_ + d] = std::max(box[dim_ + d], other[dim_ + d]);
    }
    std::copy_n(right.slots, right_count, left.slots + left_count);
    free_leaves_.push_back(~node.right);
    free_nodes_.push_back(*link);
    *link = node.left;
  }

  EraseResult EraseFromLeaf(const SampleStore& store, int32_t head, Slot slot) {
    int32_t record = head, last = head, before_last = -1;
    int32_t at = -1, found_in = -1;
    for (; record >= 0; record = leaves_[record].next) {
      const Leaf& l = leaves_[record];
      for (int32_t i = 0; i < kDynLeafSize && at < 0; ++i) {
        if (l.slots[i] == slot) at = i, found_in = record;
      }
      if (l.next >= 0) before_last = record;
      last = record;
    }
    if (at < 0) return EraseResult::kNotFound;
    Leaf& tail = leaves_[last];
    const int32_t tail_end = tail.count() - 1;
    const Slot moved = tail.slots[tail_end];
    tail.slots[tail_end] = kNoSlot;
    if (found_in != last || at != tail_end) {
      leaves_[found_in].slots[at] = moved;
      if (found_in != head) ExtendLeafBox(found_in, store.input(moved));
    }
    if (last != head) {
      --chained_;
      if (tail_end == 0) {
        leaves_[before_last].next = -1;
        free_leaves_.push_back(last);
      }
    }
    return leaves_[head].slots[0] == kNoSlot ? EraseResult::kLeafEmptied : EraseResult::kErased;
  }

  int32_t NewLeaf() {
    int32_t leaf;
    if (!free_leaves_.empty()) {
      leaf = free_leaves_.back();
      free_leaves_.pop_back();
    } else {
      leaves_.push_back(Leaf{});
      leaf_boxes_.push_back();
      leaf = static_cast<int32_t>(leaves_.size() - 1);
    }
    leaves_[leaf].Clear();
    ClearBox(leaf_boxes_.row(leaf));
    return leaf;
  }

  Child NewNode(const Node& node) {
    if (free_nodes_.empty()) {
      nodes_.push_back(node);
      return static_cast<Child>(nodes_.size() - 1);
    }
    const Child index = free_nodes_.back();
    free_nodes_.pop_back();
    nodes_[index] = node;
    return index;
  }

  void ClearBox(float* box) const {
    std::fill_n(box, dim_, std::numeric_limits<float>::infinity());
    std::fill_n(box + dim_, dim_, -std::numeric_limits<float>::infinity());
  }

  void ExtendLeafBox(int32_t leaf, const double* x) {
    float* box = leaf_boxes_.row(leaf);
    for (int d = 0; d < dim_; ++d) {
      box[d] = std::min(box[d], RoundDown(x[d]));
      box[dim_ + d] = std::max(box[dim_ + d], RoundUp(x[d]));
    }
  }

  // Appends to the chain starting at `leaf`. The first record's box covers the whole chain;
  // every later record has its own box too, so that a search prunes most of a long chain
  // record by record.
  void Append(const SampleStore& store, int32_t leaf, Slot slot) {
    const double* x = store.input(slot);
    ExtendLeafBox(leaf, x);
    const int32_t head = leaf;
    while (leaves_[leaf].slots[kDynLeafSize - 1] != kNoSlot) {
      if (leaves_[leaf].next < 0) {
        const int32_t added = NewLeaf();
        leaves_[leaf].next = added;
      }
      leaf = leaves_[leaf].next;
    }
    if (leaf != head) {
      ExtendLeafBox(leaf, x);
      ++chained_;
    }
    leaves_[leaf].slots[leaves_[leaf].count()] = slot;
  }

  // Splits the full, unchained leaf that `link` refers to, plus `slot`, at the median of the
  // dimension of largest scaled spread; `link` then refers to the new node. False (nothing
  // changed) when all the points coincide.
  bool Split(const SampleStore& store, const CompiledMetric& metric, Child* link, Slot slot) {
    Slot slots[kDynLeafSize + 1];
    const int32_t leaf = ~*link;
    std::copy_n(leaves_[leaf].slots, kDynLeafSize, slots);
    slots[kDynLeafSize] = slot;
    int best_dim = 0;
    double best_spread = 0.0;
    for (int d = 0; d < metric.dim; ++d) {
      double lo = kInf, hi = -kInf;
      for (Slot s : slots) {
        lo = std::min(lo, store.input(s)[d]);
        hi = std::max(hi, store.input(s)[d]);
      }
      const double spread = (hi - lo) * metric.scales[d];
      if (spread > best_spread) {
        best_spread = spread;
        best_dim = d;
      }
    }
    if (!(best_spread > 0.0)) return false;
    double keys[kDynLeafSize + 1];
    for (int i = 0; i <= kDynLeafSize; ++i) keys[i] = store.input(slots[i])[best_dim];
    std::sort(keys, keys + kDynLeafSize + 1);
    double split = keys[kDynLeafSize / 2];
    // Both sides must be non-empty: left holds values < split, right values >= split.
    if (split == keys[0]) split = *std::upper_bound(keys, keys + kDynLeafSize + 1, keys[0]);

    const int32_t right_leaf = NewLeaf();
    leaves_[leaf].Clear();
    ClearBox(leaf_boxes_.row(leaf));
    int32_t count[2] = {0, 0};
    for (Slot s : slots) {
      const bool right = !(store.input(s)[best_dim] < split);
      const int32_t target = right ? right_leaf : leaf;
      leaves_[target].slots[count[right]++] = s;
      ExtendLeafBox(target, store.input(s));
    }
    const double divlow = *(std::lower_bound(keys, keys + kDynLeafSize + 1, split) - 1);
    *link = NewNode(
        {RoundUp(divlow), RoundDown(split), ~leaf, ~right_leaf, static_cast<uint32_t>(best_dim)});
    return true;
  }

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
class KdIndex::Builder {
 public:
  Builder(const SampleStore& store, const CompiledMetric& metric, const Bits& dead,
          const Bits& fresh)
      : store_(store), metric_(metric), dead_(dead), fresh_(fresh), copy_end_(store.slot_end()) {
    tree_.perm.reserve(store.size());
    tree_.box.Clear(metric);
  }

  // The work a build of the store's current samples takes, in Step budget units.
  static int64_t EstimatedWork(const SampleStore& store, const CompiledMetric& metric) {
    const int dim = metric.dim;
    const int64_t n = static_cast<int64_t>(store.size());
    const int levels = LevelsFor(store.size());
    const int64_t nodes = (int64_t{1} << levels) - 1;
    return store.slot_end() + n * (3 * levels + 1 + (metric.periodic ? dim : 0)) + n / 2 * levels +
           nodes * kDimSamples * dim;
  }

  // Does about `budget` units of work (one unit: a slot copied or a key read). True when
  // the tree is complete.
  bool Step(int64_t budget) {
    while (budget > 0) {
      int64_t work;
      if (copying_) {
        work = Copy(budget);
      } else if (selecting_) {
        work = Select(budget);
      } else if (tasks_.empty()) {
        return true;
      } else {
        work = StartTask();
      }
      budget -= work;
      work_done_ += work;
    }
    return !copying_ && !selecting_ && tasks_.empty();
  }

  // The whole build at once (no budget: a synchronous rebuild). Step's tree, but each node's
  // median is found by std::nth_element over (key, slot) pairs gathered once per node: one read
  // of the store per slot and level instead of one per comparison of the resumable quickselect,
  // whose reads of scattered slots miss the cache (2-3x faster at 1e6); and a median that
  // repeats on both sides is split off (SplitOffTies), which Step's budgeted passes do not do.
  // Precondition: no Step was done.
  void BuildAll() {
    assert(work_done_ == 0);
    work_done_ += Copy(std::numeric_limits<int64_t>::max());
    struct KeySlot {
      double key;
      Slot slot;
    };
    std::vector<KeySlot> keys;
    while (!tasks_.empty()) {
      work_done_ += PopTask();
      const Slot count = task_.end - task_.begin;
      keys.resize(count);
      for (Slot i = 0; i < count; ++i) {
        const Slot s = tree_.perm[task_.begin + i];
        keys[i] = {store_.input(s)[dim_], s};
      }
      const Slot half = count / 2;
      std::nth_element(keys.begin(), keys.begin() + half, keys.end(),
                       [](const KeySlot& a, const KeySlot& b) { return a.key < b.key; });
      divlow_ = -kInf;
      for (Slot i = 0; i < half; ++i) divlow_ = std::max(divlow_, keys[i].key);
      divhigh_ = keys[half].key;
      Slot mid = half;
      if (divlow_ == divhigh_) {
        // Each side keeps at least a slot per leaf below it, so that no leaf is left empty.
        const Slot leaves_below = Slot{1} << (tree_.levels - task_.level - 1);
        mid = SplitOffTies(keys.data(), count, std::max(count / 4, leaves_below));
      }
      for (Slot i = 0; i < count; ++i) tree_.perm[task_.begin + i] = keys[i].slot;
      work_done_ += int64_t{count} * 3;
      median_ = task_.begin + mid;
      FinishTask();
    }
  }

  // Units of work done by every Step so far.
  int64_t work_done() const { return work_done_; }

  // A median value v that repeats on both sides of the halving point (a discrete input, such as
  // an action, split there) gives divlow = divhigh = v, and a query at v, the usual case for a
  // discrete input, must search both sides. Moves the split to one end of the run of v instead,
  // the end nearer the middle, when that keeps at least `min_side` (>= 1) slots on each side;
  // returns the split index and sets divlow_ and divhigh_. `keys` is partitioned around
  // keys[count / 2] (nth_element).
  template <typename KeySlot>
  Slot SplitOffTies(KeySlot* keys, Slot count, Slot min_side) {
    const Slot half = count / 2;
    const double v = keys[half].key;
    const Slot first = static_cast<Slot>(
        std::partition(keys, keys + half, [v](const KeySlot& k) { return k.key < v; }) - keys);
    const Slot last = static_cast<Slot>(
        std::partition(keys + half, keys + count, [v](const KeySlot& k) { return k.key == v; }) -
        keys);
    const bool first_ok = first >= min_side;
    const bool last_ok = count - last >= min_side;
    if (first_ok && (!last_ok || half - first <= last - half)) {
      divlow_ = -kInf;
      for (Slot i = 0; i < first; ++i) divlow_ = std::max(divlow_, keys[i].key);
      return first;  // divhigh_ stays v
    }
    if (last_ok) {
      divhigh_ = kInf;
      for (Slot i = last; i < count; ++i) divhigh_ = std::min(divhigh_, keys[i].key);
      return last;  // divlow_ stays v
    }
    return half;
  }

  StaticTree TakeTree() { return std::move(tree_); }
  // Tombstoned slots the snapshot left out: unreferenced once the new tree replaces the old.
  const std::vector<Slot>& unreferenced() const { return unreferenced_; }
  size_t Bytes() const {
    return tree_.Bytes() + unreferenced_.capacity() * sizeof(Slot) +
           tasks_.capacity() * sizeof(Task);
  }

 private:
  struct Task {
    uint32_t node;
    Slot begin;
    Slot end;
    int level;
  };

  double Key(size_t i) const { return store_.input(tree_.perm[i])[dim_]; }

  int64_t Copy(int64_t budget) {
    // min(end, cursor + budget) without overflowing on an unlimited budget.
    const Slot stop = cursor_ + static_cast<Slot>(std::min<int64_t>(copy_end_ - cursor_, budget));
    const int64_t work = stop - cursor_;
    for (; cursor_ < stop; ++cursor_) {
      if (fresh_.Get(cursor_)) continue;
      if (dead_.Get(cursor_)) {
        unreferenced_.push_back(cursor_);
      } else if (store_.id(cursor_) != kNoId) {
        tree_.perm.push_back(cursor_);
        tree_.box.Extend(store_.input(cursor_));
      }
    }
    if (cursor_ == copy_end_) {
      copying_ = false;
      const size_t n = tree_.perm.size();
      tree_.levels = LevelsFor(n);
      tree_.num_nodes = (size_t{1} << tree_.levels) - 1;
      tree_.nodes.reset(new StaticTree::Node[tree_.num_nodes]);
      if (tree_.levels > 0) tasks_.push_back({0, 0, static_cast<Slot>(n), 0});
    }
    return std::max<int64_t>(work, 1);
  }

  // Pops a node, chooses its split dimension and starts the quickselect of its median.
  int64_t StartTask() {
    const int64_t work = PopTask();
    median_ = task_.begin + (task_.end - task_.begin) / 2;
    lo_ = task_.begin;
    hi_ = task_.end - 1;
    selecting_ = true;
    StartPartition();
    return work;
  }

  // Pops a node into task_ and chooses its split dimension, dim_.
  int64_t PopTask() {
    task_ = tasks_.back();
    tasks_.pop_back();
    const Slot count = task_.end - task_.begin;
    const int samples = static_cast<int>(std::min<Slot>(count, kDimSamples));
    double best_spread = -1.0;
    for (int d = 0; d < metric_.dim; ++d) {
      double lo = kInf, hi = -kInf;
      for (int i = 0; i < samples; ++i) {
        const double v = store_.input(tree_.perm[task_.begin + size_t(count) * i / samples])[d];
        lo = std::min(lo, v);
        hi = std::max(hi, v);
      }
      const double spread = (hi - lo) * metric_.scales[d];
      if (spread > best_spread) {
        best_spread = spread;
        dim_ = d;
      }
    }
    return int64_t{samples} * metric_.dim;
  }

  uint64_t NextRandom() {
    uint64_t z = (rng_ += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }

  // Hoare partition of [lo_, hi_] around the median of three random keys, moved to lo_ so
  // that the partition point j stays below hi_ and every round shrinks the range.
  void StartPartition() {
    const uint64_t span = uint64_t{hi_} - lo_ + 1;
    size_t c[3];
    for (size_t& ci : c) ci = lo_ + NextRandom() % span;
    auto key_less = [&](size_t a, size_t b) { return Key(a) < Key(b); };
    if (key_less(c[1], c[0])) std::swap(c[0], c[1]);
    if (key_less(c[2], c[1])) std::swap(c[1], c[2]);
    if (key_less(c[1], c[0])) std::swap(c[0], c[1]);
    std::swap(tree_.perm[lo_], tree_.perm[c[1]]);
    pivot_ = Key(lo_);
    i_ = lo_;
    j_ = hi_;
    phase_ = Phase::kAdvanceI;
  }

  // Runs the current quickselect for about `budget` comparisons.
  int64_t Select(int64_t budget) {
    int64_t used = 0;
    while (used < budget) {
      if (phase_ == Phase::kScanLeft) return used + ScanLeft(budget - used);
      if (phase_ == Phase::kAdvanceI) {
        while (used < budget && Key(i_) < pivot_) ++i_, ++used;
        if (used >= budget) break;
        phase_ = Phase::kAdvanceJ;
      }
      if (phase_ == Phase::kAdvanceJ) {
        while (used < budget && Key(j_) > pivot_) --j_, ++used;
        if (used >= budget) break;
        phase_ = Phase::kSwap;
      }
      ++used;
      if (i_ < j_) {
        std::swap(tree_.perm[i_], tree_.perm[j_]);
        ++i_;
        --j_;
        phase_ = Phase::kAdvanceI;
        continue;
      }
      // [lo_, j_] <= pivot <= [j_ + 1, hi_]: keep the side holding the median.
      if (median_ <= j_) {
        hi_ = j_;
      } else {
        lo_ = j_ + 1;
      }
      if (lo_ >= hi_) {
        // The median is in place; divlow is the max of the left half, found by a scan.
        phase_ = Phase::kScanLeft;
        i_ = task_.begin;
        divlow_ = -kInf;
        continue;
      }
      StartPartition();
    }
    return std::max<int64_t>(used, 1);
  }

  // Scans the left half for its max for about `budget` keys; finishes the node at the end.
  int64_t ScanLeft(int64_t budget) {
    const Slot stop = i_ + static_cast<Slot>(std::min<int64_t>(median_ - i_, budget));
    const int64_t work = stop - i_;
    for (; i_ < stop; ++i_) divlow_ = std::max(divlow_, Key(i_));
    if (i_ == median_) {
      divhigh_ = Key(median_);
      FinishTask();
    }
    return std::max<int64_t>(work, 1);
  }

  void FinishTask() {
    selecting_ = false;
    tree_.nodes[task_.node] = {RoundUp(divlow_), RoundDown(divhigh_), static_cast<uint32_t>(dim_),
                               median_};
    if (task_.level + 1 < tree_.levels) {
      const uint32_t right = static_cast<uint32_t>(tree_.RightChild(task_.node, task_.level));
      tasks_.push_back({right, median_, task_.end, task_.level + 1});
      tasks_.push_back({task_.node + 1, task_.begin, median_, task_.level + 1});
    }
  }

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

// One query's traversal, as in nanoflann: each dimension's contribution to the current cell's
// lower bound and the bound itself, updated incrementally (a child differs from its parent in
// the split dimension only). The nearer child is entered with the parent's bound, the farther
// one only if the bound through the split gap can still beat the K-th distance. Periodic
// dimensions also track the cell's [lo, hi], whose circular gap can shrink the other way round.
struct KdIndex::Search {
  template <Norm kNorm, bool kPeriodic, int kDim>
  struct Walker {
    const CompiledMetric& m;
    const SampleStore& store;
    const Bits& dead;
    bool any_dead;
    const double* q;
    KnnSet<kNorm>& set;
    double* lo;
    double* hi;
    double* contrib;

    void Reset(const PeriodicBox& box) {
      std::fill_n(contrib, m.dim, 0.0);
      if (kPeriodic) {
        std::copy(box.lo.begin(), box.lo.end(), lo);
        std::copy(box.hi.begin(), box.hi.end(), hi);
      }
    }

    static double Replace(double bound, double old_c, double c) {
      return kNorm == Norm::kLinf ? std::max(bound, c) : bound - old_c + c;
    }

    void Visit(Slot s) {
      if (any_dead && dead.Get(s)) return;
      const double raw = RawDistance<kNorm, kPeriodic, kDim>(m, q, store.input(s), set.limit());
      if (raw <= set.limit()) {
        set.Offer(raw, s);
        // A neighbour's output and id are read after the search (the fit, Extract): start
        // loading them now, so that their cache misses overlap the rest of the search.
        __builtin_prefetch(store.output(s));
        __builtin_prefetch(store.id_address(s));
      }
    }

    // The lower bound of the distance from q to a box (dim lows, then dim highs).
    double BoxBound(const float* box) const {
      const int dim = kDim > 0 ? kDim : m.dim;
      double acc = 0.0;
      for (int d = 0; d < dim; ++d) {
        const double lo_d = box[d], hi_d = box[dim + d];
        double gap;
        if (kPeriodic && m.periods[d] > 0.0) {
          gap = CircularGap(q[d], lo_d, hi_d, m.periods[d]);
        } else {
          gap = q[d] < lo_d ? lo_d - q[d] : (q[d] > hi_d ? q[d] - hi_d : 0.0);
        }
        acc = NormOps<kNorm>::Add(acc, NormOps<kNorm>::Term(gap * m.scales[d]));
      }
      return acc;
    }

    // A node whose left side holds values <= divlow and right side values >= divhigh in
    // dimension d; left(b) and right(b) enter a side with lower bound b.
    template <typename Left, typename Right>
    void Node(int d, double divlow, double divhigh, double bound, Left&& left, Right&& right) {
      if (kPeriodic && m.periods[d] > 0.0) {
        PeriodicNode(d, divlow, divhigh, bound, left, right);
        return;
      }
      const double v = q[d];
      // Bounds rounded outward may overlap by an ulp: a negative gap counts as none.
      const double below = v - divlow, above = divhigh - v;
      const double old_c = contrib[d];
      // The nearer side first; q lies on its side of the gap, so the farther side's gap in d is
      // the distance to its bound, never below the parent's.
      if (below < above) {
        left(bound);
        const double c = NormOps<kNorm>::Term(std::max(above, 0.0) * m.scales[d]);
        const double b = Replace(bound, old_c, c);
        if (b > set.limit()) return;
        contrib[d] = c;
        right(b);
      } else {
        right(bound);
        const double c = NormOps<kNorm>::Term(std::max(below, 0.0) * m.scales[d]);
        const double b = Replace(bound, old_c, c);
        if (b > set.limit()) return;
        contrib[d] = c;
        left(b);
      }
      contrib[d] = old_c;
    }

    template <typename Left, typename Right>
    void PeriodicNode(int d, double divlow, double divhigh, double bound, Left& left,
                      Right& right) {
      const double lo0 = lo[d], hi0 = hi[d], old_c = contrib[d];
      const double p = m.periods[d];
      const double cl = NormOps<kNorm>::Term(CircularGap(q[d], lo0, divlow, p) * m.scales[d]);
      const double cr = NormOps<kNorm>::Term(CircularGap(q[d], divhigh, hi0, p) * m.scales[d]);
      auto enter = [&](double c, bool is_left) {
        const double b = Replace(bound, old_c, c);
        if (b > set.limit()) return;
        contrib[d] = c;
        if (is_left) {
          hi[d] = divlow;
          left(b);
          hi[d] = hi0;
        } else {
          lo[d] = divhigh;
          right(b);
          lo[d] = lo0;
        }
      };
      enter(std::min(cl, cr), cl <= cr);
      enter(std::max(cl, cr), cl > cr);
      contrib[d] = old_c;
    }

    void Static(const StaticTree& t, size_t node, Slot begin, Slot end, int level, double bound) {
      if (level == t.levels) {
        for (Slot i = begin; i < end; ++i) __builtin_prefetch(store.input(t.perm[i]));
        for (Slot i = begin; i < end; ++i) Visit(t.perm[i]);
        return;
      }
      const StaticTree::Node& n = t.nodes[node];
      Node(
          n.dim, n.divlow, n.divhigh, bound,
          [&](double b) { Static(t, node + 1, begin, n.mid, level + 1, b); },
          [&](double b) { Static(t, t.RightChild(node, level), n.mid, end, level + 1, b); });
    }

    void Dynamic(const DynamicTree& t, DynamicTree::Child child, double bound) {
      if (child < 0) {
        if (BoxBound(t.leaf_box(~child)) > set.limit()) return;
        for (int32_t leaf = ~child; leaf >= 0; leaf = t.leaves()[leaf].next) {
          if (leaf != ~child && BoxBound(t.leaf_box(leaf)) > set.limit()) continue;
          const DynamicTree::Leaf& l = t.leaves()[leaf];
          // The slots' inputs are scattered over the store: request them all before the first
          // distance needs one, so that their cache misses overlap.
          int32_t n = 0;
          for (; n < kDynLeafSize && l.slots[n] != kNoSlot; ++n) {
            __builtin_prefetch(store.input(l.slots[n]));
          }
          for (int32_t i = 0; i < n; ++i) Visit(l.slots[i]);
        }
        return;
      }
      const DynamicTree::Node& n = t.nodes()[child];
      Node(
          n.dim, n.divlow, n.divhigh, bound, [&](double b) { Dynamic(t, n.left, b); },
          [&](double b) { Dynamic(t, n.right, b); });
    }
  };

  const KdIndex& index;
  const double* query;
  int k;
  std::vector<Neighbor>* out;

  template <Norm kNorm, bool kPeriodic, int kDim>
  void Run() const {
    const CompiledMetric& m = *index.metric_;
    KnnSet<kNorm> set(*index.store_, k);
    absl::InlinedVector<double, 48> cells(3 * size_t(m.dim));
    Walker<kNorm, kPeriodic, kDim> w{
        m,   *index.store_, *index.dead_,         index.tombstones_ > 0,   query,
        set, cells.data(),  cells.data() + m.dim, cells.data() + 2 * m.dim};
    const StaticTree& main = *index.main_;
    auto search_main = [&] {
      if (main.perm.empty()) return;
      w.Reset(main.box);
      w.Static(main, 0, 0, static_cast<Slot>(main.perm.size()), 0, 0.0);
    };
    auto search_dynamic = [&] {
      for (const DynamicTree* t : {index.pending_.get(), index.active_.get()}) {
        if (t->empty()) continue;
        w.Reset(t->box());
        w.Dynamic(*t, t->root(), 0.0);
      }
    };
    const bool main_first = index.main_first_.load(std::memory_order_relaxed);
    if (main_first) {
      search_main();
    } else {
      search_dynamic();
    }
    const Slot first_nearest = set.Nearest();
    if (main_first) {
      search_dynamic();
    } else {
      search_main();
    }
    if (!main.perm.empty() && !(index.pending_->empty() && index.active_->empty())) {
      index.LearnOrder(set.Nearest() != first_nearest);
    }
    set.Extract(out);
  }
};

KdIndex::KdIndex(SampleStore* store, const CompiledMetric* metric)
    : store_(store),
      metric_(metric),
      main_(std::make_unique<StaticTree>()),
      active_(std::make_unique<DynamicTree>(*metric)),
      pending_(std::make_unique<DynamicTree>(*metric)),
      dead_(std::make_unique<Bits>()),
      fresh_(std::make_unique<Bits>()),
      unindexed_(std::make_unique<Bits>()) {}

KdIndex::~KdIndex() = default;

void KdIndex::Insert(Slot slot) {
  assert(!dead_->Get(slot));
  if (deferred_) {
    unindexed_->Set(slot);
    last_mutation_work_ = 0;
    return;
  }
  IndexSlot(slot);
  AfterMutation();
}

void KdIndex::IndexSlot(Slot slot) {
  fresh_->Set(slot);
  (builder_ != nullptr ? pending_ : active_)->Insert(*store_, *metric_, slot);
}

void KdIndex::Remove(Slot slot) {
  if (deferred_) {
    last_mutation_work_ = 0;
    if (unindexed_->Get(slot)) {
      unindexed_->Clear(slot);
      store_->Release(slot);
    } else {
      dead_->Set(slot);  // in a tree: released by the Rebuild that ends the deferral
      ++tombstones_;
    }
    return;
  }
  // A slot of the dynamic tree that takes inserts leaves it at once and goes back to the store;
  // one that the main tree or a build in progress refers to is tombstoned.
  if (fresh_->Get(slot)) {
    (builder_ != nullptr ? pending_ : active_)->Erase(*store_, slot);
    fresh_->Clear(slot);
    store_->Release(slot);
  } else {
    dead_->Set(slot);
    ++tombstones_;
  }
  AfterMutation();
}

void KdIndex::AfterMutation() {
  last_mutation_work_ = 0;
  if (builder_ != nullptr) {
    const int64_t before = builder_->work_done();
    const bool done = builder_->Step(step_budget_);
    last_mutation_work_ = builder_->work_done() - before;
    if (done) FinishBuild();
    return;
  }
  const double live = static_cast<double>(store_->size());
  const bool tombstoned = tombstones_ > kMinPending && tombstones_ > kTombstoneFraction * live;
  const bool chained = active_->chained() > kChainedFraction * live &&
                       active_->size() >= kChainRebuildFraction * live;
  if (!tombstoned && !chained) return;
  StartBuild();
  if (store_->size() < kSyncBelow) {
    builder_->BuildAll();
    last_mutation_work_ = builder_->work_done();
    FinishBuild();
  } else {
    ++incremental_rebuilds_;
  }
}

void KdIndex::LearnOrder(bool second_supplied_nearest) const {
  constexpr int kFlipVotes = 16;
  int votes = order_votes_.load(std::memory_order_relaxed) + (second_supplied_nearest ? 1 : -1);
  if (votes >= kFlipVotes) {
    main_first_.store(!main_first_.load(std::memory_order_relaxed), std::memory_order_relaxed);
    votes = 0;
  }
  order_votes_.store(std::max(votes, 0), std::memory_order_relaxed);
}

void KdIndex::StartBuild() {
  fresh_->ClearAll();  // active_'s slots are the snapshot's now
  builder_ = std::make_unique<Builder>(*store_, *metric_, *dead_, *fresh_);
  const int64_t work = Builder::EstimatedWork(*store_, *metric_);
  const int64_t mutations = std::max<int64_t>(1, store_->size() / kBuildSpread);
  step_budget_ = std::max(kMinStepBudget, work / mutations + 1);
}

void KdIndex::FinishBuild() {
  *main_ = builder_->TakeTree();
  for (Slot s : builder_->unreferenced()) {
    dead_->Clear(s);
    store_->Release(s);
  }
  tombstones_ -= builder_->unreferenced().size();
  builder_.reset();
  active_->Clear(*metric_);
  std::swap(active_, pending_);
  ++rebuilds_;
}

void KdIndex::DeferIndexing() {
  if (deferred_) return;
  if (builder_ != nullptr) {
    builder_->Step(std::numeric_limits<int64_t>::max());
    FinishBuild();
  }
  deferred_ = true;
}

void KdIndex::InsertDeferred() {
  if (!deferred_) return;
  deferred_ = false;
  const std::unique_ptr<Bits> deferred = std::move(unindexed_);
  unindexed_ = std::make_unique<Bits>();
  // No build runs under a deferral (DeferIndexing finished any), and none may start until every
  // deferred slot is in the dynamic tree: a build's snapshot takes every live slot that is not
  // fresh, so one started part way through would also take the slots not inserted yet, which
  // would then sit in two trees. The rebuild rule is applied once, after the last insert.
  assert(builder_ == nullptr);
  store_->ForEachById([&](Slot s) {
    if (deferred->Get(s)) IndexSlot(s);
  });
  AfterMutation();
}

void KdIndex::Rebuild() {
  if (builder_ != nullptr) {
    builder_->Step(std::numeric_limits<int64_t>::max());
    FinishBuild();
  }
  if (deferred_) {
    // The builder's snapshot takes every live slot from the store, the deferred ones included.
    deferred_ = false;
    unindexed_ = std::make_unique<Bits>();
  } else if (active_->size() == 0 && tombstones_ == 0) {
    return;
  }
  StartBuild();
  builder_->BuildAll();
  FinishBuild();
}

void KdIndex::FindNearest(const double* query, int k, std::vector<Neighbor>* out) const {
  assert(!deferred_);
  out->clear();
  if (k <= 0 || store_->size() == 0) return;
  DispatchMetric(*metric_, Search{*this, query, k, out});
}

size_t KdIndex::IndexBytes() const {
  return main_->Bytes() + active_->Bytes() + pending_->Bytes() + dead_->Bytes() + fresh_->Bytes() +
         unindexed_->Bytes() + (builder_ != nullptr ? builder_->Bytes() : 0);
}

KdIndexStats KdIndex::stats() const {
  KdIndexStats s;
  s.rebuilds = rebuilds_;
  s.incremental_rebuilds = incremental_rebuilds_;
  s.main_size = main_->perm.size();
  s.dynamic_size = active_->size() + pending_->size();
  s.tombstones = tombstones_;
  s.building = builder_ != nullptr;
  s.main_first = main_first_.load(std::memory_order_relaxed);
  s.last_mutation_work = last_mutation_work_;
  s.step_budget = step_budget_;
  return s;
}

}  // namespace dynamem
