// kd_tree_bench: the kd-tree memory against nanoflann 1.4 (static KDTreeSingleIndexAdaptor and
// KDTreeSingleIndexDynamicAdaptor) and against linear scans, on the same trajectory-like data
// and queries in one run. Each benchmark times its contenders itself, alternating between them
// (CompareTimes), and reports absolute times and ratios as counters (us = microseconds per
// query or per step).
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <nanoflann.hpp>
#include <random>
#include <vector>

#include "benchmark/benchmark.h"
#include "core/memory/brute_force.h"
#include "core/memory/memory.h"
#include "core/memory/sample_store.h"

namespace dynamem {
namespace {

constexpr double kPi = 3.14159265358979323846;
using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// CPU seconds this thread has run (page faults included): an insert whose wall time far
// exceeds its CPU time was descheduled rather than busy.
double ThreadCpuSeconds() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

// Trajectory-like inputs: episodes of 200 steps of a damped random walk with momentum (smooth
// paths that revisit regions, like a pendulum's state-action trajectories), restarting at a
// random state. Dimensions listed in `periodic` are angles wrapped into [-pi, pi).
std::vector<double> Trajectories(size_t n, int dim, uint64_t seed, int periodic = 0) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> start(-1.0, 1.0);
  std::normal_distribution<double> kick(0.0, 0.02);
  std::vector<double> x(dim), v(dim), out;
  out.reserve(n * dim);
  for (size_t i = 0; i < n; ++i) {
    if (i % 200 == 0) {
      for (int d = 0; d < dim; ++d) {
        x[d] = d < periodic ? kPi * start(rng) : start(rng);
        v[d] = 0.0;
      }
    }
    for (int d = 0; d < dim; ++d) {
      v[d] = 0.97 * v[d] + kick(rng);
      x[d] += v[d];
      if (d < periodic) x[d] = std::remainder(x[d], 2 * kPi);
      out.push_back(x[d]);
    }
  }
  return out;
}

// Queries near stored points (where a model is asked for predictions).
std::vector<double> Queries(const std::vector<double>& data, int dim, size_t count, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<size_t> pick(0, data.size() / dim - 1);
  std::normal_distribution<double> noise(0.0, 0.05);
  std::vector<double> q;
  for (size_t i = 0; i < count; ++i) {
    const size_t p = pick(rng);
    for (int d = 0; d < dim; ++d) q.push_back(data[p * dim + d] + noise(rng));
  }
  return q;
}

// nanoflann's dataset adaptor over a flat array; `count` points are visible.
struct Cloud {
  const double* data;
  int dim;
  size_t count;
  size_t kdtree_get_point_count() const { return count; }
  double kdtree_get_pt(size_t i, size_t d) const { return data[i * dim + d]; }
  template <class B>
  bool kdtree_get_bbox(B&) const {
    return false;
  }
};
using NfStatic =
    nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L1_Adaptor<double, Cloud>, Cloud, -1, uint32_t>;
using NfDynamic = nanoflann::KDTreeSingleIndexDynamicAdaptor<nanoflann::L1_Adaptor<double, Cloud>,
                                                             Cloud, -1, uint32_t>;

std::unique_ptr<Memory> MakeMemory(int dim, SearchStrategy search, const std::vector<double>& data,
                                   std::vector<double> periods = {}) {
  MemoryOptions o;
  o.input_dim = dim;
  o.output_dim = 1;
  o.search = search;
  o.metric.periods = std::move(periods);
  auto m = *Memory::Create(o);
  const std::vector<double> y = {0.0};
  for (size_t i = 0; i < data.size() / dim; ++i) {
    (void)*m->Add(absl::Span<const double>(&data[i * dim], dim), y);
  }
  return m;
}

// Mean seconds per call of fn(i) over the queries, repeated until `min_seconds` have passed.
template <typename Fn>
double TimePerQuery(size_t queries, double min_seconds, Fn&& fn) {
  size_t calls = 0;
  const Clock::time_point t0 = Clock::now();
  double elapsed = 0.0;
  do {
    for (size_t i = 0; i < queries; ++i) fn(i);
    calls += queries;
    elapsed = Seconds(t0, Clock::now());
  } while (elapsed < min_seconds);
  return elapsed / calls;
}

// Seconds per query of each contender on the shared machine: 5 rounds alternate between the
// contenders (a change of load hits them all alike) and each keeps its fastest round
// (descheduling only ever adds time), `seconds` in all per contender.
std::vector<double> CompareTimes(size_t queries, double seconds,
                                 const std::vector<std::function<void(size_t)>>& contenders) {
  constexpr int kRounds = 5;
  std::vector<double> best(contenders.size(), std::numeric_limits<double>::infinity());
  for (int r = 0; r < kRounds; ++r) {
    for (size_t c = 0; c < contenders.size(); ++c) {
      best[c] = std::min(best[c], TimePerQuery(queries, seconds / kRounds, contenders[c]));
    }
  }
  return best;
}

bool SameDistances(const std::vector<Neighbor>& a, const std::vector<double>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (std::fabs(a[i].distance - b[i]) > 1e-12 * (1.0 + b[i])) return false;
  }
  return true;
}

// Static kNN: dynamem's tree (after one full build), its kAuto choice, its fast scan, the plain
// reference scan and nanoflann's static index. Args: dim, K, N.
void BM_Static(benchmark::State& state) {
  const int dim = state.range(0), k = state.range(1);
  const size_t n = state.range(2);
  const std::vector<double> data = Trajectories(n, dim, 42);
  const std::vector<double> q = Queries(data, dim, 512, 43);
  const size_t nq = q.size() / dim;
  auto tree = MakeMemory(dim, SearchStrategy::kTree, data);
  tree->RebuildIndex();
  auto scan = MakeMemory(dim, SearchStrategy::kScan, data);
  SampleStore store(dim, 1);
  const double zero = 0.0;
  for (size_t i = 0; i < n; ++i) store.Insert(i, &data[i * dim], &zero);
  Cloud cloud{data.data(), dim, n};
  NfStatic nf(dim, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  nf.buildIndex();

  std::vector<Neighbor> out;
  std::vector<uint32_t> nf_idx(k);
  std::vector<double> nf_dist(k);
  int mismatches = 0;
  for (size_t i = 0; i < nq; ++i) {
    std::vector<Neighbor> want;
    BruteForceNearest(store, MetricOptions{}, &q[i * dim], k, &want);
    tree->FindNearest(absl::Span<const double>(&q[i * dim], dim), k, &out);
    bool same = out.size() == want.size();
    for (size_t j = 0; same && j < out.size(); ++j) same = out[j].id == want[j].id;
    mismatches += !same;
  }
  auto nf_query = [&](size_t i) {
    nanoflann::KNNResultSet<double, uint32_t> rs(k);
    rs.init(nf_idx.data(), nf_dist.data());
    nf.findNeighbors(rs, &q[i * dim], nanoflann::SearchParams());
    benchmark::DoNotOptimize(nf_dist.data());
  };
  auto memory_query = [&](Memory& m) {
    return [&](size_t i) {
      m.FindNearest(absl::Span<const double>(&q[i * dim], dim), k, &out);
      benchmark::DoNotOptimize(out.data());
    };
  };
  // The same contenders on a stream of distinct queries, each asked once: the 512 queries above
  // are repeated until their points sit in the cache, which a stream of new queries (an online
  // model's) does not enjoy. Only for d <= 8, where a pass over 1e5 queries takes a second.
  const std::vector<double> fresh =
      dim <= 8 ? Queries(data, dim, 100000, 44) : std::vector<double>();
  auto fresh_query = [&](auto&& query) {
    return [&, query](size_t i) { query(fresh.data() + i * dim); };
  };
  auto nf_fresh = fresh_query([&](const double* x) {
    nanoflann::KNNResultSet<double, uint32_t> rs(k);
    rs.init(nf_idx.data(), nf_dist.data());
    nf.findNeighbors(rs, x, nanoflann::SearchParams());
    benchmark::DoNotOptimize(nf_dist.data());
  });
  auto tree_fresh = fresh_query([&](const double* x) {
    tree->FindNearest(absl::Span<const double>(x, dim), k, &out);
    benchmark::DoNotOptimize(out.data());
  });
  double t_tree = 0, t_scan = 0, t_bf = 0, t_nf = 0, t_tree_fresh = 0, t_nf_fresh = 0;
  for (auto _ : state) {
    const std::vector<double> t =
        CompareTimes(nq, 0.3, {memory_query(*tree), memory_query(*scan), nf_query});
    t_tree = t[0];
    t_scan = t[1];
    t_nf = t[2];
    if (!fresh.empty()) {
      const std::vector<double> tf = CompareTimes(fresh.size() / dim, 0.0, {tree_fresh, nf_fresh});
      t_tree_fresh = tf[0];
      t_nf_fresh = tf[1];
    }
    // The plain reference scan is 1000x slower: one pass, outside the alternating rounds.
    t_bf = TimePerQuery(nq, 0.0, [&](size_t i) {
      BruteForceNearest(store, MetricOptions{}, &q[i * dim], k, &out);
      benchmark::DoNotOptimize(out.data());
    });
  }
  const bool auto_scan = PreferScan(dim, n, k);
  const double t_auto = auto_scan ? t_scan : t_tree;
  state.counters["tree_us"] = t_tree * 1e6;
  state.counters["scan_us"] = t_scan * 1e6;
  state.counters["auto_us"] = t_auto * 1e6;
  state.counters["auto_is_scan"] = auto_scan;
  state.counters["bruteforce_us"] = t_bf * 1e6;
  state.counters["nanoflann_us"] = t_nf * 1e6;
  state.counters["nf/auto"] = t_nf / t_auto;
  state.counters["tree_fresh_us"] = t_tree_fresh * 1e6;
  state.counters["nanoflann_fresh_us"] = t_nf_fresh * 1e6;
  state.counters["bf_scan/auto"] = t_bf / t_auto;
  state.counters["mismatches"] = mismatches;
  state.counters["bytes/sample"] = double(tree->IndexBytes()) / tree->size();
}
BENCHMARK(BM_Static)
    ->ArgNames({"d", "K", "N"})
    ->Args({3, 5, 100000})
    ->Args({6, 10, 100000})
    ->Args({24, 40, 10000})
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

// The kAuto rule: tree versus fast scan across dimensions and sizes (K = 10).
void BM_AutoRule(benchmark::State& state) {
  const int dim = state.range(0), k = 10;
  const size_t n = state.range(1);
  const std::vector<double> data = Trajectories(n, dim, 7);
  const std::vector<double> q = Queries(data, dim, 256, 8);
  auto tree = MakeMemory(dim, SearchStrategy::kTree, data);
  tree->RebuildIndex();
  auto scan = MakeMemory(dim, SearchStrategy::kScan, data);
  std::vector<Neighbor> out;
  double t_tree = 0, t_scan = 0;
  auto query = [&](const Memory& m) {
    return [&](size_t i) { m.FindNearest(absl::Span<const double>(&q[i * dim], dim), k, &out); };
  };
  for (auto _ : state) {
    const std::vector<double> t = CompareTimes(q.size() / dim, 0.1, {query(*tree), query(*scan)});
    t_tree = t[0];
    t_scan = t[1];
  }
  state.counters["tree_us"] = t_tree * 1e6;
  state.counters["scan_us"] = t_scan * 1e6;
  state.counters["scan/tree"] = t_scan / t_tree;
  state.counters["auto_is_scan"] = PreferScan(dim, n, k);
}
BENCHMARK(BM_AutoRule)
    ->ArgNames({"d", "N"})
    ->ArgsProduct({{6, 9, 12, 16, 20, 24}, {1000, 10000, 100000}})
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

// The online workload: from an empty memory, N times one insert then one K=5 query near it
// (d = 3), against nanoflann's dynamic index on the same stream. The contenders take turns by
// chunks of `chunk` steps (arg C): with C = 1 each step of one follows a step of the other, so
// each query finds its index's lines evicted by the other index (a pair no user runs); with
// C = 1000 each index works on its own stream as in a control loop, and a change of load still
// hits both alike. Steps are timed with the steady clock only; a second pass of dynamem alone
// times every insert with the thread's CPU clock too (a system call, kept out of the timed
// pass): dm_max_insert_cpu_us is the most CPU any insert took, dm_slowest_insert_cpu_us the CPU
// time of that pass's insert with the largest wall time, dm_*_insert_work the build work units
// (KdTreeStats::last_mutation_work) likewise. dm_replay_query_us replays the stream's last 1e5
// queries against the index the stream left, and dm_rebuilt_query_us and nf_static_query_us
// against one static tree over all the points: what a query would cost if the index were always
// fully built.
void BM_Online(benchmark::State& state) {
  const int dim = 3, k = 5;
  const size_t n = state.range(0), chunk = state.range(1);
  const std::vector<double> data = Trajectories(n, dim, 99);
  std::vector<double> q = data;
  std::mt19937_64 rng(100);
  std::normal_distribution<double> noise(0.0, 0.05);
  for (double& v : q) v += noise(rng);
  const std::vector<double> y = {0.0};
  MemoryOptions o;
  o.input_dim = dim;
  o.output_dim = 1;

  double dm_max_cpu = 0, dm_slowest_cpu = 0, dm_max_work = 0, dm_slowest_work = 0;
  double dm_insert = 0, dm_query = 0, dm_max = 0, nf_insert = 0, nf_query = 0, nf_max = 0;
  double bytes = 0, peak_bytes = 0, rebuilt_query = 0, nf_static_query = 0;
  double online_replay_query = 0;
  int mismatches = 0, compared = 0, over_1ms = 0;
  for (auto _ : state) {
    auto m = *Memory::Create(o);
    Cloud cloud{data.data(), dim, 0};
    NfDynamic nf(dim, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(10));
    std::vector<Neighbor> out;
    std::vector<double> dm_dist;
    std::vector<uint32_t> nf_idx(k);
    std::vector<double> nf_dist(k);
    for (size_t c0 = 0; c0 < n; c0 += chunk) {
      const size_t c1 = std::min(n, c0 + chunk);
      for (size_t i = c0; i < c1; ++i) {
        const Clock::time_point t0 = Clock::now();
        (void)*m->Add(absl::Span<const double>(&data[i * dim], dim), y);
        const Clock::time_point t1 = Clock::now();
        m->FindNearest(absl::Span<const double>(&q[i * dim], dim), k, &out);
        const Clock::time_point t2 = Clock::now();
        dm_insert += Seconds(t0, t1);
        dm_max = std::max(dm_max, Seconds(t0, t1));
        over_1ms += Seconds(t0, t1) > 1e-3;
        dm_query += Seconds(t1, t2);
        if (i % 1000 == 999) {
          dm_dist.clear();
          for (const Neighbor& nb : out) dm_dist.push_back(nb.distance);
          if (i >= 50000) peak_bytes = std::max(peak_bytes, double(m->IndexBytes()) / m->size());
        }
      }
      for (size_t i = c0; i < c1; ++i) {
        const Clock::time_point t2 = Clock::now();
        cloud.count = i + 1;
        nf.addPoints(i, i);
        const Clock::time_point t3 = Clock::now();
        nanoflann::KNNResultSet<double, uint32_t> rs(k);
        rs.init(nf_idx.data(), nf_dist.data());
        nf.findNeighbors(rs, &q[i * dim], nanoflann::SearchParams());
        const Clock::time_point t4 = Clock::now();
        nf_insert += Seconds(t2, t3);
        nf_max = std::max(nf_max, Seconds(t2, t3));
        nf_query += Seconds(t3, t4);
        if (i % 1000 == 999) {
          nf_dist.resize(rs.size());
          std::vector<Neighbor> dm(dm_dist.size());
          for (size_t j = 0; j < dm.size(); ++j) dm[j].distance = dm_dist[j];
          mismatches += !SameDistances(dm, nf_dist);
          nf_dist.resize(k);
          ++compared;
        }
      }
    }
    bytes = double(m->IndexBytes()) / m->size();
    state.counters["rebuilds"] = m->index_stats().rebuilds;
    const size_t first = n - std::min<size_t>(n, 100000);
    const auto replay = [&](size_t i) {
      m->FindNearest(absl::Span<const double>(&q[(first + i) * dim], dim), k, &out);
      benchmark::DoNotOptimize(out.data());
    };
    // The same queries against the index the stream left (no inserts between them): what the
    // online index's structure costs, apart from the stream's cache misses.
    online_replay_query = CompareTimes(n - first, 0.0, {replay})[0];
    // The floor for any single-tree index: the last 1e5 queries of the stream, in order, against
    // one static tree over all N points (dynamem after RebuildIndex, and nanoflann's static
    // index), alternated as in CompareTimes.
    m->RebuildIndex();
    NfStatic nf_static(dim, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(10));
    nf_static.buildIndex();
    const auto nf_replay = [&](size_t i) {
      nanoflann::KNNResultSet<double, uint32_t> rs(k);
      rs.init(nf_idx.data(), nf_dist.data());
      nf_static.findNeighbors(rs, &q[(first + i) * dim], nanoflann::SearchParams());
      benchmark::DoNotOptimize(nf_dist.data());
    };
    const std::vector<double> t = CompareTimes(n - first, 0.0, {replay, nf_replay});
    rebuilt_query = t[0];
    nf_static_query = t[1];

    // The slowest inserts: dynamem alone, each insert under both clocks.
    m.reset();
    auto solo = *Memory::Create(o);
    double slowest_wall = 0;
    for (size_t i = 0; i < n; ++i) {
      const double cpu0 = ThreadCpuSeconds();
      const Clock::time_point t0 = Clock::now();
      (void)*solo->Add(absl::Span<const double>(&data[i * dim], dim), y);
      const double wall = Seconds(t0, Clock::now());
      const double cpu = ThreadCpuSeconds() - cpu0;
      const double work = solo->index_stats().last_mutation_work;
      dm_max_cpu = std::max(dm_max_cpu, cpu);
      dm_max_work = std::max(dm_max_work, work);
      if (wall > slowest_wall) {
        slowest_wall = wall;
        dm_slowest_cpu = cpu;
        dm_slowest_work = work;
      }
      solo->FindNearest(absl::Span<const double>(&q[i * dim], dim), k, &out);
    }
  }
  const double dm_step = (dm_insert + dm_query) / n, nf_step = (nf_insert + nf_query) / n;
  state.counters["dm_step_us"] = dm_step * 1e6;
  state.counters["dm_insert_us"] = dm_insert / n * 1e6;
  state.counters["dm_query_us"] = dm_query / n * 1e6;
  state.counters["dm_max_insert_us"] = dm_max * 1e6;
  state.counters["dm_inserts_over_1ms"] = over_1ms;
  state.counters["dm_max_insert_cpu_us"] = dm_max_cpu * 1e6;
  state.counters["dm_slowest_insert_cpu_us"] = dm_slowest_cpu * 1e6;
  state.counters["dm_max_insert_work"] = dm_max_work;
  state.counters["dm_slowest_insert_work"] = dm_slowest_work;
  state.counters["dm_replay_query_us"] = online_replay_query * 1e6;
  state.counters["dm_rebuilt_query_us"] = rebuilt_query * 1e6;
  state.counters["nf_static_query_us"] = nf_static_query * 1e6;
  state.counters["nf_query_us"] = nf_query / n * 1e6;
  state.counters["nf_step_us"] = nf_step * 1e6;
  state.counters["nf_insert_us"] = nf_insert / n * 1e6;
  state.counters["nf_max_insert_us"] = nf_max * 1e6;
  state.counters["nf/dm"] = nf_step / dm_step;
  state.counters["bytes/sample"] = bytes;
  state.counters["peak_bytes/sample"] = peak_bytes;
  state.counters["mismatches"] = mismatches;
  state.counters["compared"] = compared;
}
BENCHMARK(BM_Online)
    ->ArgNames({"N", "C"})
    ->ArgsProduct({{100000, 1000000}, {1, 1000}})
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

// Index overhead over time (Memory::IndexBytes per live sample, sampled every 256 inserts from
// 5e4 samples on, the store's id map included): a FIFO memory (capacity 5e4, 3e5 trajectory
// inserts, d = 3), whose rebuilds are driven by tombstones, and a memory growing to 3e5 along the
// same trajectories. Args: capacity (0 = unbounded).
void BM_IndexBytes(benchmark::State& state) {
  const int dim = 3;
  const size_t n = 300000;
  const std::vector<double> data = Trajectories(n, dim, 77);
  double peak = 0, end = 0, rebuilds = 0;
  for (auto _ : state) {
    MemoryOptions o;
    o.input_dim = dim;
    o.output_dim = 1;
    o.capacity = state.range(0);
    auto m = *Memory::Create(o);
    const std::vector<double> y = {0.0};
    for (size_t i = 0; i < n; ++i) {
      (void)*m->Add(absl::Span<const double>(&data[i * dim], dim), y);
      // From 5e4 samples on: below, the blocks that the trees grow by (256 leaves, 256 nodes)
      // are a fixed cost that dominates (33 bytes/sample at 1024 samples).
      if (i % 256 == 255 && m->size() >= 50000) {
        peak = std::max(peak, double(m->IndexBytes()) / m->size());
      }
    }
    end = double(m->IndexBytes()) / m->size();
    rebuilds = m->index_stats().rebuilds;
  }
  state.counters["bytes/sample_end"] = end;
  state.counters["bytes/sample_peak"] = peak;
  state.counters["rebuilds"] = rebuilds;
}
BENCHMARK(BM_IndexBytes)
    ->ArgName("capacity")
    ->Arg(50000)
    ->Arg(0)
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

// Periodic dimensions: the same pendulum-like data (theta periodic, omega, u) searched with
// theta declared periodic and without; half the queries sit at the seam theta = +-pi.
// Mismatches count periodic answers differing from the brute-force reference.
void BM_Periodic(benchmark::State& state) {
  const int dim = 3, k = 5;
  const size_t n = state.range(0);
  const std::vector<double> data = Trajectories(n, dim, 5, /*periodic=*/1);
  std::vector<double> q = Queries(data, dim, 1024, 6);
  for (size_t i = 0; i < q.size() / dim; i += 2) q[i * dim] = (i % 4 == 0 ? 1 : -1) * 3.13;
  const std::vector<double> periods = {2 * kPi, 0.0, 0.0};
  auto wrapped = MakeMemory(dim, SearchStrategy::kTree, data, periods);
  auto plain = MakeMemory(dim, SearchStrategy::kTree, data);
  wrapped->RebuildIndex();
  plain->RebuildIndex();
  SampleStore store(dim, 1);
  const double zero = 0.0;
  for (size_t i = 0; i < n; ++i) store.Insert(i, &data[i * dim], &zero);
  MetricOptions metric;
  metric.periods = periods;
  const size_t nq = q.size() / dim;
  std::vector<Neighbor> out, want;
  int mismatches = 0;
  for (size_t i = 0; i < nq; ++i) {
    wrapped->FindNearest(absl::Span<const double>(&q[i * dim], dim), k, &out);
    BruteForceNearest(store, metric, &q[i * dim], k, &want);
    bool same = out.size() == want.size();
    for (size_t j = 0; same && j < out.size(); ++j) {
      same = out[j].id == want[j].id && out[j].distance == want[j].distance;
    }
    mismatches += !same;
  }
  double t_wrapped = 0, t_plain = 0;
  auto query = [&](const Memory& m) {
    return [&](size_t i) { m.FindNearest(absl::Span<const double>(&q[i * dim], dim), k, &out); };
  };
  for (auto _ : state) {
    const std::vector<double> t = CompareTimes(nq, 0.3, {query(*wrapped), query(*plain)});
    t_wrapped = t[0];
    t_plain = t[1];
  }
  state.counters["periodic_us"] = t_wrapped * 1e6;
  state.counters["plain_us"] = t_plain * 1e6;
  state.counters["periodic/plain"] = t_wrapped / t_plain;
  state.counters["mismatches"] = mismatches;
  state.counters["queries"] = nq;
}
BENCHMARK(BM_Periodic)->ArgName("N")->Arg(100000)->Iterations(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace dynamem

BENCHMARK_MAIN();
