#include "core/memory/scan.h"

#include <algorithm>

namespace dynamem {
namespace {

// Points whose distances are computed before any is compared with the K-th distance: a loop
// without branches over contiguous inputs, which the compiler unrolls and vectorizes.
constexpr Slot kChunk = 64;

struct ScanRun {
  const SampleStore& store;
  const CompiledMetric& metric;
  const double* query;
  int k;
  std::vector<Neighbor>* out;

  template <Norm kNorm, bool kPeriodic, int kDim>
  void Run() const {
    KnnSet<kNorm> set(store, k);
    const int dim = metric.dim;
    const double inf = std::numeric_limits<double>::infinity();
    double limit = inf;
    double raw[kChunk];
    for (size_t b = 0; b < store.num_blocks(); ++b) {
      const Slot base = static_cast<Slot>(b) << SampleStore::kBlockBits;
      const Slot count = std::min<Slot>(SampleStore::kBlockSize, store.slot_end() - base);
      const double* x = store.block_inputs(b);
      const SampleId* ids = store.block_ids(b);
      // A free slot keeps the values of its erased sample: its distance is computed like any
      // other, and its id (kNoId) is checked only when the distance could enter.
      auto offer = [&](double r, Slot i) {
        if (r <= limit && ids[i] != kNoId) {
          set.Offer(r, base + i);
          limit = set.limit();
        }
      };
      if (kDim == 0) {
        // Wide points: an early exit from each distance saves more than vectorizing would.
        for (Slot i = 0; i < count; ++i) {
          offer(RawDistance<kNorm, kPeriodic, kDim>(metric, query, x + size_t{i} * dim, limit), i);
        }
        continue;
      }
      for (Slot c = 0; c < count; c += kChunk) {
        const Slot n = std::min(kChunk, count - c);
        const double* xc = x + size_t{c} * kDim;
        for (Slot i = 0; i < n; ++i) {
          raw[i] = RawDistance<kNorm, kPeriodic, kDim>(metric, query, xc + size_t{i} * kDim, inf);
        }
        for (Slot i = 0; i < n; ++i) offer(raw[i], c + i);
      }
    }
    set.Extract(out);
  }
};

}  // namespace

void ScanNearest(const SampleStore& store, const CompiledMetric& metric, const double* query, int k,
                 std::vector<Neighbor>* out) {
  out->clear();
  if (k <= 0 || store.size() == 0) return;
  DispatchMetric(metric, ScanRun{store, metric, query, k, out});
}

}  // namespace dynamem
