// JsonWriter: one JSON value built as compact text, for the `--json` output of the remote
// commands (numbers stay numbers, unlike protobuf's JSON mapping, which quotes 64-bit
// integers). Non-finite doubles, which JSON cannot hold, are written as null. Misuse (a value
// where a key is due) is an assert. One writer per output; not thread-safe.
#ifndef DYNAMEM_CLIENT_CLI_JSON_H_
#define DYNAMEM_CLIENT_CLI_JSON_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/strings/string_view.h"
#include "absl/types/span.h"

namespace dynamem {

class JsonWriter {
 public:
  JsonWriter& BeginObject();
  JsonWriter& EndObject();
  JsonWriter& BeginArray();
  JsonWriter& EndArray();
  // The key of the next value inside an object.
  JsonWriter& Key(absl::string_view key);

  JsonWriter& String(absl::string_view value);
  JsonWriter& Number(double value);  // 17 significant digits: doubles round-trip
  JsonWriter& Int(int64_t value);
  JsonWriter& Uint(uint64_t value);
  JsonWriter& Bool(bool value);
  JsonWriter& Numbers(absl::Span<const double> values);  // an array
  JsonWriter& Strings(absl::Span<const std::string> values);

  // The text so far; complete once every object and array is closed.
  const std::string& text() const { return text_; }

 private:
  void BeforeValue();
  void AppendQuoted(absl::string_view value);

  std::string text_;
  // Per open object or array: whether it has a member yet, and whether it is an object.
  struct Level {
    bool object;
    bool has_member = false;
    bool key_pending = false;
  };
  std::vector<Level> levels_;
};

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_CLI_JSON_H_
