#include "server/ops/metrics.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <fstream>

#include "absl/strings/str_cat.h"

namespace dynamem::ops {
namespace {

// A sample value as the exposition format spells it (Go's ParseFloat reads it back).
std::string Number(double value) {
  if (std::isnan(value)) return "NaN";
  if (std::isinf(value)) return value > 0 ? "+Inf" : "-Inf";
  return absl::StrCat(value);
}

// A label value with its backslashes, quotes and line breaks escaped.
std::string Escaped(absl::string_view value) {
  std::string out;
  for (char c : value) {
    if (c == '\\' || c == '"') {
      out.push_back('\\');
      out.push_back(c);
    } else if (c == '\n') {
      out += "\\n";
    } else {
      out.push_back(c);
    }
  }
  return out;
}

void AppendLabels(std::string* text, const Labels& labels) {
  if (labels.empty()) return;
  text->push_back('{');
  for (size_t i = 0; i < labels.size(); ++i) {
    if (i > 0) text->push_back(',');
    absl::StrAppend(text, labels[i].first, "=\"", Escaped(labels[i].second), "\"");
  }
  text->push_back('}');
}

}  // namespace

std::vector<double> LatencyBuckets() {
  return {0.00005, 0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01,
          0.025,   0.05,   0.1,     0.25,   0.5,   1.0,    2.5,   10.0};
}

Histogram::Histogram(std::vector<double> bounds)
    : bounds_(std::move(bounds)), counts_(bounds_.size() + 1, 0) {}

void Histogram::Observe(double value) {
  const size_t bucket = std::lower_bound(bounds_.begin(), bounds_.end(), value) - bounds_.begin();
  absl::MutexLock lock(&mu_);
  ++counts_[bucket];
  sum_ += value;
}

Histogram::Data Histogram::Read() const {
  Data data;
  data.bounds = bounds_;
  absl::MutexLock lock(&mu_);
  uint64_t total = 0;
  for (uint64_t n : counts_) {
    total += n;
    data.cumulative.push_back(total);
  }
  data.sum = sum_;
  data.count = total;
  return data;
}

void Exposition::Family(absl::string_view name, absl::string_view type, absl::string_view help) {
  absl::StrAppend(&text_, "# HELP ", name, " ", help, "\n# TYPE ", name, " ", type, "\n");
}

void Exposition::Sample(absl::string_view name, const Labels& labels, double value) {
  absl::StrAppend(&text_, name);
  AppendLabels(&text_, labels);
  absl::StrAppend(&text_, " ", Number(value), "\n");
}

void Exposition::Histogram(absl::string_view name, const Labels& labels,
                           const Histogram::Data& data) {
  const std::string bucket = absl::StrCat(name, "_bucket");
  for (size_t i = 0; i <= data.bounds.size(); ++i) {
    Labels with_le = labels;
    with_le.emplace_back("le", i < data.bounds.size() ? Number(data.bounds[i]) : "+Inf");
    Sample(bucket, with_le, static_cast<double>(data.cumulative[i]));
  }
  Sample(absl::StrCat(name, "_sum"), labels, data.sum);
  Sample(absl::StrCat(name, "_count"), labels, static_cast<double>(data.count));
}

void MetricsRegistry::Add(Collector collector) {
  absl::MutexLock lock(&mu_);
  collectors_.push_back(std::move(collector));
}

std::string MetricsRegistry::Scrape() const {
  Exposition exposition;
  absl::MutexLock lock(&mu_);
  for (const Collector& collector : collectors_) collector(exposition);
  return exposition.text();
}

uint64_t ResidentBytes() {
  std::ifstream statm("/proc/self/statm");
  uint64_t pages = 0, resident = 0;
  if (!(statm >> pages >> resident)) return 0;
  return resident * static_cast<uint64_t>(sysconf(_SC_PAGESIZE));
}

}  // namespace dynamem::ops
