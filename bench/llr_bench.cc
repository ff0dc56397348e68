// llr_bench: the cost of the LLR model. Fit + intervals alone on fixed neighbour sets for the
// thesis' three shapes (pendulum 3 -> 3 with K = 5, two-link arm 6 -> 4 with K = 10, humanoid
// Leo 24 -> 18 with K = 40), the full prediction (search + fit + intervals) for the pendulum shape
// at N = 1e5 next to the search alone, and the cached t quantile against Boost per call. The
// counter allocs_per_query counts operator new calls inside the timed loop (it must be 0).
#include <atomic>
#include <cstdlib>
#include <memory>
#include <new>
#include <random>
#include <vector>

#include "benchmark/benchmark.h"
#include "core/memory/memory.h"
#include "core/model/linear_fit.h"
#include "core/model/llr_model.h"
#include "core/model/student_t.h"

namespace {
std::atomic<long> allocations{0};
}  // namespace

// Counts heap allocations to check the hot path's "no allocation per query" claim. GCC cannot see
// that these replacements pair malloc with free for every new/delete, hence the pragma.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(size_t size) {
  allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, size_t) noexcept { std::free(p); }

namespace dynamem {
namespace {

struct Shape {
  int dx, dy, k;
};
constexpr Shape kPendulum{3, 3, 5};
constexpr Shape kTwoLink{6, 4, 10};
constexpr Shape kHumanoid{24, 18, 40};

// A memory of n samples of a random linear map plus noise, inputs uniform in [-1, 1]^dx.
std::unique_ptr<Memory> LinearMemory(int dx, int dy, int n, uint64_t seed) {
  MemoryOptions options;
  options.input_dim = dx;
  options.output_dim = dy;
  std::unique_ptr<Memory> memory = *Memory::Create(options);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.01);
  std::vector<double> b(dx * dy);
  for (double& v : b) v = u(rng);
  std::vector<double> x(dx), y(dy);
  for (int i = 0; i < n; ++i) {
    for (double& v : x) v = u(rng);
    for (int j = 0; j < dy; ++j) {
      y[j] = noise(rng);
      for (int d = 0; d < dx; ++d) y[j] += b[d * dy + j] * x[d];
    }
    memory->Add(x, y).IgnoreError();
  }
  return memory;
}

std::vector<std::vector<double>> Queries(int dx, int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-0.9, 0.9);
  std::vector<std::vector<double>> queries(n, std::vector<double>(dx));
  for (auto& q : queries)
    for (double& v : q) v = u(rng);
  return queries;
}

// Fit + intervals through the model (PredictFromNeighbors: everything Predict does but the
// search), on 64 fixed neighbour sets.
void BM_FitIntervals(benchmark::State& state, Shape shape, bool press) {
  constexpr int kSets = 64;
  auto memory = LinearMemory(shape.dx, shape.dy, 20 * shape.k, 1);
  const auto queries = Queries(shape.dx, kSets, 2);
  std::vector<std::vector<Neighbor>> sets(kSets);
  for (int s = 0; s < kSets; ++s) memory->FindNearest(queries[s], shape.k, &sets[s]);
  LlrOptions options;
  options.k = shape.k;
  options.reject_outliers = press;
  const LlrModel model = *LlrModel::Create(*memory, options);
  Prediction out;
  for (int s = 0; s < kSets; ++s)
    model.PredictFromNeighbors(queries[s], sets[s], &out).IgnoreError();
  const long before = allocations.load();
  int s = 0;
  for (auto _ : state) {
    model.PredictFromNeighbors(queries[s], sets[s], &out).IgnoreError();
    benchmark::DoNotOptimize(out.interval.data());
    s = (s + 1) % kSets;
  }
  state.counters["allocs_per_query"] =
      double(allocations.load() - before) / static_cast<double>(state.iterations());
  if (out.verdict == Verdict::kNoAnswer) state.SkipWithError(out.reason.c_str());
}
BENCHMARK_CAPTURE(BM_FitIntervals, pendulum_3to3_k5, kPendulum, false);
BENCHMARK_CAPTURE(BM_FitIntervals, two_link_6to4_k10, kTwoLink, false);
BENCHMARK_CAPTURE(BM_FitIntervals, humanoid_24to18_k40, kHumanoid, false);
BENCHMARK_CAPTURE(BM_FitIntervals, pendulum_3to3_k5_press, kPendulum, true);
BENCHMARK_CAPTURE(BM_FitIntervals, humanoid_24to18_k40_press, kHumanoid, true);

// The least-squares core alone (LinearFit::Compute), for comparison with the above; with
// `diagnostics` also the residuals and leverages that PRESS needs (ComputeDiagnostics).
void BM_LinearFitOnly(benchmark::State& state, Shape shape, bool diagnostics) {
  auto memory = LinearMemory(shape.dx, shape.dy, 20 * shape.k, 1);
  const auto queries = Queries(shape.dx, 1, 2);
  std::vector<Neighbor> neighbors;
  memory->FindNearest(queries[0], shape.k, &neighbors);
  std::vector<const double*> x, y;
  for (const Neighbor& n : neighbors) {
    x.push_back(n.input);
    y.push_back(n.output);
  }
  LinearFit fit;
  for (auto _ : state) {
    benchmark::DoNotOptimize(fit.Compute(x, y, queries[0], shape.dy));
    if (diagnostics) {
      fit.ComputeDiagnostics();
      benchmark::DoNotOptimize(fit.leverage(0));
    }
    benchmark::DoNotOptimize(fit.prediction(0));
  }
}
BENCHMARK_CAPTURE(BM_LinearFitOnly, pendulum_3to3_k5, kPendulum, false);
BENCHMARK_CAPTURE(BM_LinearFitOnly, two_link_6to4_k10, kTwoLink, false);
BENCHMARK_CAPTURE(BM_LinearFitOnly, humanoid_24to18_k40, kHumanoid, false);
BENCHMARK_CAPTURE(BM_LinearFitOnly, humanoid_24to18_k40_diagnostics, kHumanoid, true);

// The pendulum shape at N = 1e5: inputs (theta, omega, a) with a discrete a in {-1, 0, 1}.
std::unique_ptr<Memory> PendulumMemory(int n) {
  MemoryOptions options;
  options.input_dim = 3;
  options.output_dim = 3;
  std::unique_ptr<Memory> memory = *Memory::Create(options);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> theta(-3.14, 3.14), omega(-10.0, 10.0);
  std::uniform_int_distribution<int> action(-1, 1);
  for (int i = 0; i < n; ++i) {
    const double t = theta(rng), w = omega(rng), a = action(rng);
    memory->Add({t, w, a}, {t + 0.03 * w, w + 0.3 * a - 0.1 * t, -t * t}).IgnoreError();
  }
  return memory;
}

const Memory& Pendulum1e5() {
  static const Memory* memory = PendulumMemory(100000).release();
  return *memory;
}

std::vector<std::vector<double>> PendulumQueries() {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> theta(-3.0, 3.0), omega(-9.0, 9.0);
  std::vector<std::vector<double>> queries(1024);
  for (int i = 0; i < 1024; ++i) queries[i] = {theta(rng), omega(rng), double(i % 3 - 1)};
  return queries;
}

void BM_PredictPendulum1e5(benchmark::State& state) {
  const Memory& memory = Pendulum1e5();
  const auto queries = PendulumQueries();
  LlrOptions options;
  options.k = 5;
  const LlrModel model = *LlrModel::Create(memory, options);
  Prediction out;
  for (const auto& q : queries) model.Predict(q, &out).IgnoreError();
  const long before = allocations.load();
  size_t i = 0;
  for (auto _ : state) {
    model.Predict(queries[i], &out).IgnoreError();
    benchmark::DoNotOptimize(out.mean.data());
    i = (i + 1) % queries.size();
  }
  state.counters["allocs_per_query"] =
      double(allocations.load() - before) / static_cast<double>(state.iterations());
}
BENCHMARK(BM_PredictPendulum1e5);

// K = 5 searches of `queries` in turn.
void SearchLoop(benchmark::State& state, const Memory& memory,
                const std::vector<std::vector<double>>& queries) {
  std::vector<Neighbor> neighbors;
  size_t i = 0;
  for (auto _ : state) {
    memory.FindNearest(queries[i], 5, &neighbors);
    benchmark::DoNotOptimize(neighbors.data());
    i = (i + 1) % queries.size();
  }
}

void BM_SearchPendulum1e5(benchmark::State& state) {
  SearchLoop(state, Pendulum1e5(), PendulumQueries());
}
BENCHMARK(BM_SearchPendulum1e5);

// Why the search above costs several static kNN queries of kd_tree_bench: the same memory
// after RebuildIndex (one static tree instead of the dynamic tree that an online fill leaves),
// and the first 16 queries cycled instead of 1024 (their points then stay in the cache, as the
// 512 queries of kd_tree_bench's static benchmark largely do).
// Args: rebuilt (0/1), queries (1024 or 16).
void BM_SearchPendulum1e5Parts(benchmark::State& state) {
  static const Memory* rebuilt = [] {
    Memory* m = PendulumMemory(100000).release();
    m->RebuildIndex();
    return m;
  }();
  std::vector<std::vector<double>> queries = PendulumQueries();
  queries.resize(state.range(1));
  SearchLoop(state, state.range(0) ? *rebuilt : Pendulum1e5(), queries);
}
BENCHMARK(BM_SearchPendulum1e5Parts)
    ->ArgNames({"rebuilt", "queries"})
    ->ArgsProduct({{0, 1}, {1024, 16}});

void BM_TQuantileCached(benchmark::State& state) {
  const StudentTTable table(0.95, 40);
  int dof = 1;
  for (auto _ : state) {
    benchmark::DoNotOptimize(table.Quantile(dof));
    dof = dof % 40 + 1;
  }
}
BENCHMARK(BM_TQuantileCached);

void BM_TQuantileBoost(benchmark::State& state) {
  int dof = 1;
  for (auto _ : state) {
    benchmark::DoNotOptimize(StudentTQuantile(0.05, dof));
    dof = dof % 40 + 1;
  }
}
BENCHMARK(BM_TQuantileBoost);

}  // namespace
}  // namespace dynamem

BENCHMARK_MAIN();
