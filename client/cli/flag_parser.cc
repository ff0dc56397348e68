#include "client/cli/flag_parser.h"

#include <cassert>
#include <cmath>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace dynamem {
namespace {

std::string FormatNumber(double value) { return absl::StrFormat("%g", value); }

}  // namespace

bool NumericRange::Contains(double value) const {
  if (min && (min_exclusive ? value <= *min : value < *min)) return false;
  if (max && (max_exclusive ? value >= *max : value > *max)) return false;
  return true;
}

std::string NumericRange::Describe() const {
  if (min && max) {
    return absl::StrCat("in ", min_exclusive ? "(" : "[", FormatNumber(*min), ", ",
                        FormatNumber(*max), max_exclusive ? ")" : "]");
  }
  if (min) return absl::StrCat(min_exclusive ? "> " : ">= ", FormatNumber(*min));
  if (max) return absl::StrCat(max_exclusive ? "< " : "<= ", FormatNumber(*max));
  return "any number";
}

FlagParser::FlagParser(std::string command, std::string usage, std::string description)
    : command_(std::move(command)),
      usage_(std::move(usage)),
      description_(std::move(description)) {}

void FlagParser::Add(Flag flag) {
  assert(Find(flag.name) == nullptr);
  flags_.push_back(std::move(flag));
}

void FlagParser::AddString(std::string name, std::string* value, std::string help, bool required) {
  Add({std::move(name), std::move(help), required ? "" : absl::StrCat("\"", *value, "\""), false,
       required, false, [value](absl::string_view text) {
         *value = std::string(text);
         return absl::OkStatus();
       }});
}

void FlagParser::AddInt(std::string name, int* value, std::string help, NumericRange range,
                        bool required) {
  Add({std::move(name), std::move(help), required ? "" : absl::StrCat(*value), false, required,
       false, [value, range](absl::string_view text) {
         int parsed;
         if (!absl::SimpleAtoi(text, &parsed)) {
           return absl::InvalidArgumentError(absl::StrCat("'", text, "' is not an integer"));
         }
         if (!range.Contains(parsed)) {
           return absl::InvalidArgumentError(
               absl::StrCat("must be ", range.Describe(), ", got ", parsed));
         }
         *value = parsed;
         return absl::OkStatus();
       }});
}

void FlagParser::AddUint64(std::string name, uint64_t* value, std::string help) {
  Add({std::move(name), std::move(help), absl::StrCat(*value), false, false, false,
       [value](absl::string_view text) {
         if (!absl::SimpleAtoi(text, value)) {
           return absl::InvalidArgumentError(
               absl::StrCat("'", text, "' is not a non-negative integer"));
         }
         return absl::OkStatus();
       }});
}

void FlagParser::AddDouble(std::string name, double* value, std::string help, NumericRange range) {
  Add({std::move(name), std::move(help), FormatNumber(*value), false, false, false,
       [value, range](absl::string_view text) {
         double parsed;
         if (!absl::SimpleAtod(text, &parsed) || !std::isfinite(parsed)) {
           return absl::InvalidArgumentError(absl::StrCat("'", text, "' is not a finite number"));
         }
         if (!range.Contains(parsed)) {
           return absl::InvalidArgumentError(
               absl::StrCat("must be ", range.Describe(), ", got ", text));
         }
         *value = parsed;
         return absl::OkStatus();
       }});
}

void FlagParser::AddBool(std::string name, bool* value, std::string help) {
  Add({std::move(name), std::move(help), *value ? "true" : "false", true, false, false,
       [value](absl::string_view text) {
         if (text == "true" || text == "1") {
           *value = true;
         } else if (text == "false" || text == "0") {
           *value = false;
         } else {
           return absl::InvalidArgumentError(
               absl::StrCat("'", text, "' is not true, false, 1 or 0"));
         }
         return absl::OkStatus();
       }});
}

FlagParser::Flag* FlagParser::Find(absl::string_view name) {
  for (Flag& flag : flags_) {
    if (flag.name == name) return &flag;
  }
  return nullptr;
}

absl::Status FlagParser::Parse(absl::Span<const std::string> args) {
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (arg == "--help" || arg == "-h") {
      help_requested_ = true;
      return absl::OkStatus();
    }
    if (!absl::StartsWith(arg, "--") || arg.size() == 2) {
      return absl::InvalidArgumentError(absl::StrCat(
          "unexpected argument '", arg, "' (flags are --name VALUE; see ", command_, " --help)"));
    }
    const size_t eq = arg.find('=');
    const std::string name = arg.substr(2, eq == std::string::npos ? std::string::npos : eq - 2);
    Flag* flag = Find(name);
    if (flag == nullptr) {
      return absl::InvalidArgumentError(
          absl::StrCat("unknown flag --", name, " (see ", command_, " --help)"));
    }
    if (flag->seen) return absl::InvalidArgumentError(absl::StrCat("--", name, " given twice"));
    flag->seen = true;
    std::string text;
    if (eq != std::string::npos) {
      text = arg.substr(eq + 1);
    } else if (flag->is_bool) {
      text = "true";
    } else if (i + 1 < args.size()) {
      text = args[++i];
    } else {
      return absl::InvalidArgumentError(absl::StrCat("--", name, " needs a value"));
    }
    if (absl::Status s = flag->set(text); !s.ok()) {
      return absl::InvalidArgumentError(absl::StrCat("--", name, ": ", s.message()));
    }
  }
  for (const Flag& flag : flags_) {
    if (flag.required && !flag.seen) {
      return absl::InvalidArgumentError(absl::StrCat("missing required flag --", flag.name));
    }
  }
  return absl::OkStatus();
}

std::string FlagParser::Help() const {
  std::string out = absl::StrCat("usage: ", command_, " ", usage_, "\n\n", description_, "\n");
  if (!flags_.empty()) absl::StrAppend(&out, "\nflags:\n");
  for (const Flag& flag : flags_) {
    absl::StrAppend(
        &out, "  --", flag.name, flag.is_bool ? "" : " VALUE", "\n      ", flag.help,
        flag.required ? " (required)" : absl::StrCat(" (default ", flag.default_text, ")"), "\n");
  }
  return out;
}

absl::StatusOr<bool> FlagParser::ParseOrHelp(absl::Span<const std::string> args,
                                             std::ostream& help_out) {
  if (absl::Status s = Parse(args); !s.ok()) return s;
  if (help_requested_) help_out << Help();
  return !help_requested_;
}

}  // namespace dynamem
