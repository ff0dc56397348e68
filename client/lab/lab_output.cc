#include "client/lab/lab_output.h"

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "client/cli/csv.h"

extern char** environ;

namespace dynamem {
namespace {

constexpr char kPython[] = "/usr/bin/python3";
constexpr char kPlotScript[] = "dynamem_plot.py";

// The folder of the running binary, where CMake copies the plot script.
std::string BinaryDir() {
  std::error_code error;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", error);
  return error ? std::string(".") : self.parent_path().string();
}

}  // namespace

absl::StatusOr<LabOutput> LabOutput::Create(const std::string& dir) {
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  if (error) {
    return absl::PermissionDeniedError(
        absl::StrCat("--out: cannot create folder ", dir, ": ", error.message()));
  }
  return LabOutput(dir);
}

std::string LabOutput::PathOf(const std::string& name) const {
  return (std::filesystem::path(dir_) / name).string();
}

absl::Status LabOutput::WriteCsv(const std::string& name, const std::vector<std::string>& header,
                                 const std::vector<std::vector<double>>& rows, int digits) const {
  absl::StatusOr<CsvWriter> writer = CsvWriter::Open(PathOf(name), header, digits);
  if (!writer.ok()) return writer.status();
  for (const std::vector<double>& row : rows) writer->Row(row);
  if (absl::Status s = writer->Close(); !s.ok()) return s;
  std::cout << "wrote " << writer->path() << "\n";
  return absl::OkStatus();
}

absl::Status RunPlotScript(const std::string& script_name, const std::vector<std::string>& args) {
  const std::string script = (std::filesystem::path(BinaryDir()) / script_name).string();
  if (access(kPython, X_OK) != 0 || access(script.c_str(), R_OK) != 0) {
    std::cerr << "warning: plots skipped: needs " << kPython << " (with python3-matplotlib) and "
              << script << "\n";
    return absl::OkStatus();
  }
  std::cout.flush();
  std::fflush(stdout);
  std::vector<std::string> argv_storage = {kPython, script};
  argv_storage.insert(argv_storage.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& arg : argv_storage) argv.push_back(arg.data());
  argv.push_back(nullptr);
  pid_t pid;
  if (const int error = posix_spawn(&pid, kPython, nullptr, nullptr, argv.data(), environ);
      error != 0) {
    return absl::InternalError(absl::StrCat("cannot run ", kPython, ": ", std::strerror(error)));
  }
  int wait_status = 0;
  if (waitpid(pid, &wait_status, 0) != pid || !WIFEXITED(wait_status) ||
      WEXITSTATUS(wait_status) != 0) {
    return absl::InternalError(
        absl::StrCat("plot script ", script, " failed for ", absl::StrJoin(args, " ")));
  }
  return absl::OkStatus();
}

absl::Status LabOutput::Plot(const std::string& experiment) const {
  return RunPlotScript(kPlotScript, {experiment, dir_});
}

}  // namespace dynamem
