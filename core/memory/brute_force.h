// Brute-force K-nearest-neighbour search over a SampleStore: the reference the kd-tree is tested
// against, and the linear scan the memory uses where a tree cannot win (high dimension, few
// samples). Pure functions; thread-safe for concurrent calls on an unchanging store.
#ifndef DYNAMEM_CORE_MEMORY_BRUTE_FORCE_H_
#define DYNAMEM_CORE_MEMORY_BRUTE_FORCE_H_

#include <vector>

#include "core/memory/memory.h"
#include "core/memory/metric.h"
#include "core/memory/sample_store.h"

namespace dynamem {

// The distance between two input vectors of length `dim` under `metric` (validated for `dim`).
double Distance(const MetricOptions& metric, const double* a, const double* b, int dim);

// Orders neighbours as the memory promises: nearer first, then the smaller id.
inline bool NeighborLess(const Neighbor& a, const Neighbor& b) {
  return a.distance < b.distance || (a.distance == b.distance && a.id < b.id);
}

// The exact K nearest live samples of `store` to `query`, ordered by NeighborLess.
void BruteForceNearest(const SampleStore& store, const MetricOptions& metric, const double* query,
                       int k, std::vector<Neighbor>* out);

}  // namespace dynamem

#endif  // DYNAMEM_CORE_MEMORY_BRUTE_FORCE_H_
