// Memory operation sequences against the brute force: the input chooses a memory (1-4 input
// dimensions, a norm, scales, periodic dimensions, a FIFO capacity) and then a sequence of
// inserts (single points on a coarse grid, so that distances tie, a few extreme values, or runs
// sorted along one dimension, which degenerate the dynamic tree), removals, id gaps, deferred
// indexing, rebuilds and K-nearest queries. Three memories (tree, scan, auto) take every operation;
// a mirror SampleStore takes the same samples, and every query's ids and distances must equal
// BruteForceNearest's exactly, every eviction must be the oldest sample, and the sizes must
// agree. Any difference aborts.
#include <cfloat>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <vector>

#include "core/memory/brute_force.h"
#include "core/memory/memory.h"
#include "core/memory/sample_store.h"
#include "tests/fuzz/fuzz_input.h"

namespace dynamem::fuzz {
namespace {

constexpr int kMaxOps = 3000;
constexpr double kScales[] = {1.0, 0.5, 3.0, 1e-3};
constexpr double kPeriods[] = {0.0, 2 * M_PI, 4.0, 1.0};
constexpr double kExtremes[] = {1e300, -1e300, DBL_MAX, -DBL_MAX, 1e-310, -0.0, 4e15 + 1, 1e17};

class MemoryFuzzer {
 public:
  MemoryFuzzer(FuzzInput& in, const MemoryOptions& options)
      : in_(in), options_(options), mirror_(options.input_dim, 1) {
    for (SearchStrategy s : {SearchStrategy::kTree, SearchStrategy::kScan, SearchStrategy::kAuto}) {
      MemoryOptions o = options;
      o.search = s;
      absl::StatusOr<std::unique_ptr<Memory>> m = Memory::Create(o);
      if (!m.ok()) Fail("valid options refused");
      memories_.push_back(*std::move(m));
    }
  }

  void Run() {
    for (int op = 0; op < kMaxOps && !in_.empty(); ++op) {
      switch (in_.Byte() % 10) {
        case 0:
        case 1:
        case 2:
          Add(Point(), mirror_.next_id());
          break;
        case 3:
          AddRun();
          break;
        case 4:
          RemoveOne();
          break;
        case 5:  // an id gap, as a replayed log with holes has
          Add(Point(), mirror_.next_id() + 1 + in_.Byte());
          break;
        case 6:
          for (auto& m : memories_) m->DeferIndexing();
          break;
        case 7:
          for (auto& m : memories_) {
            if (in_.Bit()) {
              m->RebuildIndex();
            } else {
              m->IndexDeferred();
            }
          }
          break;
        default:
          Query(Point(), 1 + in_.Byte() % 12);
      }
    }
    // A last sweep of queries around the data.
    for (int i = 0; i < 8; ++i) Query(Point(), 1 + i);
  }

 private:
  // Mostly on a grid of 1/8 over [-15, 15): ties are common, and periodic dimensions wrap; the
  // top byte values are extremes (differences that overflow, subnormals, -0, far periods).
  double Coordinate() {
    const uint8_t b = in_.Byte();
    if (b >= 248) return kExtremes[b - 248];
    return (static_cast<int>(b) - 128) / 8.0;
  }
  std::vector<double> Point() {
    std::vector<double> x(options_.input_dim);
    for (double& v : x) v = Coordinate();
    return x;
  }

  void Add(const std::vector<double>& x, SampleId id) {
    const std::vector<double> y = {static_cast<double>(id)};
    for (size_t i = 0; i < memories_.size(); ++i) {
      std::vector<SampleId> evicted;
      if (!memories_[i]->AddWithId(id, x, y, &evicted).ok()) Fail("a valid sample refused");
      if (i == 0) {
        if (evicted.size() > 1) Fail("more than one eviction per insert");
        for (SampleId e : evicted) {
          if (e != mirror_.OldestId()) Fail("an eviction other than the oldest sample");
          mirror_.Release(mirror_.Erase(e));
        }
        mirror_.Insert(id, x.data(), y.data());
      }
      if (memories_[i]->size() != mirror_.size()) Fail("sizes differ");
    }
    if (options_.capacity > 0 && mirror_.size() > options_.capacity) Fail("over capacity");
  }

  // Up to 64 points along one dimension, in increasing order: a sorted insert order.
  void AddRun() {
    const int n = 1 + in_.Byte() % 64, dim = in_.Byte() % options_.input_dim;
    std::vector<double> x = Point();
    const double step = (1 + in_.Byte() % 8) / 16.0;
    for (int i = 0; i < n; ++i) {
      x[dim] += step;
      Add(x, mirror_.next_id());
    }
  }

  void RemoveOne() {
    if (mirror_.size() == 0) return;
    // The n-th live id, counted from the oldest.
    size_t n = in_.U16() % mirror_.size();
    SampleId id = mirror_.OldestId();
    for (;; ++id) {
      if (mirror_.Find(id) != kNoSlot && n-- == 0) break;
    }
    for (auto& m : memories_) {
      if (!m->Remove(id).ok()) Fail("a live sample cannot be removed");
    }
    mirror_.Release(mirror_.Erase(id));
    if (memories_[0]->Remove(id).ok()) Fail("a removed sample was removed twice");
  }

  void Query(const std::vector<double>& q, int k) {
    std::vector<Neighbor> want;
    BruteForceNearest(mirror_, options_.metric, q.data(), k, &want);
    for (size_t i = 0; i < memories_.size(); ++i) {
      std::vector<Neighbor> got;
      memories_[i]->FindNearest(q, k, &got);
      bool same = got.size() == want.size();
      for (size_t j = 0; same && j < got.size(); ++j) {
        same = got[j].id == want[j].id && got[j].distance == want[j].distance;
      }
      if (!same) {
        std::fprintf(stderr, "memory %zu (0 tree, 1 scan, 2 auto), k %d, size %zu:\n", i, k,
                     mirror_.size());
        for (size_t j = 0; j < std::max(got.size(), want.size()); ++j) {
          std::fprintf(stderr, "  rank %zu: got %lld@%.17g want %lld@%.17g\n", j,
                       j < got.size() ? static_cast<long long>(got[j].id) : -1LL,
                       j < got.size() ? got[j].distance : NAN,
                       j < want.size() ? static_cast<long long>(want[j].id) : -1LL,
                       j < want.size() ? want[j].distance : NAN);
        }
        Fail("a query's answer differs from the brute force");
      }
    }
  }

  FuzzInput& in_;
  const MemoryOptions options_;
  SampleStore mirror_;
  std::vector<std::unique_ptr<Memory>> memories_;
};

}  // namespace
}  // namespace dynamem::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace dynamem;
  fuzz::FuzzInput in(data, size);
  MemoryOptions options;
  const uint8_t shape = in.Byte();
  options.input_dim = 1 + shape % 4;
  options.output_dim = 1;
  options.metric.norm = static_cast<Norm>((shape >> 2) % 3);
  const uint8_t capacity = in.Byte();
  options.capacity = capacity < 128 ? 0 : 1 + capacity % 64;
  const uint8_t scales = in.Byte(), periods = in.Byte();
  if (scales != 0) {
    for (int i = 0; i < options.input_dim; ++i) {
      options.metric.scales.push_back(fuzz::kScales[(scales >> (2 * i)) & 3]);
    }
  }
  if (periods != 0) {
    for (int i = 0; i < options.input_dim; ++i) {
      options.metric.periods.push_back(fuzz::kPeriods[(periods >> (2 * i)) & 3]);
    }
  }
  fuzz::MemoryFuzzer(in, options).Run();
  return 0;
}
