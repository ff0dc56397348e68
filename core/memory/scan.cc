#include "core/memory/scan.h"

#include <algorithm>

namespace dynamem {
namespace {

struct ScanRun {
  const SampleStore& store;
  const CompiledMetric& metric;
  const double* query;
  int k;
  std::vector<Neighbor>* out;

  template <Norm kNorm, bool kPeriodic, int kDim>
  void Run() const {
    KnnHeap<kNorm> heap(store, k);
    const int dim = metric.dim;
    for (size_t b = 0; b < store.num_blocks(); ++b) {
      const Slot base = static_cast<Slot>(b) << SampleStore::kBlockBits;
      const Slot count = std::min<Slot>(SampleStore::kBlockSize, store.slot_end() - base);
      const double* x = store.block_inputs(b);
      const SampleId* ids = store.block_ids(b);
      for (Slot i = 0; i < count; ++i, x += dim) {
        if (ids[i] == kNoId) continue;
        const double raw = RawDistance<kNorm, kPeriodic, kDim>(metric, query, x, heap.limit());
        if (raw <= heap.limit()) heap.Offer(raw, base + i);
      }
    }
    heap.Extract(out);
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
