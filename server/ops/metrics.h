// Prometheus metrics in the text exposition format (version 0.0.4), written by hand: Debian 12
// packages no Prometheus client library. A Histogram counts observations into fixed buckets;
// an Exposition writes families of samples; a MetricsRegistry holds the collectors that write
// them at each scrape, so a value is read where it lives (a session's counters, the store's
// histograms) rather than copied into the registry.
//
// Histogram and MetricsRegistry are thread-safe; an Exposition belongs to one scrape.
#ifndef DYNAMEM_SERVER_OPS_METRICS_H_
#define DYNAMEM_SERVER_OPS_METRICS_H_

#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"

namespace dynamem::ops {

// Label name and value, in the order written.
using Labels = std::vector<std::pair<std::string, std::string>>;

// Bucket upper bounds for latencies in seconds: 50 us to 10 s, about three per decade.
std::vector<double> LatencyBuckets();

class Histogram {
 public:
  // `bounds`: increasing upper bounds; an implicit +Inf bucket follows them.
  explicit Histogram(std::vector<double> bounds);

  void Observe(double value);

  struct Data {
    std::vector<double> bounds;
    std::vector<uint64_t> cumulative;  // per bound, then +Inf (== count)
    double sum = 0.0;
    uint64_t count = 0;
  };
  Data Read() const;

 private:
  const std::vector<double> bounds_;
  mutable absl::Mutex mu_;
  std::vector<uint64_t> counts_ ABSL_GUARDED_BY(mu_);  // per bucket, not cumulative
  double sum_ ABSL_GUARDED_BY(mu_) = 0.0;
};

// One scrape's text. Begin a family, then write its samples; a family's samples are written
// together, after its HELP and TYPE lines.
class Exposition {
 public:
  // `type`: "counter", "gauge" or "histogram"; `name` is the samples' (a counter's ends in _total).
  void Family(absl::string_view name, absl::string_view type, absl::string_view help);
  void Sample(absl::string_view name, const Labels& labels, double value);
  // The _bucket, _sum and _count samples of histogram `name`.
  void Histogram(absl::string_view name, const Labels& labels, const Histogram::Data& data);
  const std::string& text() const { return text_; }

 private:
  std::string text_;
};

class MetricsRegistry {
 public:
  using Collector = std::function<void(Exposition&)>;
  // Collectors run in the order added, at every scrape, on the scraping thread.
  void Add(Collector collector);
  std::string Scrape() const;

 private:
  mutable absl::Mutex mu_;
  std::vector<Collector> collectors_ ABSL_GUARDED_BY(mu_);
};

// The resident set size of this process in bytes (/proc/self/statm), 0 where unknown.
uint64_t ResidentBytes();

}  // namespace dynamem::ops

#endif  // DYNAMEM_SERVER_OPS_METRICS_H_
