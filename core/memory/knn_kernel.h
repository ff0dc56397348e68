// Internal building blocks of the exact K-NN searches (the kd-tree and the linear scan): the
// metric resolved into flat arrays, distance kernels specialized per norm, and the bounded
// result set that implements the tie rule. Not part of the public API (memory.h is).
// Thread safety: plain values; a KnnSet belongs to one query.
#ifndef DYNAMEM_CORE_MEMORY_KNN_KERNEL_H_
#define DYNAMEM_CORE_MEMORY_KNN_KERNEL_H_

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "absl/container/inlined_vector.h"
#include "core/memory/metric.h"
#include "core/memory/neighbor.h"
#include "core/memory/sample_store.h"

namespace dynamem {

// A validated MetricOptions for one input dimension, with every default filled in so that the
// kernels never branch on empty vectors.
struct CompiledMetric {
  CompiledMetric(const MetricOptions& options, int dimension);

  Norm norm;
  int dim;
  std::vector<double> scales;   // dim entries, 1 where unscaled
  std::vector<double> periods;  // dim entries, 0 where not periodic
  bool periodic = false;        // any period > 0
};

// Pruning and early exits compare against the K-th distance times this factor, so that rounding
// in an incrementally maintained bound can never discard a true neighbour (a bound may exceed the
// exact value by a few ulps; 1e-12 is far above that and far below any real gap).
inline constexpr double kPruneSlack = 1.0 + 1e-12;

// The norm-specific parts of a distance. The "raw" distance is what the search accumulates: the
// sum of scaled axis distances (L1), of their squares (L2) or their maximum (Linf). Raw values
// are computed in exactly the order of Distance() in brute_force.cc, so the final distances are
// bit-identical to the reference.
template <Norm kNorm>
struct NormOps {
  static double Term(double scaled) { return kNorm == Norm::kL2 ? scaled * scaled : scaled; }
  static double Add(double acc, double term) {
    return kNorm == Norm::kLinf ? std::max(acc, term) : acc + term;
  }
  static double Final(double raw) { return kNorm == Norm::kL2 ? std::sqrt(raw) : raw; }
};

// The raw distance from `q` to `x`, or some value > `limit` as soon as the partial sum exceeds
// it (partial sums of non-negative terms never decrease, so the point can be rejected early).
// kDim > 0 fixes the dimension at compile time (unrolled); 0 reads it from the metric.
template <Norm kNorm, bool kPeriodic, int kDim>
inline double RawDistance(const CompiledMetric& m, const double* q, const double* x, double limit) {
  const double* scale = m.scales.data();
  const double* period = m.periods.data();
  const int dim = kDim > 0 ? kDim : m.dim;
  double acc = 0.0;
  for (int i = 0; i < dim; ++i) {
    const double d = kPeriodic ? AxisDistance(q[i], x[i], period[i]) : std::fabs(q[i] - x[i]);
    acc = NormOps<kNorm>::Add(acc, NormOps<kNorm>::Term(d * scale[i]));
    if (kDim == 0 && (i & 3) == 3 && acc > limit) return acc;
  }
  return acc;
}

// The K best candidates seen so far, ordered by (distance, id). For the small K of model
// learning (K <= kMaxSorted) they are kept sorted, nearest first: an insertion moves fewer
// entries than a heap operation does. A larger K keeps a max-heap, so that a query for most of
// the memory stays O(N log K). A candidate enters when it beats the K-th in that order, so ties
// in distance go to the smaller id exactly as in BruteForceNearest.
template <Norm kNorm>
class KnnSet {
 public:
  static constexpr int kMaxSorted = 32;

  // Keeps min(k, store.size()) neighbours; precondition k >= 1 and a non-empty store.
  KnnSet(const SampleStore& store, int k)
      : store_(store), k_(static_cast<int>(std::min<size_t>(k, store.size()))), entries_(k_) {}

  // Raw distances above limit() can never enter (see kPruneSlack): the searches prune on it.
  double limit() const { return limit_; }

  // The slot of the nearest candidate so far, kNoSlot while there is none.
  Slot Nearest() const {
    if (count_ == 0) return kNoSlot;
    if (k_ <= kMaxSorted) return entries_[0].slot;
    return std::min_element(entries_.begin(), entries_.begin() + count_,
                            [this](const Entry& a, const Entry& b) { return Less(a, b); })
        ->slot;
  }

  void Offer(double raw, Slot slot) {
    if (raw > limit_) return;
    const Entry e{NormOps<kNorm>::Final(raw), raw, slot};
    Entry* entries = entries_.data();  // unchecked: every index stays within [0, k)
    if (k_ > kMaxSorted) {
      const auto less = [this](const Entry& a, const Entry& b) { return Less(a, b); };
      if (count_ < k_) {
        entries[count_++] = e;
        std::push_heap(entries, entries + count_, less);
      } else if (Less(e, entries[0])) {
        std::pop_heap(entries, entries + k_, less);
        entries[k_ - 1] = e;
        std::push_heap(entries, entries + k_, less);
      } else {
        return;
      }
      if (count_ == k_) limit_ = entries[0].raw * kPruneSlack;
      return;
    }
    int i = count_;
    if (count_ < k_) {
      ++count_;
    } else if (Less(e, entries[k_ - 1])) {
      i = k_ - 1;
    } else {
      return;
    }
    for (; i > 0 && Less(e, entries[i - 1]); --i) entries[i] = entries[i - 1];
    entries[i] = e;
    if (count_ == k_) limit_ = entries[k_ - 1].raw * kPruneSlack;
  }

  // Writes the neighbours nearest first.
  void Extract(std::vector<Neighbor>* out) {
    if (k_ > kMaxSorted) {
      std::sort_heap(entries_.begin(), entries_.begin() + count_,
                     [this](const Entry& a, const Entry& b) { return Less(a, b); });
    }
    out->clear();
    out->reserve(count_);
    for (int i = 0; i < count_; ++i) {
      const Entry& e = entries_[i];
      out->push_back({store_.id(e.slot), e.distance, store_.input(e.slot), store_.output(e.slot)});
    }
  }

 private:
  struct Entry {
    double distance;
    double raw;
    Slot slot;
  };
  // Ids are looked up only for equal distances: most comparisons never touch the id array.
  bool Less(const Entry& a, const Entry& b) const {
    if (a.distance != b.distance) return a.distance < b.distance;
    return store_.id(a.slot) < store_.id(b.slot);
  }

  const SampleStore& store_;
  int k_;
  int count_ = 0;
  double limit_ = std::numeric_limits<double>::infinity();
  absl::InlinedVector<Entry, 16> entries_;
};

// Calls fn.template Run<kNorm, kPeriodic, kDim>() for the metric's norm, periodicity and
// dimension (kDim = dim for dim <= 8, else 0 = read at run time), so that inner loops are
// compiled once per combination: no virtual calls, no per-point switch, unrolled small dims.
template <Norm kNorm, bool kPeriodic, typename Fn>
decltype(auto) DispatchDim(int dim, Fn&& fn) {
  switch (dim) {
    case 1:
      return fn.template Run<kNorm, kPeriodic, 1>();
    case 2:
      return fn.template Run<kNorm, kPeriodic, 2>();
    case 3:
      return fn.template Run<kNorm, kPeriodic, 3>();
    case 4:
      return fn.template Run<kNorm, kPeriodic, 4>();
    case 5:
      return fn.template Run<kNorm, kPeriodic, 5>();
    case 6:
      return fn.template Run<kNorm, kPeriodic, 6>();
    case 7:
      return fn.template Run<kNorm, kPeriodic, 7>();
    case 8:
      return fn.template Run<kNorm, kPeriodic, 8>();
    default:
      return fn.template Run<kNorm, kPeriodic, 0>();
  }
}

template <typename Fn>
decltype(auto) DispatchMetric(const CompiledMetric& m, Fn&& fn) {
  switch (m.norm) {
    case Norm::kL2:
      return m.periodic ? DispatchDim<Norm::kL2, true>(m.dim, fn)
                        : DispatchDim<Norm::kL2, false>(m.dim, fn);
    case Norm::kLinf:
      return m.periodic ? DispatchDim<Norm::kLinf, true>(m.dim, fn)
                        : DispatchDim<Norm::kLinf, false>(m.dim, fn);
    case Norm::kL1:
    default:
      return m.periodic ? DispatchDim<Norm::kL1, true>(m.dim, fn)
                        : DispatchDim<Norm::kL1, false>(m.dim, fn);
  }
}

}  // namespace dynamem

#endif  // DYNAMEM_CORE_MEMORY_KNN_KERNEL_H_
