#include "core/memory/knn_kernel.h"

namespace dynamem {

CompiledMetric::CompiledMetric(const MetricOptions& options, int dimension)
    : norm(options.norm),
      dim(dimension),
      scales(options.scales.empty() ? std::vector<double>(dimension, 1.0) : options.scales),
      periods(options.periods.empty() ? std::vector<double>(dimension, 0.0) : options.periods) {
  for (double p : periods) periodic = periodic || p > 0.0;
}

}  // namespace dynamem
