// The fast linear scan: exact K-NN by visiting every stored sample block by block, with the
// distance kernel specialized per norm and an early exit once a partial distance exceeds the
// K-th best. Used where a kd-tree cannot win (high dimension, few samples; see kd_tree.h).
// Pure function; safe for concurrent calls on an unchanging store.
#ifndef DYNAMEM_CORE_MEMORY_SCAN_H_
#define DYNAMEM_CORE_MEMORY_SCAN_H_

#include <vector>

#include "core/memory/knn_kernel.h"
#include "core/memory/neighbor.h"
#include "core/memory/sample_store.h"

namespace dynamem {

// The exact K nearest live samples of `store` to `query` (metric.dim values), nearest first,
// ties by the smaller id: the same answer as BruteForceNearest, faster.
void ScanNearest(const SampleStore& store, const CompiledMetric& metric, const double* query, int k,
                 std::vector<Neighbor>* out);

}  // namespace dynamem

#endif  // DYNAMEM_CORE_MEMORY_SCAN_H_
