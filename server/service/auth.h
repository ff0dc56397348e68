// Who may call what: the rules of a --auth_tokens file and the check of a call's bearer token
// against them. A rule is one line, `TOKEN ROLE [PATTERN,...]`: the role (read < write < admin)
// on the sessions whose names match one of the fnmatch patterns (none: every session); a token
// alone is admin everywhere; a token on several lines has the rights of all of them. Tokens are
// kept as their SHA-256 digests only and compared in constant time; no message names one.
//
// TokenRules is immutable (thread-safe). Authorizer owns the current rules and swaps them
// whole on Reload; Authenticate and Reload may be called from any thread at once, and a Caller
// keeps the rules it was authenticated with alive.
#ifndef DYNAMEM_SERVER_SERVICE_AUTH_H_
#define DYNAMEM_SERVER_SERVICE_AUTH_H_

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"

namespace dynamem::server {

enum class Role { kRead = 1, kWrite = 2, kAdmin = 3 };
absl::string_view RoleName(Role role);

// The RPCs of dynamem.v1.Dynamem, each with the role it needs (RequiredRole).
enum class Method {
  kCreateSession,
  kGetSession,
  kListSessions,
  kDeleteSession,
  kControl,
  kIngest,
  kAct,
  kPredict,
  kLeadIn,
  kGetStats,
  kGetClient,
  kCreateSnapshot,
  kListSnapshots,
  kRestoreSnapshot,
  kDeleteSnapshot,
  kExportSession,
  kImportSession,
  kGetServerInfo,
  kRepairSession,
  kGetReplica,
  kSetReplica,
  kBackupDatabase,
};
inline constexpr int kMethodCount = 22;
absl::string_view MethodName(Method method);
Role RequiredRole(Method method);

// The shortest token accepted (bytes): a guessable token is refused at load.
inline constexpr size_t kMinTokenBytes = 16;

class TokenRules {
 public:
  using Digest = std::array<uint8_t, 32>;  // SHA-256
  struct Grant {
    Role role;
    std::vector<std::string> patterns;  // empty: every session
  };
  // One distinct token and the grants of all its lines.
  struct Entry {
    Digest digest;
    std::vector<Grant> grants;
  };

  // The rules of a file's text; INVALID_ARGUMENT "line N: ..." for the first bad line, or for
  // a text without any token. `source` (the file name) opens every message.
  static absl::StatusOr<TokenRules> Parse(absl::string_view text, absl::string_view source);
  // Reads and parses the file `path` (at most 1 MiB).
  static absl::StatusOr<TokenRules> Load(const std::string& path);

  // The entry of `token`, or null for an unknown one. Every entry is compared, in constant
  // time, whatever matches.
  const Entry* Find(absl::string_view token) const;
  size_t tokens() const { return entries_.size(); }

 private:
  std::vector<Entry> entries_;
};

// The rights of one authenticated token (or of anyone, when the daemon checks no tokens).
class Caller {
 public:
  static Caller Anyone() { return Caller(nullptr, nullptr); }
  Caller(std::shared_ptr<const TokenRules> rules, const TokenRules::Entry* entry)
      : rules_(std::move(rules)), entry_(entry) {}

  // Whether the token holds `role` (or a higher one) on the session called `session`.
  bool May(Role role, absl::string_view session) const;
  // Whether it holds `role` on every session (no session name needs to be known).
  bool MayEverywhere(Role role) const;
  // Whether it holds `role` on any session.
  bool MayAnywhere(Role role) const;
  // The highest role it holds anywhere (for messages).
  Role HighestRole() const;

 private:
  std::shared_ptr<const TokenRules> rules_;  // keeps entry_ alive
  const TokenRules::Entry* entry_;           // null: anyone, admin everywhere
};

class Authorizer {
 public:
  // Loads the rules of `path`; the file's errors (one line, "FILE: line N: ...").
  static absl::StatusOr<std::unique_ptr<Authorizer>> Load(std::string path);

  // Reads the file again: the new rules replace the old ones at once, or, for a file that does
  // not parse, the old ones stay and the error says why. Returns the number of tokens loaded.
  absl::StatusOr<size_t> Reload();

  // The caller whose `authorization` metadata is `header` ("Bearer TOKEN"; null: none sent):
  // UNAUTHENTICATED (reason MISSING_TOKEN or UNKNOWN_TOKEN) otherwise.
  absl::StatusOr<Caller> Authenticate(const absl::string_view* header) const;

  const std::string& path() const { return path_; }
  size_t tokens() const;

 private:
  Authorizer(std::string path, std::shared_ptr<const TokenRules> rules)
      : path_(std::move(path)), rules_(std::move(rules)) {}

  const std::string path_;
  mutable absl::Mutex mu_;
  std::shared_ptr<const TokenRules> rules_ ABSL_GUARDED_BY(mu_);
};

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SERVICE_AUTH_H_
