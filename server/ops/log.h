// The daemon's event log: one line per event on stderr, through spdlog, as text
// (`TIME LEVEL EVENT key=value ...`) or as one JSON object a line (`--log_format json`). Events
// are short snake_case names (`session_created`, `checkpoint_failed`, `request_refused`); their
// fields say which session, which call and why. A field never holds a token.
//
// ConfigureLogging replaces spdlog's default logger; call it once, before other threads log.
// Log is thread-safe (spdlog's _mt sink).
#ifndef DYNAMEM_SERVER_OPS_LOG_H_
#define DYNAMEM_SERVER_OPS_LOG_H_

#include <cstdint>
#include <functional>
#include <string>
#include <utility>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "absl/types/span.h"

namespace dynamem::ops {

enum class LogFormat { kText, kJson };
enum class LogLevel { kDebug, kInfo, kWarning, kError, kOff };

struct LogOptions {
  // Default text.
  LogFormat format = LogFormat::kText;
  // Events below this level are dropped. Default info.
  LogLevel level = LogLevel::kInfo;
};

// "text" or "json"; "debug", "info", "warning", "error" or "off". The error names `flag`.
absl::StatusOr<LogFormat> ParseLogFormat(absl::string_view value, absl::string_view flag);
absl::StatusOr<LogLevel> ParseLogLevel(absl::string_view value, absl::string_view flag);

void ConfigureLogging(const LogOptions& options);

using LogField = std::pair<absl::string_view, std::string>;

// One line: `event` with `fields` in their order. Text quotes a value that is empty or holds a
// space, a quote, an '=' or a control character (JSON's escapes); JSON writes every value as a
// string.
void Log(LogLevel level, absl::string_view event, absl::Span<const LogField> fields = {});

// A status as a field value: its code and message ("UNAVAILABLE: disk full").
std::string StatusField(const absl::Status& status);

// At most `burst` events of one key in each window of `interval`, as journald's
// RateLimitIntervalSec and RateLimitBurst: a robot that repeats a bad call at 100 Hz fills the log
// with a few lines, not with every call. The first event let through in a new window carries how
// many of its key were dropped before it. Keys are few (an event's kind, e.g. method and code):
// each is kept. Thread-safe.
class LogLimiter {
 public:
  struct Options {
    // Default 10 s.
    absl::Duration interval = absl::Seconds(10);
    // Default 20 events a window.
    int64_t burst = 20;
  };
  // `now` is the clock (injected for tests).
  explicit LogLimiter(Options options, std::function<absl::Time()> now = absl::Now);

  // Whether an event of `key` is logged now; when it is, `*dropped` is the number of events of
  // `key` dropped since the last one logged.
  bool Allow(absl::string_view key, int64_t* dropped);

 private:
  struct Window {
    absl::Time start;
    int64_t logged = 0;
    int64_t dropped = 0;
  };
  const Options options_;
  const std::function<absl::Time()> now_;
  absl::Mutex mu_;
  absl::flat_hash_map<std::string, Window> windows_ ABSL_GUARDED_BY(mu_);
};

}  // namespace dynamem::ops

#endif  // DYNAMEM_SERVER_OPS_LOG_H_
