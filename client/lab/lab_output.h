// LabOutput: the output folder of one `dynamem lab` experiment. It creates the folder, writes the
// experiment's CSV tables (printing where each went) and runs the plot script shipped next to the
// `dynamem` binary (dynamem_plot.py, run by Debian's /usr/bin/python3 with matplotlib), which
// prints the PNGs it writes. One object per experiment run; not thread-safe.
#ifndef DYNAMEM_CLIENT_LAB_LAB_OUTPUT_H_
#define DYNAMEM_CLIENT_LAB_LAB_OUTPUT_H_

#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace dynamem {

class LabOutput {
 public:
  // Creates `dir` (and its parents). PERMISSION_DENIED style error naming the folder.
  static absl::StatusOr<LabOutput> Create(const std::string& dir);

  // Writes `name` (e.g. "fig_3_6.csv") in the folder and prints "wrote <path>". `digits` as in
  // CsvWriter::Open (17 for data that is read back).
  absl::Status WriteCsv(const std::string& name, const std::vector<std::string>& header,
                        const std::vector<std::vector<double>>& rows, int digits = 10) const;
  std::string PathOf(const std::string& name) const;

  // Runs `dynamem_plot.py <experiment> <dir>`. When the script or /usr/bin/python3 is missing,
  // prints a warning and returns OK (the CSVs are the results; the PNGs are views of them); a
  // script that fails is INTERNAL.
  absl::Status Plot(const std::string& experiment) const;

  const std::string& dir() const { return dir_; }

 private:
  explicit LabOutput(std::string dir) : dir_(std::move(dir)) {}
  std::string dir_;
};

// Runs `/usr/bin/python3 <script_name> <args...>`, the script taken from the folder of the
// running binary (where CMake copies the plot scripts). When the script or /usr/bin/python3 is
// missing, prints a warning and returns OK (the CSVs are the results; the PNGs are views of
// them); a script that fails is INTERNAL.
absl::Status RunPlotScript(const std::string& script_name, const std::vector<std::string>& args);

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_LAB_LAB_OUTPUT_H_
