// The memory-size study of thesis Section 3-4-2 (Figs. 3-12, 3-13), shared by `dynamem lab
// two-link` and `dynamem lab model-study`: transitions are streamed in order, each predicted from
// the memory of the rows before it, then added, so the error is measured as a learning robot
// would see it. The three estimators of the comparison (nearest neighbour, K-NN average, LLR)
// answer every row. Free functions over plain values; thread-compatible.
#ifndef DYNAMEM_CLIENT_LAB_MEMORY_STUDY_H_
#define DYNAMEM_CLIENT_LAB_MEMORY_STUDY_H_

#include <array>
#include <cstddef>
#include <limits>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/lab/lab_output.h"
#include "core/memory/memory.h"
#include "core/model/llr_model.h"

namespace dynamem {

// The estimators compared, in this order in every array below.
inline constexpr int kMethods = 3;
inline constexpr std::array<Estimator, kMethods> kMethodEstimators = {
    Estimator::kNearest, Estimator::kMean, Estimator::kLinear};
inline constexpr std::array<const char*, kMethods> kMethodNames = {"nearest", "mean", "llr"};

struct MemoryStudyOptions {
  // Dimensions and distance measure of the memory. Required.
  MemoryOptions memory;
  // K, confidence and periodic outputs; `estimator` is set per method (nearest uses K = 1).
  LlrOptions llr;
  // Per output: period when the output is an angle (errors go the shorter way round), else 0.
  // Empty means no periodic output.
  std::vector<double> output_periods;
  // Rows [0, memory_rows) are predicted and then added; later rows are predicted from the frozen
  // memory of the first memory_rows (a validation trajectory, Fig. 3-14). Default: all rows grow.
  size_t memory_rows = std::numeric_limits<size_t>::max();
};

struct RowPrediction {
  size_t memory_size = 0;                          // samples the row was predicted from
  std::array<bool, kMethods> answered = {};        // false: kNoAnswer (memory too small)
  std::array<std::vector<double>, kMethods> mean;  // per method, output_dim values
  std::vector<double> interval;                    // LLR half-widths I_j
};

// Streams `inputs` -> `outputs` (equal numbers of rows, each of the memory's dimensions).
absl::StatusOr<std::vector<RowPrediction>> RunMemoryStudy(
    const std::vector<std::vector<double>>& inputs, const std::vector<std::vector<double>>& outputs,
    const MemoryStudyOptions& options);

// RMS error (thesis: sqrt(mean_t |y_hat(t) - y(t)|^2), the norm over outputs) per window of
// `window` consecutive rows in [begin, end), over the rows every method answered.
struct RmsWindow {
  size_t begin = 0, end = 0;  // rows
  double memory_size = 0;     // mean memory size over the window's rows
  int rows = 0;               // rows answered by every method
  std::array<double, kMethods> rms = {};
  double rms_interval = 0;  // RMS of the LLR interval vector, the same way
};
std::vector<RmsWindow> RmsByWindow(const std::vector<RowPrediction>& rows,
                                   const std::vector<std::vector<double>>& targets,
                                   const std::vector<double>& output_periods, size_t begin,
                                   size_t end, size_t window);

// Prints a few lines for the console: RMS per method at selected memory sizes, in how many
// windows LLR has the lowest error, from which memory size LLR's error has settled (the mean of
// five consecutive windows within 10% of the mean of the last five), and the RMS over
// `validation` (the frozen-memory rows; may be empty).
void PrintMemoryStudySummary(const std::vector<RmsWindow>& windows,
                             const std::vector<RmsWindow>& validation, std::ostream& out);

// |a - b|, the shorter way round when `period` > 0.
double OutputError(double predicted, double target, double period);

// Writes <prefix>stream.csv (per row: memory size, then per output the target, the three
// predictions and the LLR interval) for rows [begin, end), and <prefix>rms_vs_memory.csv (the
// windows above, against `targets` and, when `clean_targets` is not empty, also against them).
absl::Status WriteMemoryStudy(const LabOutput& out, const std::string& prefix,
                              const std::vector<std::string>& output_names,
                              const std::vector<RowPrediction>& rows,
                              const std::vector<std::vector<double>>& targets,
                              const std::vector<std::vector<double>>& clean_targets,
                              const std::vector<double>& output_periods, size_t begin, size_t end,
                              size_t window);

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_LAB_MEMORY_STUDY_H_
