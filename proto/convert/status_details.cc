#include "proto/convert/status_details.h"

#include <cctype>
#include <cstdint>
#include <utility>

#include "absl/strings/cord.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "dynamem/v1/errors.pb.h"

namespace dynamem {
namespace {

// Payload keys of the absl::Status; never on the wire.
constexpr absl::string_view kReasonKey = "dynamem.v1/reason";
constexpr absl::string_view kFieldKey = "dynamem.v1/field";
constexpr absl::string_view kRetryKey = "dynamem.v1/retry_delay_ms";

constexpr absl::string_view kTypePrefix = "type.googleapis.com/";

// An error that was given no reason of its own: INVALID_FIELD for a refused request field,
// the code's name otherwise ("NOT_FOUND", ...).
std::string DefaultReason(absl::StatusCode code) {
  if (code == absl::StatusCode::kInvalidArgument) return std::string(reason::kInvalidField);
  return absl::StatusCodeToString(code);
}

std::optional<std::string> Payload(const absl::Status& status, absl::string_view key) {
  absl::optional<absl::Cord> value = status.GetPayload(key);
  if (!value.has_value()) return std::nullopt;
  return std::string(*value);
}

// The field path a message opens with: names and [index]es joined by dots, then a space, a
// colon or the end.
std::optional<std::string> LeadingFieldPath(absl::string_view message) {
  size_t i = 0;
  bool expect_name = true;
  while (i < message.size()) {
    const char c = message[i];
    if (expect_name) {
      if (!(std::isalpha(static_cast<unsigned char>(c)) || c == '_')) return std::nullopt;
      while (i < message.size() &&
             (std::isalnum(static_cast<unsigned char>(message[i])) || message[i] == '_')) {
        ++i;
      }
      expect_name = false;
    } else if (c == '[') {
      const size_t close = message.find(']', i);
      if (close == absl::string_view::npos || close == i + 1) return std::nullopt;
      for (size_t j = i + 1; j < close; ++j) {
        if (!std::isdigit(static_cast<unsigned char>(message[j]))) return std::nullopt;
      }
      i = close + 1;
    } else if (c == '.') {
      ++i;
      expect_name = true;
    } else {
      break;
    }
  }
  if (expect_name || i == 0) return std::nullopt;
  if (i < message.size() && message[i] != ' ' && message[i] != ':') return std::nullopt;
  return std::string(message.substr(0, i));
}

template <typename Message>
void Pack(const Message& message, v1::RpcStatus* out) {
  google::protobuf::Any* any = out->add_details();
  any->set_type_url(absl::StrCat(kTypePrefix, Message::descriptor()->full_name()));
  message.SerializeToString(any->mutable_value());
}

template <typename Message>
bool Unpack(const google::protobuf::Any& any, Message* message) {
  return any.type_url() == absl::StrCat(kTypePrefix, Message::descriptor()->full_name()) &&
         message->ParseFromString(any.value());
}

}  // namespace

absl::Status InvalidField(absl::string_view field, absl::string_view what) {
  return WithField(absl::InvalidArgumentError(absl::StrCat(field, " ", what)), field);
}

absl::Status WithReason(absl::Status status, absl::string_view reason) {
  if (!status.ok()) status.SetPayload(kReasonKey, absl::Cord(reason));
  return status;
}

absl::Status WithField(absl::Status status, absl::string_view field) {
  if (!status.ok()) status.SetPayload(kFieldKey, absl::Cord(field));
  return status;
}

absl::Status WithRetryDelay(absl::Status status, absl::Duration delay) {
  if (!status.ok()) {
    status.SetPayload(kRetryKey, absl::Cord(absl::StrCat(absl::ToInt64Milliseconds(delay))));
  }
  return status;
}

absl::Status Prefixed(absl::string_view prefix, const absl::Status& status) {
  if (status.ok()) return status;
  absl::Status out(status.code(), absl::StrCat(prefix, status.message()));
  status.ForEachPayload(
      [&](absl::string_view key, const absl::Cord& value) { out.SetPayload(key, value); });
  // The field the unprefixed message opens with would be lost in the prefixed one.
  if (std::optional<std::string> field = FieldOf(status)) out = WithField(std::move(out), *field);
  return out;
}

absl::Status InField(absl::string_view parent, const absl::Status& status) {
  const std::optional<std::string> field = FieldOf(status);
  absl::Status out = Prefixed(absl::StrCat(parent, "."), status);
  if (field.has_value()) out = WithField(std::move(out), absl::StrCat(parent, ".", *field));
  return out;
}

std::string ReasonOf(const absl::Status& status) {
  if (status.ok()) return "";
  if (std::optional<std::string> reason = Payload(status, kReasonKey)) return *reason;
  return DefaultReason(status.code());
}

std::optional<std::string> FieldOf(const absl::Status& status) {
  if (std::optional<std::string> field = Payload(status, kFieldKey)) return field;
  if (status.code() != absl::StatusCode::kInvalidArgument) return std::nullopt;
  return LeadingFieldPath(status.message());
}

std::optional<absl::Duration> RetryDelayOf(const absl::Status& status) {
  if (std::optional<std::string> ms = Payload(status, kRetryKey)) {
    int64_t value = 0;
    if (absl::SimpleAtoi(*ms, &value) && value >= 0) return absl::Milliseconds(value);
  }
  if (status.code() == absl::StatusCode::kUnavailable) return absl::Seconds(1);
  return std::nullopt;
}

std::string EncodeDetails(const absl::Status& status, absl::string_view message) {
  if (status.ok()) return "";
  v1::RpcStatus rpc;
  rpc.set_code(static_cast<int32_t>(status.code()));
  rpc.set_message(std::string(message));
  v1::ErrorInfo info;
  info.set_reason(ReasonOf(status));
  info.set_domain(std::string(kErrorDomain));
  Pack(info, &rpc);
  if (std::optional<std::string> field = FieldOf(status)) {
    v1::BadRequest bad;
    v1::BadRequest::FieldViolation* violation = bad.add_field_violations();
    violation->set_field(*field);
    violation->set_description(std::string(message));
    Pack(bad, &rpc);
  }
  if (std::optional<absl::Duration> delay = RetryDelayOf(status)) {
    v1::RetryInfo retry;
    const int64_t ms = absl::ToInt64Milliseconds(*delay);
    retry.mutable_retry_delay()->set_seconds(ms / 1000);
    retry.mutable_retry_delay()->set_nanos(static_cast<int32_t>(ms % 1000) * 1000000);
    Pack(retry, &rpc);
  }
  return rpc.SerializeAsString();
}

absl::Status DecodeDetails(absl::StatusCode code, absl::string_view message,
                           absl::string_view details) {
  absl::Status status(code, message);
  v1::RpcStatus rpc;
  if (status.ok() || details.empty() || !rpc.ParseFromString(std::string(details))) {
    return status;
  }
  for (const google::protobuf::Any& any : rpc.details()) {
    v1::ErrorInfo info;
    v1::BadRequest bad;
    v1::RetryInfo retry;
    if (Unpack(any, &info)) {
      status = WithReason(std::move(status), info.reason());
    } else if (Unpack(any, &bad) && bad.field_violations_size() > 0) {
      status = WithField(std::move(status), bad.field_violations(0).field());
    } else if (Unpack(any, &retry)) {
      status =
          WithRetryDelay(std::move(status), absl::Seconds(retry.retry_delay().seconds()) +
                                                absl::Nanoseconds(retry.retry_delay().nanos()));
    }
  }
  return status;
}

}  // namespace dynamem
