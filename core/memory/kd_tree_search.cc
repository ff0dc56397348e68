#include <algorithm>
#include <cassert>
#include <vector>

#include "absl/container/inlined_vector.h"
#include "core/memory/kd_tree.h"
#include "core/memory/kd_tree_internal.h"

namespace dynamem {

using kd_tree_internal::CircularGap;
using kd_tree_internal::kDynLeafSize;
using kd_tree_internal::PeriodicBox;

// One query's traversal, as in nanoflann: each dimension's contribution to the current cell's
// lower bound and the bound itself, updated incrementally (a child differs from its parent in
// the split dimension only). The nearer child is entered with the parent's bound, the farther
// one only if the bound through the split gap can still beat the K-th distance. Periodic
// dimensions also track the cell's [lo, hi], whose circular gap can shrink the other way round.
struct KdTree::Search {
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

  const KdTree& index;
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

void KdTree::LearnOrder(bool second_supplied_nearest) const {
  constexpr int kFlipVotes = 16;
  int votes = order_votes_.load(std::memory_order_relaxed) + (second_supplied_nearest ? 1 : -1);
  if (votes >= kFlipVotes) {
    main_first_.store(!main_first_.load(std::memory_order_relaxed), std::memory_order_relaxed);
    votes = 0;
  }
  order_votes_.store(std::max(votes, 0), std::memory_order_relaxed);
}

void KdTree::FindNearest(const double* query, int k, std::vector<Neighbor>* out) const {
  assert(!deferred_);
  out->clear();
  if (k <= 0 || store_->size() == 0) return;
  DispatchMetric(*metric_, Search{*this, query, k, out});
}

}  // namespace dynamem
