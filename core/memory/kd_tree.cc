#include "core/memory/kd_tree.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/container/inlined_vector.h"

namespace dynamem {
namespace {

constexpr int kLeafSize = 10;        // main tree: at most this many slots per leaf
constexpr int kDynLeafSize = 16;     // dynamic tree: slots per leaf record
constexpr int kMaxDynDepth = 48;     // dynamic leaves this deep chain instead of splitting
constexpr size_t kSyncBelow = 4096;  // smaller memories rebuild at once
constexpr size_t kMinPending = 32;   // never rebuild for fewer dynamic samples + tombstones
constexpr double kRebuildFraction = 0.5;
constexpr size_t kBuildSpread = 8;  // an incremental build ends within live / 8 mutations
constexpr int64_t kMinStepBudget = 256;
constexpr int kDimSamples = 32;  // points sampled per node to choose its split dimension
constexpr double kInf = std::numeric_limits<double>::infinity();

// Levels of the implicit main tree over n slots: the fewest with leaves of <= kLeafSize slots.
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
  std::vector<Slot> perm;
  int levels = 0;
  // Node i (heap order: children 2i+1, 2i+2) covers a slot range; its left half (by halving)
  // has values <= split[i] in dimension dim[i], its right half values >= split[i].
  std::vector<double> split;
  std::vector<uint16_t> dim;

  size_t Bytes() const {
    return perm.capacity() * sizeof(Slot) + split.capacity() * sizeof(double) +
           dim.capacity() * sizeof(uint16_t);
  }
};

class KdIndex::DynamicTree {
 public:
  struct Node {
    double split;
    int32_t left;  // < 0: a leaf, whose record is `right`
    int32_t right;
    uint32_t dim;
  };
  struct Leaf {
    Slot slots[kDynLeafSize];
    int32_t count;
    int32_t next;  // overflow chain, -1 at the end
  };

  size_t size() const { return size_; }
  const BlockVector<Node>& nodes() const { return nodes_; }
  const BlockVector<Leaf>& leaves() const { return leaves_; }
  size_t Bytes() const { return nodes_.Bytes() + leaves_.Bytes(); }
  void Clear() {
    nodes_.clear();
    leaves_.clear();
    size_ = 0;
  }

  void Insert(const SampleStore& store, const CompiledMetric& metric, Slot slot) {
    ++size_;
    if (nodes_.empty()) {
      nodes_.push_back({0.0, -1, NewLeaf(), 0});
      Append(nodes_[0].right, slot);
      return;
    }
    const double* x = store.input(slot);
    int32_t n = 0;
    int depth = 0;
    while (nodes_[n].left >= 0) {
      n = x[nodes_[n].dim] < nodes_[n].split ? nodes_[n].left : nodes_[n].right;
      ++depth;
    }
    const int32_t leaf = nodes_[n].right;
    if (leaves_[leaf].count < kDynLeafSize || leaves_[leaf].next >= 0 || depth >= kMaxDynDepth ||
        !Split(store, metric, n, slot)) {
      Append(leaf, slot);
    }
  }

 private:
  int32_t NewLeaf() {
    leaves_.push_back(Leaf{});
    leaves_.back().count = 0;
    leaves_.back().next = -1;
    return static_cast<int32_t>(leaves_.size() - 1);
  }

  void Append(int32_t leaf, Slot slot) {
    while (leaves_[leaf].count == kDynLeafSize) {
      if (leaves_[leaf].next < 0) {
        const int32_t added = NewLeaf();
        leaves_[leaf].next = added;
      }
      leaf = leaves_[leaf].next;
    }
    leaves_[leaf].slots[leaves_[leaf].count++] = slot;
  }

  // Splits the full, unchained leaf node `n` plus `slot` at the median of the dimension of
  // largest scaled spread. False (nothing changed) when all the points coincide.
  bool Split(const SampleStore& store, const CompiledMetric& metric, int32_t n, Slot slot) {
    Slot slots[kDynLeafSize + 1];
    const int32_t leaf = nodes_[n].right;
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
    leaves_[leaf].count = 0;
    for (Slot s : slots) {
      Leaf& target = leaves_[store.input(s)[best_dim] < split ? leaf : right_leaf];
      target.slots[target.count++] = s;
    }
    const int32_t left_node = static_cast<int32_t>(nodes_.size());
    nodes_.push_back({0.0, -1, leaf, 0});
    nodes_.push_back({0.0, -1, right_leaf, 0});
    nodes_[n] = {split, left_node, left_node + 1, static_cast<uint32_t>(best_dim)};
    return true;
  }

  BlockVector<Node> nodes_;
  BlockVector<Leaf> leaves_;
  size_t size_ = 0;
};

// Builds a StaticTree over every live slot not marked fresh, in bounded steps. The pivots of
// its quickselects come from a fixed-seed splitmix64 stream: the tree is a function of the data.
class KdIndex::Builder {
 public:
  Builder(const SampleStore& store, const CompiledMetric& metric, const Bits& dead,
          const Bits& fresh)
      : store_(store), metric_(metric), dead_(dead), fresh_(fresh), copy_end_(store.slot_end()) {
    tree_.perm.reserve(store.size());
  }

  // The work a build of the store's current samples takes, in Step budget units.
  static int64_t EstimatedWork(const SampleStore& store, int dim) {
    const int64_t n = static_cast<int64_t>(store.size());
    const int levels = LevelsFor(store.size());
    const int64_t nodes = (int64_t{1} << levels) - 1;
    return store.slot_end() + n * (3 * levels + 1) + nodes * kDimSamples * dim;
  }

  // Does about `budget` units of work (one unit: a slot copied or a key compared). True when
  // the tree is complete.
  bool Step(int64_t budget) {
    while (budget > 0) {
      if (copying_) {
        budget -= Copy(budget);
        continue;
      }
      if (!selecting_) {
        if (tasks_.empty()) return true;
        budget -= StartTask();
        continue;
      }
      budget -= Select(budget);
    }
    return !copying_ && !selecting_ && tasks_.empty();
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
    const Slot stop = static_cast<Slot>(std::min<int64_t>(copy_end_, int64_t{cursor_} + budget));
    const int64_t work = stop - cursor_;
    for (; cursor_ < stop; ++cursor_) {
      if (fresh_.Get(cursor_)) continue;
      if (dead_.Get(cursor_)) {
        unreferenced_.push_back(cursor_);
      } else if (store_.id(cursor_) != kNoId) {
        tree_.perm.push_back(cursor_);
      }
    }
    if (cursor_ == copy_end_) {
      copying_ = false;
      const size_t n = tree_.perm.size();
      tree_.levels = LevelsFor(n);
      const size_t nodes = (size_t{1} << tree_.levels) - 1;
      tree_.split.resize(nodes);
      tree_.dim.resize(nodes);
      if (tree_.levels > 0) tasks_.push_back({0, 0, static_cast<Slot>(n), 0});
    }
    return std::max<int64_t>(work, 1);
  }

  // Pops a node, chooses its split dimension and starts the quickselect of its median.
  int64_t StartTask() {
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
    median_ = task_.begin + count / 2;
    lo_ = task_.begin;
    hi_ = task_.end - 1;
    selecting_ = true;
    StartPartition();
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
        FinishTask();
        break;
      }
      StartPartition();
    }
    return std::max<int64_t>(used, 1);
  }

  void FinishTask() {
    selecting_ = false;
    tree_.split[task_.node] = store_.input(tree_.perm[median_])[dim_];
    tree_.dim[task_.node] = static_cast<uint16_t>(dim_);
    if (task_.level + 1 < tree_.levels) {
      tasks_.push_back({2 * task_.node + 2, median_, task_.end, task_.level + 1});
      tasks_.push_back({2 * task_.node + 1, task_.begin, median_, task_.level + 1});
    }
  }

  enum class Phase { kAdvanceI, kAdvanceJ, kSwap };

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
  Phase phase_ = Phase::kAdvanceI;
  uint64_t rng_ = 0x6b64747265655eedULL;
};

// One query's traversal state: the current cell [lo, hi] per dimension, each dimension's
// contribution to the cell's lower bound, and the bound itself, updated as in nanoflann (a
// child differs from its parent in the split dimension only).
struct KdIndex::Search {
  template <Norm kNorm, bool kPeriodic, int kDim>
  struct Walker {
    const CompiledMetric& m;
    const SampleStore& store;
    const Bits& dead;
    const double* q;
    KnnHeap<kNorm>& heap;
    double* lo;
    double* hi;
    double* contrib;
    double bound = 0.0;

    void Reset() {
      std::fill_n(lo, m.dim, -kInf);
      std::fill_n(hi, m.dim, kInf);
      std::fill_n(contrib, m.dim, 0.0);
      bound = 0.0;
    }

    double Contribution(int d, double cell_lo, double cell_hi) const {
      double gap;
      if (kPeriodic && m.periods[d] > 0.0) {
        gap = CircularGap(q[d], cell_lo, cell_hi, m.periods[d]);
      } else {
        gap = q[d] < cell_lo ? cell_lo - q[d] : (q[d] > cell_hi ? q[d] - cell_hi : 0.0);
      }
      return NormOps<kNorm>::Term(gap * m.scales[d]);
    }

    void Visit(Slot s) {
      if (dead.Get(s)) return;
      const double raw = RawDistance<kNorm, kPeriodic, kDim>(m, q, store.input(s), heap.limit());
      if (raw <= heap.limit()) heap.Offer(raw, s);
    }

    // Enters the children [lo, split] and [split, hi] of a node splitting dimension d, the one
    // with the smaller bound first, each only if its bound can still beat the K-th distance.
    template <typename Left, typename Right>
    void Children(int d, double split, Left&& left, Right&& right) {
      const double lo0 = lo[d], hi0 = hi[d], c0 = contrib[d], bound0 = bound;
      const double cl = Contribution(d, lo0, split);
      const double cr = Contribution(d, split, hi0);
      auto enter = [&](double c, bool is_left) {
        const double b = kNorm == Norm::kLinf ? std::max(bound0, c) : bound0 - c0 + c;
        if (b > heap.limit()) return;
        bound = b;
        contrib[d] = c;
        if (is_left) {
          hi[d] = split;
          left();
          hi[d] = hi0;
        } else {
          lo[d] = split;
          right();
          lo[d] = lo0;
        }
      };
      if (cl <= cr) {
        enter(cl, true);
        enter(cr, false);
      } else {
        enter(cr, false);
        enter(cl, true);
      }
      contrib[d] = c0;
      bound = bound0;
    }

    void Static(const StaticTree& t, size_t node, Slot begin, Slot end, int level) {
      if (level == t.levels) {
        for (Slot i = begin; i < end; ++i) Visit(t.perm[i]);
        return;
      }
      const Slot mid = begin + (end - begin) / 2;
      Children(
          t.dim[node], t.split[node], [&] { Static(t, 2 * node + 1, begin, mid, level + 1); },
          [&] { Static(t, 2 * node + 2, mid, end, level + 1); });
    }

    void Dynamic(const DynamicTree& t, int32_t node) {
      const DynamicTree::Node& n = t.nodes()[node];
      if (n.left < 0) {
        for (int32_t leaf = n.right; leaf >= 0; leaf = t.leaves()[leaf].next) {
          const DynamicTree::Leaf& l = t.leaves()[leaf];
          for (int32_t i = 0; i < l.count; ++i) Visit(l.slots[i]);
        }
        return;
      }
      Children(
          n.dim, n.split, [&] { Dynamic(t, n.left); }, [&] { Dynamic(t, n.right); });
    }
  };

  const KdIndex& index;
  const double* query;
  int k;
  std::vector<Neighbor>* out;

  template <Norm kNorm, bool kPeriodic, int kDim>
  void Run() const {
    const CompiledMetric& m = *index.metric_;
    KnnHeap<kNorm> heap(*index.store_, k);
    absl::InlinedVector<double, 48> cells(3 * size_t(m.dim));
    Walker<kNorm, kPeriodic, kDim> w{
        m,    *index.store_, *index.dead_,         query,
        heap, cells.data(),  cells.data() + m.dim, cells.data() + 2 * m.dim};
    const StaticTree& main = *index.main_;
    if (!main.perm.empty()) {
      w.Reset();
      w.Static(main, 0, 0, static_cast<Slot>(main.perm.size()), 0);
    }
    for (const DynamicTree* t : {index.active_.get(), index.pending_.get()}) {
      if (t->nodes().empty()) continue;
      w.Reset();
      w.Dynamic(*t, 0);
    }
    heap.Extract(out);
  }
};

KdIndex::KdIndex(SampleStore* store, const CompiledMetric* metric)
    : store_(store),
      metric_(metric),
      main_(std::make_unique<StaticTree>()),
      active_(std::make_unique<DynamicTree>()),
      pending_(std::make_unique<DynamicTree>()),
      dead_(std::make_unique<Bits>()),
      fresh_(std::make_unique<Bits>()) {}

KdIndex::~KdIndex() = default;

void KdIndex::Insert(Slot slot) {
  assert(!dead_->Get(slot));
  if (builder_ != nullptr) {
    fresh_->Set(slot);
    pending_->Insert(*store_, *metric_, slot);
  } else {
    active_->Insert(*store_, *metric_, slot);
  }
  AfterMutation();
}

void KdIndex::Remove(Slot slot) {
  dead_->Set(slot);
  ++tombstones_;
  AfterMutation();
}

void KdIndex::AfterMutation() {
  if (builder_ != nullptr) {
    if (builder_->Step(step_budget_)) FinishBuild();
    return;
  }
  const size_t stale = active_->size() + tombstones_;
  if (stale <= kMinPending || stale <= kRebuildFraction * store_->size()) return;
  StartBuild();
  if (store_->size() < kSyncBelow) {
    builder_->Step(std::numeric_limits<int64_t>::max());
    FinishBuild();
  } else {
    ++incremental_rebuilds_;
  }
}

void KdIndex::StartBuild() {
  builder_ = std::make_unique<Builder>(*store_, *metric_, *dead_, *fresh_);
  const int64_t work = Builder::EstimatedWork(*store_, metric_->dim);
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
  active_->Clear();
  std::swap(active_, pending_);
  fresh_->ClearAll();
  ++rebuilds_;
}

void KdIndex::Rebuild() {
  if (builder_ != nullptr) {
    builder_->Step(std::numeric_limits<int64_t>::max());
    FinishBuild();
  }
  if (active_->size() == 0 && tombstones_ == 0) return;
  StartBuild();
  builder_->Step(std::numeric_limits<int64_t>::max());
  FinishBuild();
}

void KdIndex::FindNearest(const double* query, int k, std::vector<Neighbor>* out) const {
  out->clear();
  if (k <= 0 || store_->size() == 0) return;
  DispatchMetric(*metric_, Search{*this, query, k, out});
}

size_t KdIndex::IndexBytes() const {
  return main_->Bytes() + active_->Bytes() + pending_->Bytes() + dead_->Bytes() + fresh_->Bytes() +
         (builder_ != nullptr ? builder_->Bytes() : 0);
}

KdIndexStats KdIndex::stats() const {
  KdIndexStats s;
  s.rebuilds = rebuilds_;
  s.incremental_rebuilds = incremental_rebuilds_;
  s.main_size = main_->perm.size();
  s.dynamic_size = active_->size() + pending_->size();
  s.tombstones = tombstones_;
  s.building = builder_ != nullptr;
  return s;
}

}  // namespace dynamem
