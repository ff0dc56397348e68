// The token file's rules in process: parsing (line-numbered errors that never quote a token),
// roles and session patterns, tokens on several lines, the bearer header, and a reload that
// keeps the old rules when the new file is broken.
#include <filesystem>
#include <fstream>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "proto/convert/status_details.h"
#include "server/service/auth.h"
#include "tests/testing/test_dir.h"

namespace dynamem::server {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

constexpr char kA[] = "aaaaaaaaaaaaaaaaaaaa";
constexpr char kB[] = "bbbbbbbbbbbbbbbbbbbb";

Caller Of(const TokenRules& rules, const std::string& token) {
  const TokenRules::Entry* entry = rules.Find(token);
  EXPECT_NE(entry, nullptr);
  return Caller(std::make_shared<const TokenRules>(rules), entry);
}

TEST(TokenRulesTest, ParsesRolesPatternsCommentsAndTokensOnSeveralLines) {
  const absl::StatusOr<TokenRules> rules = TokenRules::Parse(
      absl::StrCat("# comment\n\n  ", kA, "\n", kB, " read\t lab-*,x?\n", kB, " write lab-1\n"),
      "tokens");
  ASSERT_TRUE(rules.ok()) << rules.status();
  EXPECT_EQ(rules->tokens(), 2u);
  EXPECT_EQ(rules->Find("cccccccccccccccccccc"), nullptr);
  const Caller a = Of(*rules, kA);
  EXPECT_TRUE(a.MayEverywhere(Role::kAdmin));
  const Caller b = Of(*rules, kB);
  EXPECT_FALSE(b.MayEverywhere(Role::kRead));
  EXPECT_TRUE(b.May(Role::kRead, "lab-7"));
  EXPECT_TRUE(b.May(Role::kRead, "xy"));
  EXPECT_FALSE(b.May(Role::kRead, "xyz"));
  EXPECT_FALSE(b.May(Role::kWrite, "lab-7"));
  EXPECT_TRUE(b.May(Role::kWrite, "lab-1"));
  EXPECT_FALSE(b.May(Role::kAdmin, "lab-1"));
  EXPECT_TRUE(b.MayAnywhere(Role::kWrite));
  EXPECT_FALSE(b.MayAnywhere(Role::kAdmin));
  EXPECT_EQ(b.HighestRole(), Role::kWrite);
  EXPECT_TRUE(Caller::Anyone().MayEverywhere(Role::kAdmin));
}

TEST(TokenRulesTest, ErrorsNameTheLineAndNeverTheToken) {
  const std::pair<std::string, std::string> cases[] = {
      {absl::StrCat(kA, "\n", kB, " reader\n"), "tokens: line 2: role 'reader' is not"},
      {absl::StrCat("\n", kA, " read a b\n"), "tokens: line 2: expected TOKEN"},
      {"shorttoken read\n", "tokens: line 1: the token has 10 characters"},
      {absl::StrCat(kA, " read a,,b\n"), "line 1: a session pattern is empty"},
      {"# only a comment\n", "tokens: no token"},
      {absl::StrCat(kA, "\x01", " read\n"), "line 1: the token must be printable"},
  };
  for (const auto& [text, message] : cases) {
    const absl::StatusOr<TokenRules> rules = TokenRules::Parse(text, "tokens");
    ASSERT_FALSE(rules.ok()) << text;
    EXPECT_EQ(rules.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(rules.status().message()), HasSubstr(message));
    EXPECT_THAT(std::string(rules.status().message()), Not(HasSubstr(kA)));
    EXPECT_THAT(std::string(rules.status().message()), Not(HasSubstr("shorttoken")));
  }
}

TEST(TokenRulesTest, MethodsNeedTheirRoles) {
  EXPECT_EQ(RequiredRole(Method::kPredict), Role::kRead);
  EXPECT_EQ(RequiredRole(Method::kListSnapshots), Role::kRead);
  EXPECT_EQ(RequiredRole(Method::kControl), Role::kWrite);
  EXPECT_EQ(RequiredRole(Method::kCreateSnapshot), Role::kWrite);
  EXPECT_EQ(RequiredRole(Method::kExportSession), Role::kAdmin);
  EXPECT_EQ(RequiredRole(Method::kImportSession), Role::kAdmin);
  EXPECT_EQ(MethodName(Method::kImportSession), "ImportSession");
  EXPECT_EQ(RequiredRole(Method::kBackupDatabase), Role::kAdmin);
  EXPECT_EQ(MethodName(Method::kBackupDatabase), "BackupDatabase");
  EXPECT_EQ(MethodName(Method::kCreateSession), "CreateSession");
}

TEST(AuthorizerTest, AuthenticatesBearerTokensAndReloads) {
  const std::string dir = testing::TestDir("auth_rules_test");
  const std::string path = dir + "/tokens";
  std::ofstream(path) << kA << " read\n";
  absl::StatusOr<std::unique_ptr<Authorizer>> authorizer = Authorizer::Load(path);
  ASSERT_TRUE(authorizer.ok()) << authorizer.status();
  const auto authenticate = [&](absl::string_view header) {
    return (*authorizer)->Authenticate(&header);
  };
  EXPECT_EQ(ReasonOf((*authorizer)->Authenticate(nullptr).status()), reason::kMissingToken);
  EXPECT_EQ(ReasonOf(authenticate(kA).status()), reason::kMissingToken);  // no scheme
  EXPECT_EQ(ReasonOf(authenticate("Bearer ").status()), reason::kMissingToken);
  EXPECT_EQ(ReasonOf(authenticate(absl::StrCat("Bearer ", kB)).status()), reason::kUnknownToken);
  absl::StatusOr<Caller> a = authenticate(absl::StrCat("bearer ", kA));
  ASSERT_TRUE(a.ok());
  EXPECT_FALSE(a->MayAnywhere(Role::kWrite));

  std::ofstream(path) << kB << " nobody\n";
  const absl::StatusOr<size_t> broken = (*authorizer)->Reload();
  EXPECT_THAT(std::string(broken.status().message()), HasSubstr("line 1: role 'nobody'"));
  EXPECT_TRUE(authenticate(absl::StrCat("Bearer ", kA)).ok());

  std::ofstream(path) << kB << "\n";
  ASSERT_EQ((*authorizer)->Reload().value_or(0), 1u);
  EXPECT_FALSE(authenticate(absl::StrCat("Bearer ", kA)).ok());
  EXPECT_TRUE(authenticate(absl::StrCat("Bearer ", kB)).ok());
  EXPECT_FALSE(a->MayAnywhere(Role::kWrite));  // a caller keeps the rules it was checked with
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace dynamem::server
