#include "server/service/auth.h"

#include <fnmatch.h>
#include <openssl/crypto.h>
#include <openssl/sha.h>

#include <fstream>
#include <sstream>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "proto/convert/status_details.h"

namespace dynamem::server {
namespace {

constexpr size_t kMaxFileBytes = 1 << 20;

struct MethodInfo {
  absl::string_view name;
  Role role;
};

// In the order of Method.
constexpr MethodInfo kMethods[kMethodCount] = {
    {"CreateSession", Role::kWrite},
    {"GetSession", Role::kRead},
    {"ListSessions", Role::kRead},
    {"DeleteSession", Role::kAdmin},
    {"Control", Role::kWrite},
    {"Ingest", Role::kWrite},
    {"Act", Role::kRead},
    {"Predict", Role::kRead},
    {"LeadIn", Role::kRead},
    {"GetStats", Role::kRead},
    {"GetClient", Role::kRead},
    {"CreateSnapshot", Role::kWrite},
    {"ListSnapshots", Role::kRead},
    {"RestoreSnapshot", Role::kAdmin},
    {"DeleteSnapshot", Role::kAdmin},
    {"ExportSession", Role::kAdmin},
    {"ImportSession", Role::kAdmin},
    {"GetServerInfo", Role::kRead},
    {"RepairSession", Role::kAdmin},
    {"GetReplica", Role::kRead},
    {"SetReplica", Role::kAdmin},
    {"BackupDatabase", Role::kAdmin},
};

TokenRules::Digest Sha256(absl::string_view text) {
  TokenRules::Digest digest;
  SHA256(reinterpret_cast<const unsigned char*>(text.data()), text.size(), digest.data());
  return digest;
}

bool Printable(absl::string_view text) {
  for (const char c : text) {
    if (c < 0x21 || c > 0x7e) return false;
  }
  return true;
}

absl::StatusOr<Role> ParseRole(absl::string_view text) {
  if (text == "read") return Role::kRead;
  if (text == "write") return Role::kWrite;
  if (text == "admin") return Role::kAdmin;
  return absl::InvalidArgumentError(absl::StrCat("role '", text, "' is not read, write or admin"));
}

bool Matches(const TokenRules::Grant& grant, absl::string_view session) {
  if (grant.patterns.empty()) return true;
  const std::string name(session);
  for (const std::string& pattern : grant.patterns) {
    if (fnmatch(pattern.c_str(), name.c_str(), 0) == 0) return true;
  }
  return false;
}

}  // namespace

absl::string_view RoleName(Role role) {
  switch (role) {
    case Role::kRead:
      return "read";
    case Role::kWrite:
      return "write";
    case Role::kAdmin:
      return "admin";
  }
  return "?";
}

absl::string_view MethodName(Method method) { return kMethods[static_cast<int>(method)].name; }
Role RequiredRole(Method method) { return kMethods[static_cast<int>(method)].role; }

absl::StatusOr<TokenRules> TokenRules::Parse(absl::string_view text, absl::string_view source) {
  TokenRules rules;
  int number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++number;
    const auto error = [&](absl::string_view what) {
      return absl::InvalidArgumentError(absl::StrCat(source, ": line ", number, ": ", what));
    };
    line = absl::StripAsciiWhitespace(line);
    if (line.empty() || line[0] == '#') continue;
    const std::vector<absl::string_view> fields =
        absl::StrSplit(line, absl::ByAnyChar(" \t"), absl::SkipEmpty());
    if (fields.size() > 3) {
      return error(
          absl::StrCat("expected TOKEN [ROLE [PATTERN,...]], got ", fields.size(), " fields"));
    }
    // The messages never quote the token: the error goes to the daemon's log.
    if (!Printable(fields[0])) return error("the token must be printable ASCII");
    if (fields[0].size() < kMinTokenBytes) {
      return error(absl::StrCat("the token has ", fields[0].size(), " characters, at least ",
                                kMinTokenBytes, " are required (e.g. openssl rand -hex 32)"));
    }
    Grant grant{Role::kAdmin, {}};
    if (fields.size() > 1) {
      absl::StatusOr<Role> role = ParseRole(fields[1]);
      if (!role.ok()) return error(role.status().message());
      grant.role = *role;
    }
    if (fields.size() > 2) {
      for (absl::string_view pattern : absl::StrSplit(fields[2], ',')) {
        if (pattern.empty()) return error("a session pattern is empty (PATTERN,PATTERN,...)");
        grant.patterns.emplace_back(pattern);
      }
    }
    const Digest digest = Sha256(fields[0]);
    Entry* entry = nullptr;
    for (Entry& e : rules.entries_) {
      if (e.digest == digest) entry = &e;
    }
    if (entry == nullptr) entry = &rules.entries_.emplace_back(Entry{digest, {}});
    entry->grants.push_back(std::move(grant));
  }
  if (rules.entries_.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": no token (TOKEN ROLE [PATTERN,...])"));
  }
  return rules;
}

absl::StatusOr<TokenRules> TokenRules::Load(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) return absl::NotFoundError(absl::StrCat(path, ": cannot open the token file"));
  std::string text(kMaxFileBytes + 1, '\0');
  file.read(text.data(), static_cast<std::streamsize>(text.size()));
  if (file.bad()) return absl::DataLossError(absl::StrCat(path, ": cannot read the token file"));
  text.resize(static_cast<size_t>(file.gcount()));
  if (text.size() > kMaxFileBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": the token file is over ", kMaxFileBytes, " bytes"));
  }
  return Parse(text, path);
}

const TokenRules::Entry* TokenRules::Find(absl::string_view token) const {
  const Digest digest = Sha256(token);
  const Entry* found = nullptr;
  for (const Entry& entry : entries_) {
    const bool same = CRYPTO_memcmp(entry.digest.data(), digest.data(), digest.size()) == 0;
    found = same ? &entry : found;
  }
  return found;
}

bool Caller::May(Role role, absl::string_view session) const {
  if (entry_ == nullptr) return true;
  for (const TokenRules::Grant& grant : entry_->grants) {
    if (grant.role >= role && Matches(grant, session)) return true;
  }
  return false;
}

bool Caller::MayEverywhere(Role role) const {
  if (entry_ == nullptr) return true;
  for (const TokenRules::Grant& grant : entry_->grants) {
    if (grant.role >= role && grant.patterns.empty()) return true;
  }
  return false;
}

bool Caller::MayAnywhere(Role role) const { return HighestRole() >= role; }

Role Caller::HighestRole() const {
  if (entry_ == nullptr) return Role::kAdmin;
  Role highest = Role::kRead;
  for (const TokenRules::Grant& grant : entry_->grants) highest = std::max(highest, grant.role);
  return highest;
}

absl::StatusOr<std::unique_ptr<Authorizer>> Authorizer::Load(std::string path) {
  absl::StatusOr<TokenRules> rules = TokenRules::Load(path);
  if (!rules.ok()) return rules.status();
  return std::unique_ptr<Authorizer>(
      new Authorizer(std::move(path), std::make_shared<const TokenRules>(*std::move(rules))));
}

absl::StatusOr<size_t> Authorizer::Reload() {
  absl::StatusOr<TokenRules> rules = TokenRules::Load(path_);
  if (!rules.ok()) return rules.status();
  const size_t tokens = rules->tokens();
  auto fresh = std::make_shared<const TokenRules>(*std::move(rules));
  absl::MutexLock lock(&mu_);
  rules_.swap(fresh);
  return tokens;  // the old rules go with `fresh`, or with the last Caller holding them
}

absl::StatusOr<Caller> Authorizer::Authenticate(const absl::string_view* header) const {
  if (header == nullptr) {
    return WithReason(
        absl::UnauthenticatedError("no token: send the metadata 'authorization: Bearer TOKEN'"),
        reason::kMissingToken);
  }
  constexpr absl::string_view kScheme = "bearer ";
  if (header->size() <= kScheme.size() || !absl::StartsWithIgnoreCase(*header, kScheme)) {
    return WithReason(
        absl::UnauthenticatedError("the authorization metadata must be 'Bearer TOKEN'"),
        reason::kMissingToken);
  }
  const absl::string_view token = header->substr(kScheme.size());
  std::shared_ptr<const TokenRules> rules;
  {
    absl::ReaderMutexLock lock(&mu_);
    rules = rules_;
  }
  const TokenRules::Entry* entry = rules->Find(token);
  if (entry == nullptr) {
    return WithReason(absl::UnauthenticatedError("the token is not known to this daemon"),
                      reason::kUnknownToken);
  }
  return Caller(std::move(rules), entry);
}

size_t Authorizer::tokens() const {
  absl::ReaderMutexLock lock(&mu_);
  return rules_->tokens();
}

}  // namespace dynamem::server
