// store_bench: how fast the Store makes pendulum-sized transitions (state and next state of 2
// doubles) durable, against a plain batched SQLite insert of the same rows into the same table
// measured in the same run, and how fast it reads a log of 1e6 transitions back (the daemon's
// restart path), and the stall a checkpoint's trim (its log compaction) gives the group commits
// beside checkpoints without one. A plain program; about a minute.
//
//   store_bench [--dir=DIR] [--rows=N] [--only=trim]
//
// DIR (default: a new folder under $TMPDIR or /tmp, removed at the end) must be on the disk to
// measure. Appends come in batches of 100 rows from 1 or 4 client threads, each either waiting
// for every batch's done before sending the next ("sync") or keeping 8 batches in flight
// ("window 8"); every configuration runs on a fresh file, until N rows (default 200000) are
// acked or 3 s have passed, and reports acked rows per second. The reference inserts N rows in
// transactions of 1000 with one prepared statement (synchronous=NORMAL, WAL) into the store's
// own log table; it runs before and after the store configurations, and the ratios use the mean
// of the two. The same reference on a rowid table shows what WITHOUT ROWID buys. --only=trim
// runs the trim's measurement alone: append latencies p50, p99 and max with no checkpoints (the
// reference), with checkpoints, and with checkpoints that trim the log to a window.
#include <sqlite3.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "absl/time/time.h"
#include "bench/sqlite_reference.h"
#include "server/store/double_blob.h"
#include "server/store/schema.h"
#include "server/store/store.h"

namespace dynamem::server {
namespace {

using Clock = std::chrono::steady_clock;

constexpr int kBatchRows = 100;
constexpr int kWindow = 8;
constexpr double kBudgetSeconds = 3.0;
constexpr int64_t kReadLogRows = 1000000;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

using bench::ReferenceInsert;
using bench::ReferenceOpen;

void Die(const std::string& what) {
  std::fprintf(stderr, "store_bench: %s\n", what.c_str());
  std::exit(1);
}

void Check(const absl::Status& status, const char* what) {
  if (!status.ok()) Die(absl::StrCat(what, ": ", status.ToString()));
}

// Pendulum-like transitions: angle, angular velocity, 3 actions.
std::vector<Transition> MakeRows(size_t n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> angle(-3.14159, 3.14159), velocity(-30, 30);
  std::vector<Transition> rows(n);
  for (Transition& t : rows) {
    t.state = {angle(rng), velocity(rng)};
    t.action = static_cast<int32_t>(rng() % 3);
    t.next_state = {t.state[0] + 0.01 * t.state[1], t.state[1] * 0.99};
    t.reward = -std::abs(t.next_state[0]);
  }
  return rows;
}

// ---- The reference: plain SQLite (bench/sqlite_reference.h), and its scan ----

// Seconds to read and decode every row of the reference file, in index order.
double ReferenceScan(const std::string& path, int64_t session, int64_t expected_rows) {
  sqlite3* db = ReferenceOpen(path);
  sqlite3_stmt* select = nullptr;
  sqlite3_prepare_v2(db,
                     "SELECT idx, state, action, reward, next_state, terminal FROM transitions "
                     "WHERE session = ? ORDER BY idx",
                     -1, &select, nullptr);
  sqlite3_bind_int64(select, 1, session);
  const Clock::time_point start = Clock::now();
  Transition t;
  int64_t n = 0;
  double sum = 0;
  while (sqlite3_step(select) == SQLITE_ROW) {
    DecodeDoubles(absl::string_view(static_cast<const char*>(sqlite3_column_blob(select, 1)),
                                    sqlite3_column_bytes(select, 1)),
                  &t.state);
    t.action = sqlite3_column_int(select, 2);
    t.reward = sqlite3_column_double(select, 3);
    DecodeDoubles(absl::string_view(static_cast<const char*>(sqlite3_column_blob(select, 4)),
                                    sqlite3_column_bytes(select, 4)),
                  &t.next_state);
    t.terminal = sqlite3_column_int(select, 5) != 0;
    sum += t.state[0] + t.reward;
    ++n;
  }
  const double seconds = Seconds(start);
  if (n != expected_rows || sum == 12345.678) Die("reference scan: wrong row count");
  sqlite3_finalize(select);
  sqlite3_close(db);
  return seconds;
}

// ---- The store ----

struct Config {
  Durability durability;
  absl::Duration commit_delay;
  int clients;
  int window;  // batches in flight per client; 1 = wait for every done
};

std::string Name(const Config& c) {
  return absl::StrCat(c.durability == Durability::kFull ? "kFull  " : "kNormal", "  delay ",
                      c.commit_delay == StoreOptions().commit_delay
                          ? absl::StrCat(absl::FormatDuration(c.commit_delay), " (default)")
                          : absl::FormatDuration(c.commit_delay),
                      "\t", c.clients, " client", c.clients > 1 ? "s" : " ", "  ",
                      c.window == 1 ? "sync    " : absl::StrCat("window ", c.window));
}

// The batches of one client that wait for their done.
struct Flight {
  explicit Flight(int batches_in_flight) : window(batches_in_flight) {}
  bool HasRoom() const { return in_flight < window; }
  bool Idle() const { return in_flight == 0; }

  const int window;
  absl::Mutex mu;
  int in_flight = 0;  // guarded by mu
};

// Acked rows per second.
double RunStore(const std::string& path, const Config& config, const std::vector<Transition>& pool,
                int64_t max_rows) {
  std::filesystem::remove(path);
  std::filesystem::remove(path + "-wal");
  std::filesystem::remove(path + "-shm");
  StoreOptions options;
  options.path = path;
  options.durability = config.durability;
  options.commit_delay = config.commit_delay;
  absl::StatusOr<std::unique_ptr<Store>> store = Store::Open(options);
  Check(store.status(), "Store::Open");
  std::vector<int64_t> sessions;
  for (int c = 0; c < config.clients; ++c) {
    absl::StatusOr<SessionRecord> s = (*store)->CreateSession(absl::StrCat("s", c), "");
    Check(s.status(), "CreateSession");
    sessions.push_back(s->id);
  }
  // Every batch is built before the clock starts.
  const int batches_per_client = static_cast<int>(max_rows / kBatchRows / config.clients);
  std::vector<std::vector<std::vector<Transition>>> batches(config.clients);
  for (int c = 0; c < config.clients; ++c) {
    for (int b = 0; b < batches_per_client; ++b) {
      const size_t first = (static_cast<size_t>(c) * batches_per_client + b) * kBatchRows %
                           (pool.size() - kBatchRows);
      batches[c].emplace_back(pool.begin() + first, pool.begin() + first + kBatchRows);
    }
  }

  std::atomic<int64_t> acked{0};
  std::atomic<bool> failed{false};
  const Clock::time_point start = Clock::now();
  std::vector<std::thread> threads;
  for (int c = 0; c < config.clients; ++c) {
    threads.emplace_back([&, c] {
      Flight flight{config.window};
      for (int b = 0; b < batches_per_client && Seconds(start) < kBudgetSeconds; ++b) {
        {
          absl::MutexLock lock(&flight.mu);
          flight.mu.Await(absl::Condition(&flight, &Flight::HasRoom));
          ++flight.in_flight;
        }
        (*store)->Append(sessions[c], "client", b, std::move(batches[c][b]), [&](absl::Status s) {
          if (!s.ok()) failed = true;
          acked.fetch_add(kBatchRows);
          absl::MutexLock lock(&flight.mu);
          --flight.in_flight;
        });
      }
      absl::MutexLock lock(&flight.mu);
      flight.mu.Await(absl::Condition(&flight, &Flight::Idle));
    });
  }
  for (std::thread& t : threads) t.join();
  const double seconds = Seconds(start);
  if (failed) Die(absl::StrCat(Name(config), ": an append failed"));
  return acked.load() / seconds;
}

// ---- The checkpoint's trim: the stall it gives group commits ----

enum class Checkpoints { kNone, kPlain, kTrim };

const char* Name(Checkpoints mode) {
  switch (mode) {
    case Checkpoints::kNone:
      return "no checkpoints          ";
    case Checkpoints::kPlain:
      return "checkpoints, no trim    ";
    case Checkpoints::kTrim:
      return "checkpoints with a trim ";
  }
  return "";
}

constexpr int64_t kWindowRows = 100000;  // what a capacity-bounded memory holds
constexpr size_t kAgentBytes = 256 << 10;
constexpr absl::Duration kCheckpointEvery = absl::Milliseconds(500);
constexpr double kTrimSeconds = 3.0;
constexpr int kTrimRounds = 3;

struct TrimRun {
  std::vector<double> append_ms;      // each append, Append to its done
  std::vector<double> checkpoint_ms;  // each PutCheckpoint
};

// One client appends 100-row batches, each as soon as the one before is acked, for kTrimSeconds
// to a session whose log holds kWindowRows plus a backlog, while the main thread puts a
// checkpoint every kCheckpointEvery; with kTrim each checkpoint compacts `trim_rows` rows of the
// backlog away (as a checkpoint does after an interval in which as many were ingested).
void RunTrim(const std::string& path, Checkpoints mode, int64_t trim_rows,
             const std::vector<Transition>& pool, TrimRun& run) {
  std::filesystem::remove(path);
  std::filesystem::remove(path + "-wal");
  std::filesystem::remove(path + "-shm");
  StoreOptions options;
  options.path = path;
  options.commit_delay = absl::ZeroDuration();
  absl::StatusOr<std::unique_ptr<Store>> opened = Store::Open(options);
  Check(opened.status(), "Store::Open");
  Store& store = **opened;
  const int64_t session = store.CreateSession("capped", "")->id;
  const int64_t checkpoints =
      static_cast<int64_t>(kTrimSeconds / absl::ToDoubleSeconds(kCheckpointEvery));
  const int64_t prefill = kWindowRows + trim_rows * (checkpoints + 1);
  for (int64_t first = 0; first < prefill; first += 10000) {
    std::vector<Transition> batch;
    for (int64_t i = first; i < first + 10000; ++i) batch.push_back(pool[i % pool.size()]);
    store.Append(session, "", 0, std::move(batch), nullptr);
  }
  Check(store.Flush(), "Flush");

  std::atomic<int64_t> durable{(prefill + 9999) / 10000 * 10000};
  std::atomic<bool> stop{false};
  std::thread client([&] {
    for (int64_t b = 0; !stop; ++b) {
      const size_t first = static_cast<size_t>(b * kBatchRows) % (pool.size() - kBatchRows);
      absl::Notification acked;
      const Clock::time_point sent = Clock::now();
      store.Append(session, "client", b,
                   std::vector<Transition>(pool.begin() + first, pool.begin() + first + kBatchRows),
                   [&](absl::Status s) {
                     Check(s, "Append");
                     acked.Notify();
                   });
      acked.WaitForNotification();
      run.append_ms.push_back(Seconds(sent) * 1e3);
      durable += kBatchRows;
    }
  });
  const std::string agent(kAgentBytes, 'a');
  LogStart trim;
  for (int64_t c = 0; c < checkpoints; ++c) {
    std::this_thread::sleep_for(absl::ToChronoNanoseconds(kCheckpointEvery));
    if (mode == Checkpoints::kNone) continue;
    const int64_t size = durable;
    trim.index = std::min(size - kWindowRows, trim.index + trim_rows);
    const Clock::time_point put = Clock::now();
    Check(store.PutCheckpoint(session, {agent, size, 0},
                              mode == Checkpoints::kTrim ? &trim : nullptr),
          "PutCheckpoint");
    run.checkpoint_ms.push_back(Seconds(put) * 1e3);
  }
  stop = true;
  client.join();
}

// The q-quantile of `values` (sorted in place).
double Quantile(std::vector<double>& values, double q) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  return values[std::min(values.size() - 1, static_cast<size_t>(q * values.size()))];
}

void RunTrimStall(const std::string& dir, const std::vector<Transition>& pool) {
  for (int64_t trim_rows : {int64_t{10000}, int64_t{100000}}) {
    std::printf(
        "\nthe checkpoint's trim: 1 client appending %d-row batches back to back (NORMAL, "
        "commit delay 0) to a session of %lld rows and a backlog, a %zu KiB checkpoint every %s "
        "trimming %lld rows; %d rounds of %.0f s per row, interleaved\n",
        kBatchRows, static_cast<long long>(kWindowRows), kAgentBytes >> 10,
        absl::FormatDuration(kCheckpointEvery).c_str(), static_cast<long long>(trim_rows),
        kTrimRounds, kTrimSeconds);
    std::printf("  %-24s %8s %8s %8s %8s  %s\n", "", "appends", "p50 ms", "p99 ms", "max ms",
                "(ratios to no checkpoints)  checkpoints: n, p50 ms, max ms");
    TrimRun runs[3];
    const Checkpoints modes[] = {Checkpoints::kNone, Checkpoints::kPlain, Checkpoints::kTrim};
    for (int round = 0; round < kTrimRounds; ++round) {
      for (int m = 0; m < 3; ++m) RunTrim(dir + "/trim.db", modes[m], trim_rows, pool, runs[m]);
    }
    double base[3] = {0, 0, 0};
    for (int m = 0; m < 3; ++m) {
      TrimRun& run = runs[m];
      const double figures[3] = {Quantile(run.append_ms, 0.5), Quantile(run.append_ms, 0.99),
                                 Quantile(run.append_ms, 1.0)};
      if (m == 0) std::copy(figures, figures + 3, base);
      std::printf("  %s %8zu %8.3f %8.3f %8.2f  (%.2fx %.2fx %.2fx)", Name(modes[m]),
                  run.append_ms.size(), figures[0], figures[1], figures[2], figures[0] / base[0],
                  figures[1] / base[1], figures[2] / base[2]);
      if (!run.checkpoint_ms.empty()) {
        std::printf("  %zu, %.1f, %.1f", run.checkpoint_ms.size(), Quantile(run.checkpoint_ms, 0.5),
                    Quantile(run.checkpoint_ms, 1.0));
      }
      std::printf("\n");
    }
    std::fflush(stdout);
  }
}

int Run(int argc, char** argv) {
  std::string dir;
  int64_t rows = 200000;
  bool trim_only = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg.rfind("--dir=", 0) == 0) {
      dir = arg.substr(6);
    } else if (arg.rfind("--rows=", 0) == 0) {
      rows = std::max<int64_t>(1000, std::atoll(arg.c_str() + 7));
    } else if (arg == "--only=trim") {
      trim_only = true;
    } else {
      Die(absl::StrCat("unknown argument ", arg,
                       "; usage: store_bench [--dir=DIR] [--rows=N] [--only=trim]"));
    }
  }
  bool remove_dir = false;
  if (dir.empty()) {
    const char* tmp = std::getenv("TMPDIR");
    std::string templ = absl::StrCat(tmp ? tmp : "/tmp", "/store_bench_XXXXXX");
    if (mkdtemp(templ.data()) == nullptr) Die("mkdtemp");
    dir = templ;
    remove_dir = true;
  }
  std::printf("store_bench --dir=%s --rows=%lld  (SQLite %s, %u cores)\n", dir.c_str(),
              static_cast<long long>(rows), sqlite3_libversion(),
              std::thread::hardware_concurrency());

  const std::vector<Transition> pool = MakeRows(std::max<int64_t>(rows, 100000), 1);
  if (trim_only) {
    RunTrimStall(dir, pool);
    if (remove_dir) std::filesystem::remove_all(dir);
    return 0;
  }
  const std::string ref_path = dir + "/reference.db";
  const std::vector<Transition> ref_rows(pool.begin(), pool.begin() + rows);
  const double ref_before = ReferenceInsert(ref_path, ref_rows, /*rowid=*/false);

  std::printf("\nappends of %d-row batches, acked rows/s (ratio to the reference insert)\n",
              kBatchRows);
  std::vector<std::pair<Config, double>> results;
  for (Durability durability : {Durability::kNormal, Durability::kFull}) {
    for (absl::Duration delay : {absl::ZeroDuration(), absl::Milliseconds(10)}) {
      for (int clients : {1, 4}) {
        for (int window : {1, kWindow}) {
          const Config config{durability, delay, clients, window};
          results.emplace_back(config, RunStore(dir + "/store.db", config, pool, rows));
          std::fflush(stdout);
        }
      }
    }
  }
  const double ref_after = ReferenceInsert(ref_path, ref_rows, /*rowid=*/false);
  const double reference = (ref_before + ref_after) / 2;
  for (const auto& [config, rate] : results) {
    std::printf("  %s\t%9.0f rows/s  %5.2fx\n", Name(config).c_str(), rate, rate / reference);
  }
  std::printf(
      "  reference: plain SQLite, 1000 rows/transaction, NORMAL: %.0f rows/s (before %.0f, "
      "after %.0f)\n",
      reference, ref_before, ref_after);

  // Schema choice: WITHOUT ROWID against a rowid table, insert and full scan.
  const double without_insert = ReferenceInsert(ref_path, ref_rows, false);
  const double without_scan = ReferenceScan(ref_path, 1, rows);
  const double rowid_insert = ReferenceInsert(ref_path, ref_rows, true);
  const double rowid_scan = ReferenceScan(ref_path, 1, rows);
  std::printf(
      "\nlog table, plain SQLite, %lld rows: WITHOUT ROWID insert %.0f rows/s, scan %.3f s; "
      "rowid insert %.0f rows/s, scan %.3f s (WITHOUT ROWID: %.2fx insert, %.2fx scan)\n",
      static_cast<long long>(rows), without_insert, without_scan, rowid_insert, rowid_scan,
      without_insert / rowid_insert, rowid_scan / without_scan);

  // The restart path: a log of 1e6 transitions read back through the Store.
  const std::string big = dir + "/big.db";
  int64_t session = 0;
  {
    StoreOptions options;
    options.path = big;
    options.commit_delay = absl::ZeroDuration();
    std::unique_ptr<Store> store = *Store::Open(options);
    session = store->CreateSession("big", "")->id;
    for (int64_t first = 0; first < kReadLogRows; first += 10000) {
      std::vector<Transition> batch;
      for (int64_t i = first; i < first + 10000; ++i) batch.push_back(pool[i % pool.size()]);
      store->Append(session, "", 0, std::move(batch), nullptr);
    }
    Check(store->Flush(), "Flush");
  }
  Clock::time_point start = Clock::now();
  StoreOptions options;
  options.path = big;
  std::unique_ptr<Store> store = *Store::Open(options);
  const double open_seconds = Seconds(start);
  start = Clock::now();
  int64_t n = 0;
  double sum = 0;
  Check(store->ReadLog(session, 0,
                       [&](int64_t, const Transition& t) {
                         ++n;
                         sum += t.state[0] + t.reward;
                         return absl::OkStatus();
                       }),
        "ReadLog");
  const double read_seconds = Seconds(start);
  if (n != kReadLogRows || sum == 12345.678) Die("ReadLog: wrong row count");
  store.reset();
  const double raw_seconds = ReferenceScan(big, session, kReadLogRows);
  std::printf(
      "\nrestart path, %lld transitions: Store::Open %.3f s, ReadLog %.3f s (%.0f rows/s); "
      "plain SQLite scan of the same table %.3f s (ReadLog / plain: %.2fx)\n",
      static_cast<long long>(kReadLogRows), open_seconds, read_seconds, kReadLogRows / read_seconds,
      raw_seconds, read_seconds / raw_seconds);
  RunTrimStall(dir, pool);
  if (remove_dir) std::filesystem::remove_all(dir);
  return 0;
}

}  // namespace
}  // namespace dynamem::server

int main(int argc, char** argv) { return dynamem::server::Run(argc, argv); }
