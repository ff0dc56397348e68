// FlagParser: the command-line flags of one `dynamem` subcommand. Each subcommand declares its own
// flags into a local parser (no global registry, unlike absl flags), so subcommands can reuse flag
// names with different meanings. Parse errors name the flag and the offending value.
// Ownership: the parser writes into variables the caller owns, which must outlive Parse.
// Thread safety: none needed (one parser per command invocation).
#ifndef DYNAMEM_CLIENT_CLI_FLAG_PARSER_H_
#define DYNAMEM_CLIENT_CLI_FLAG_PARSER_H_

#include <cstdint>
#include <functional>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"

namespace dynamem {

// An inclusive or exclusive bound on a numeric flag. Its message reads "in (0, 1)", ">= 1", ...
struct NumericRange {
  std::optional<double> min;
  std::optional<double> max;
  bool min_exclusive = false;
  bool max_exclusive = false;

  static NumericRange AtLeast(double min) { return {min, std::nullopt, false, false}; }
  static NumericRange Open(double min, double max) { return {min, max, true, true}; }
  bool Contains(double value) const;
  std::string Describe() const;  // e.g. "in (0, 1)" or ">= 1"
};

class FlagParser {
 public:
  // `command` names the subcommand in help text, e.g. "dynamem predict"; `usage` is the one-line
  // synopsis after it and `description` a paragraph shown by --help.
  FlagParser(std::string command, std::string usage, std::string description);

  // Declares --name VALUE. The variable's initial value is the documented default; `required`
  // flags must be given. Values are checked when parsed: integers and doubles must parse fully
  // and lie in `range`.
  void AddString(std::string name, std::string* value, std::string help, bool required = false);
  void AddInt(std::string name, int* value, std::string help, NumericRange range = {},
              bool required = false);
  void AddUint64(std::string name, uint64_t* value, std::string help);
  void AddDouble(std::string name, double* value, std::string help, NumericRange range = {});
  // Declares a switch: --name sets it, --name=true|false sets it explicitly.
  void AddBool(std::string name, bool* value, std::string help);
  // Declares --name VALUE of any type that `parse` reads from text (an enum's names, say);
  // `default_text` is the variable's initial value as Help shows it. parse's error message is
  // the flag's (Parse prefixes the flag name).
  template <typename T>
  void AddParsed(std::string name, T* value, absl::string_view default_text,
                 absl::StatusOr<T> (*parse)(absl::string_view), std::string help) {
    Add({std::move(name), std::move(help), absl::StrCat("\"", default_text, "\""), false, false,
         false, [value, parse](absl::string_view text) {
           absl::StatusOr<T> parsed = parse(text);
           if (!parsed.ok()) return parsed.status();
           *value = *std::move(parsed);
           return absl::OkStatus();
         }});
  }

  // Parses `args` (the arguments after the subcommand). Accepts --name VALUE and --name=VALUE.
  // INVALID_ARGUMENT, with one line naming the flag, on: an unknown flag, a missing value, a value
  // that does not parse or is out of range, a flag given twice, a positional argument, a missing
  // required flag. `--help` / `-h` stop parsing and set help_requested().
  absl::Status Parse(absl::Span<const std::string> args);
  bool help_requested() const { return help_requested_; }
  // Parse, then print Help() to `help_out` if --help was given. True when the command should run,
  // false when it only asked for help.
  absl::StatusOr<bool> ParseOrHelp(absl::Span<const std::string> args, std::ostream& help_out);

  // Usage, description and one line per flag with its default.
  std::string Help() const;

 private:
  struct Flag {
    std::string name;
    std::string help;
    std::string default_text;  // shown in Help; empty for required flags
    bool is_bool = false;
    bool required = false;
    bool seen = false;
    // Parses and stores the text; the error message omits the flag name (Parse prefixes it).
    std::function<absl::Status(absl::string_view)> set;
  };
  Flag* Find(absl::string_view name);
  void Add(Flag flag);

  std::string command_, usage_, description_;
  std::vector<Flag> flags_;
  bool help_requested_ = false;
};

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_CLI_FLAG_PARSER_H_
