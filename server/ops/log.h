// The daemon's event log: one line per event on stderr, through spdlog, as text
// (`TIME LEVEL EVENT key=value ...`) or as one JSON object a line (`--log_format json`). Events
// are short snake_case names (`session_created`, `checkpoint_failed`, `request_refused`); their
// fields say which session, which call and why. A field never holds a token.
//
// ConfigureLogging replaces spdlog's default logger; call it once, before other threads log.
// Log is thread-safe (spdlog's _mt sink).
#ifndef DYNAMEM_SERVER_OPS_LOG_H_
#define DYNAMEM_SERVER_OPS_LOG_H_

#include <string>
#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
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

}  // namespace dynamem::ops

#endif  // DYNAMEM_SERVER_OPS_LOG_H_
