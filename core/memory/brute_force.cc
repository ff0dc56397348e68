#include "core/memory/brute_force.h"

#include <algorithm>
#include <cmath>

namespace dynamem {

double Distance(const MetricOptions& metric, const double* a, const double* b, int dim) {
  double total = 0.0;
  for (int i = 0; i < dim; ++i) {
    double d = AxisDistance(a[i], b[i], metric.periods.empty() ? 0.0 : metric.periods[i]);
    if (!metric.scales.empty()) d *= metric.scales[i];
    switch (metric.norm) {
      case Norm::kL1:
        total += d;
        break;
      case Norm::kL2:
        total += d * d;
        break;
      case Norm::kLinf:
        total = std::max(total, d);
        break;
    }
  }
  return metric.norm == Norm::kL2 ? std::sqrt(total) : total;
}

void BruteForceNearest(const SampleStore& store, const MetricOptions& metric, const double* query,
                       int k, std::vector<Neighbor>* out) {
  out->clear();
  if (k <= 0) return;
  const int dim = store.input_dim();
  // A max-heap (by NeighborLess) of the best k so far: its top is the worst kept neighbour.
  for (Slot s = 0; s < store.slot_end(); ++s) {
    const SampleId id = store.id(s);
    if (id == kNoId) continue;
    Neighbor n{id, Distance(metric, query, store.input(s), dim), store.input(s), store.output(s)};
    if (static_cast<int>(out->size()) < k) {
      out->push_back(n);
      std::push_heap(out->begin(), out->end(), NeighborLess);
    } else if (NeighborLess(n, out->front())) {
      std::pop_heap(out->begin(), out->end(), NeighborLess);
      out->back() = n;
      std::push_heap(out->begin(), out->end(), NeighborLess);
    }
  }
  std::sort_heap(out->begin(), out->end(), NeighborLess);
}

}  // namespace dynamem
