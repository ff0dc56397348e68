#include "server/store/log_marks.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "xxhash.h"

namespace dynamem::server {
namespace {

constexpr char kFirstLine[] = "dynamem-marks 2";
constexpr char kVersion1Line[] = "dynamem-marks 1";

std::string MarksPath(const std::string& db_path) { return absl::StrCat(db_path, ".marks"); }

std::string Digest(absl::string_view body) {
  return absl::StrCat(absl::Hex(XXH3_64bits(body.data(), body.size()), absl::kZeroPad16));
}

absl::Status Damaged(const std::string& path, absl::string_view what) {
  return absl::DataLossError(absl::StrCat(path, " is damaged (", what, ")"));
}

}  // namespace

LogMarks LogMarks::Empty(const std::string& db_path) { return LogMarks(MarksPath(db_path)); }

absl::StatusOr<LogMarks> LogMarks::Load(const std::string& db_path) {
  LogMarks marks(MarksPath(db_path));
  std::ifstream in(marks.path_, std::ios::binary);
  if (!in) {
    if (errno == ENOENT) return marks;
    return absl::UnavailableError(
        absl::StrCat("cannot read ", marks.path_, ": ", std::strerror(errno)));
  }
  std::stringstream content;
  content << in.rdbuf();
  const std::string text = content.str();
  const size_t last = text.rfind("xxh3 ");
  if (last == std::string::npos || (last > 0 && text[last - 1] != '\n')) {
    return Damaged(marks.path_, "no checksum line");
  }
  const absl::string_view body = absl::string_view(text).substr(0, last);
  if (absl::string_view(text).substr(last + 5) != absl::StrCat(Digest(body), "\n")) {
    return Damaged(marks.path_, "its checksum does not match");
  }
  std::vector<absl::string_view> lines = absl::StrSplit(body, '\n', absl::SkipEmpty());
  if (lines.empty() || (lines[0] != kFirstLine && lines[0] != kVersion1Line)) {
    return Damaged(marks.path_, "unknown first line");
  }
  if (lines.size() < 2 || !absl::ConsumePrefix(&lines[1], "generation ") ||
      !absl::SimpleAtoi(lines[1], &marks.generation_) || marks.generation_ < 0) {
    return Damaged(marks.path_, "line 2");
  }
  for (size_t i = 2; i < lines.size(); ++i) {
    std::vector<absl::string_view> fields = absl::StrSplit(lines[i], ' ');
    int64_t session = 0, size = 0;
    if (fields.size() == 3 && fields[0] == "checkpoint") {
      if (!absl::SimpleAtoi(fields[1], &session) || !absl::SimpleAtoi(fields[2], &size)) {
        return Damaged(marks.path_, absl::StrCat("line ", i + 1));
      }
      marks.checkpoints_[session] = size;
      continue;
    }
    if (fields.size() != 2 || !absl::SimpleAtoi(fields[0], &session) ||
        !absl::SimpleAtoi(fields[1], &size) || size < 0) {
      return Damaged(marks.path_, absl::StrCat("line ", i + 1));
    }
    marks.sizes_[session] = size;
  }
  return marks;
}

std::optional<int64_t> LogMarks::GetCheckpoint(int64_t session) const {
  const auto it = checkpoints_.find(session);
  if (it == checkpoints_.end()) return std::nullopt;
  return it->second;
}

std::optional<int64_t> LogMarks::Get(int64_t session) const {
  const auto it = sizes_.find(session);
  if (it == sizes_.end()) return std::nullopt;
  return it->second;
}

absl::Status LogMarks::Save() const {
  std::string text = absl::StrCat(kFirstLine, "\ngeneration ", generation_, "\n");
  for (const auto& [session, size] : sizes_) absl::StrAppend(&text, session, " ", size, "\n");
  for (const auto& [session, checksum] : checkpoints_) {
    absl::StrAppend(&text, "checkpoint ", session, " ", checksum, "\n");
  }
  absl::StrAppend(&text, "xxh3 ", Digest(text), "\n");
  const std::string tmp = absl::StrCat(path_, ".tmp");
  const auto fail = [&](absl::string_view what) {
    return absl::UnavailableError(absl::StrCat(what, " ", tmp, ": ", std::strerror(errno)));
  };
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0) return fail("cannot create");
  size_t written = 0;
  while (written < text.size()) {
    const ssize_t n = ::write(fd, text.data() + written, text.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      const absl::Status status = fail("cannot write");
      ::close(fd);
      return status;
    }
    written += static_cast<size_t>(n);
  }
  if (::close(fd) != 0) return fail("cannot close");
  if (std::rename(tmp.c_str(), path_.c_str()) != 0) return fail("cannot rename");
  return absl::OkStatus();
}

}  // namespace dynamem::server
