#include "server/ops/log.h"

#include <memory>

#include "absl/strings/str_cat.h"
#include "nlohmann/json.hpp"
#include "spdlog/sinks/stdout_sinks.h"
#include "spdlog/spdlog.h"

namespace dynamem::ops {
namespace {

LogFormat format = LogFormat::kText;  // written by ConfigureLogging only, before any Log

spdlog::level::level_enum ToSpdlog(LogLevel level) {
  switch (level) {
    case LogLevel::kDebug:
      return spdlog::level::debug;
    case LogLevel::kInfo:
      return spdlog::level::info;
    case LogLevel::kWarning:
      return spdlog::level::warn;
    case LogLevel::kError:
      return spdlog::level::err;
    case LogLevel::kOff:
      break;
  }
  return spdlog::level::off;
}

// A JSON string literal of `value` (quotes and escapes; invalid UTF-8 replaced).
std::string Quoted(absl::string_view value) {
  return nlohmann::json(std::string(value))
      .dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

bool NeedsQuotes(absl::string_view value) {
  if (value.empty()) return true;
  for (char c : value) {
    if (c == ' ' || c == '"' || c == '=' || static_cast<unsigned char>(c) < 0x20) return true;
  }
  return false;
}

}  // namespace

absl::StatusOr<LogFormat> ParseLogFormat(absl::string_view value, absl::string_view flag) {
  if (value == "text") return LogFormat::kText;
  if (value == "json") return LogFormat::kJson;
  return absl::InvalidArgumentError(absl::StrCat(flag, " must be text or json, got '", value, "'"));
}

absl::StatusOr<LogLevel> ParseLogLevel(absl::string_view value, absl::string_view flag) {
  if (value == "debug") return LogLevel::kDebug;
  if (value == "info") return LogLevel::kInfo;
  if (value == "warning") return LogLevel::kWarning;
  if (value == "error") return LogLevel::kError;
  if (value == "off") return LogLevel::kOff;
  return absl::InvalidArgumentError(
      absl::StrCat(flag, " must be debug, info, warning, error or off, got '", value, "'"));
}

void ConfigureLogging(const LogOptions& options) {
  format = options.format;
  auto logger = std::make_shared<spdlog::logger>("dynamemd",
                                                 std::make_shared<spdlog::sinks::stderr_sink_mt>());
  // Times in UTC with microseconds; the JSON line is an object whose other members Log writes.
  logger->set_pattern(options.format == LogFormat::kJson
                          ? R"({"time":"%Y-%m-%dT%H:%M:%S.%fZ","level":"%l",%v})"
                          : "%Y-%m-%dT%H:%M:%S.%fZ %l %v",
                      spdlog::pattern_time_type::utc);
  logger->set_level(ToSpdlog(options.level));
  // Each event is flushed: a crash must not take the lines that led to it.
  logger->flush_on(spdlog::level::trace);
  spdlog::set_default_logger(std::move(logger));
}

void Log(LogLevel level, absl::string_view event, absl::Span<const LogField> fields) {
  const spdlog::level::level_enum spd_level = ToSpdlog(level);
  if (!spdlog::should_log(spd_level)) return;
  std::string line;
  if (format == LogFormat::kJson) {
    absl::StrAppend(&line, "\"event\":", Quoted(event));
    for (const LogField& field : fields) {
      absl::StrAppend(&line, ",", Quoted(field.first), ":", Quoted(field.second));
    }
  } else {
    line = std::string(event);
    for (const LogField& field : fields) {
      absl::StrAppend(&line, " ", field.first, "=",
                      NeedsQuotes(field.second) ? Quoted(field.second) : field.second);
    }
  }
  spdlog::log(spd_level, "{}", line);
}

std::string StatusField(const absl::Status& status) {
  return absl::StrCat(absl::StatusCodeToString(status.code()), ": ", status.message());
}

LogLimiter::LogLimiter(Options options, std::function<absl::Time()> now)
    : options_(options), now_(std::move(now)) {}

bool LogLimiter::Allow(absl::string_view key, int64_t* dropped) {
  const absl::Time now = now_();
  absl::MutexLock lock(&mu_);
  auto [it, inserted] = windows_.try_emplace(key);
  Window& window = it->second;
  if (inserted || now - window.start >= options_.interval) {
    window.start = now;
    window.logged = 0;
  }
  if (window.logged >= options_.burst) {
    ++window.dropped;
    return false;
  }
  ++window.logged;
  *dropped = window.dropped;
  window.dropped = 0;
  return true;
}

}  // namespace dynamem::ops
