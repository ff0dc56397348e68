#include "core/memory/knn_kernel.h"

namespace dynamem {

CompiledMetric::CompiledMetric(const MetricOptions& options, int dim)
    : norm(options.norm),
      dim(dim),
      scales(options.scales.empty() ? std::vector<double>(dim, 1.0) : options.scales),
      periods(options.periods.empty() ? std::vector<double>(dim, 0.0) : options.periods) {
  for (double p : periods) periodic = periodic || p > 0.0;
}

}  // namespace dynamem
