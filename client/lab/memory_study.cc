#include "client/lab/memory_study.h"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <memory>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/memory/metric.h"

namespace dynamem {

double OutputError(double predicted, double target, double period) {
  return AxisDistance(predicted, target, period);
}

absl::StatusOr<std::vector<RowPrediction>> RunMemoryStudy(
    const std::vector<std::vector<double>>& inputs, const std::vector<std::vector<double>>& outputs,
    const MemoryStudyOptions& options) {
  absl::StatusOr<std::unique_ptr<Memory>> memory = Memory::Create(options.memory);
  if (!memory.ok()) return memory.status();
  std::vector<LlrModel> models;
  for (int m = 0; m < kMethods; ++m) {
    LlrOptions llr = options.llr;
    llr.estimator = kMethodEstimators[m];
    absl::StatusOr<LlrModel> model = LlrModel::Create(**memory, llr);
    if (!model.ok()) return model.status();
    models.push_back(*std::move(model));
  }
  std::vector<RowPrediction> rows(inputs.size());
  Prediction prediction;
  for (size_t t = 0; t < inputs.size(); ++t) {
    RowPrediction& row = rows[t];
    row.memory_size = (*memory)->size();
    for (int m = 0; m < kMethods; ++m) {
      if (absl::Status s = models[m].Predict(inputs[t], &prediction); !s.ok()) {
        return absl::InvalidArgumentError(absl::StrCat("row ", t, ": ", s.message()));
      }
      row.answered[m] = prediction.verdict != Verdict::kNoAnswer;
      if (!row.answered[m]) continue;
      row.mean[m] = prediction.mean;
      if (kMethodEstimators[m] == Estimator::kLinear) row.interval = prediction.interval;
    }
    if (t < options.memory_rows) {
      if (absl::StatusOr<SampleId> id = (*memory)->Add(inputs[t], outputs[t]); !id.ok()) {
        return absl::InvalidArgumentError(absl::StrCat("row ", t, ": ", id.status().message()));
      }
    }
  }
  return rows;
}

std::vector<RmsWindow> RmsByWindow(const std::vector<RowPrediction>& rows,
                                   const std::vector<std::vector<double>>& targets,
                                   const std::vector<double>& output_periods, size_t begin,
                                   size_t end, size_t window) {
  std::vector<RmsWindow> windows;
  for (size_t w = begin; w + window <= end; w += window) {
    RmsWindow out;
    out.begin = w;
    out.end = w + window;
    std::array<double, kMethods> sum_sq = {};
    double sum_sq_interval = 0.0, sum_memory = 0.0;
    for (size_t t = w; t < w + window; ++t) {
      const RowPrediction& row = rows[t];
      if (!std::all_of(row.answered.begin(), row.answered.end(), [](bool a) { return a; })) {
        continue;
      }
      ++out.rows;
      sum_memory += static_cast<double>(row.memory_size);
      for (size_t j = 0; j < targets[t].size(); ++j) {
        const double period = output_periods.empty() ? 0.0 : output_periods[j];
        for (int m = 0; m < kMethods; ++m) {
          const double e = OutputError(row.mean[m][j], targets[t][j], period);
          sum_sq[m] += e * e;
        }
        sum_sq_interval += row.interval[j] * row.interval[j];
      }
    }
    if (out.rows == 0) continue;
    out.memory_size = sum_memory / out.rows;
    for (int m = 0; m < kMethods; ++m) out.rms[m] = std::sqrt(sum_sq[m] / out.rows);
    out.rms_interval = std::sqrt(sum_sq_interval / out.rows);
    windows.push_back(out);
  }
  return windows;
}

void PrintMemoryStudySummary(const std::vector<RmsWindow>& windows,
                             const std::vector<RmsWindow>& validation, std::ostream& out) {
  if (windows.empty()) {
    out << "memory study: no window with an answer from every method\n";
    return;
  }
  const auto line = [&out](const char* label, const RmsWindow& w) {
    out << absl::StrFormat("  %-22s nearest %.4f  mean %.4f  llr %.4f  (llr interval %.4f)\n",
                           label, w.rms[0], w.rms[1], w.rms[2], w.rms_interval);
  };
  out << "RMS error per window of rows, by memory size:\n";
  size_t next_mark = 0;
  const size_t marks[] = {200, 500, 1000, 2000, 4000};
  int llr_best = 0;
  for (size_t w = 0; w < windows.size(); ++w) {
    const RmsWindow& win = windows[w];
    llr_best += win.rms[2] < std::min(win.rms[0], win.rms[1]);
    const bool mark = next_mark < std::size(marks) && win.end > marks[next_mark];
    if (w == 0 || mark || w + 1 == windows.size()) {
      line(absl::StrFormat("N = %.0f", win.memory_size).c_str(), win);
      while (next_mark < std::size(marks) && win.end > marks[next_mark]) ++next_mark;
    }
  }
  out << absl::StrFormat("LLR has the lowest RMS error in %d of %d windows\n", llr_best,
                         windows.size());
  constexpr size_t kRun = 5;
  if (windows.size() >= 2 * kRun) {
    const auto mean_llr = [&windows](size_t from) {
      double sum = 0.0;
      for (size_t w = from; w < from + kRun; ++w) sum += windows[w].rms[2];
      return sum / kRun;
    };
    const double final_level = mean_llr(windows.size() - kRun);
    size_t settled = 0;
    while (mean_llr(settled) > 1.1 * final_level) ++settled;
    out << absl::StrFormat(
        "LLR error settles (5-window mean within 10%% of the final %.4f) from N = %.0f\n",
        final_level, windows[settled].memory_size);
  }
  for (const RmsWindow& win : validation) line("validation, full memory", win);
}

absl::Status WriteMemoryStudy(const LabOutput& out, const std::string& prefix,
                              const std::vector<std::string>& output_names,
                              const std::vector<RowPrediction>& rows,
                              const std::vector<std::vector<double>>& targets,
                              const std::vector<std::vector<double>>& clean_targets,
                              const std::vector<double>& output_periods, size_t begin, size_t end,
                              size_t window) {
  std::vector<std::string> header = {"row", "memory_size"};
  for (const std::string& name : output_names) {
    header.push_back(name);
    for (const char* method : kMethodNames) header.push_back(absl::StrCat(method, "_", name));
    header.push_back(absl::StrCat("pi_", name));
  }
  const double nan = std::nan("");
  std::vector<std::vector<double>> stream;
  for (size_t t = begin; t < end; ++t) {
    const RowPrediction& row = rows[t];
    std::vector<double> cells = {static_cast<double>(t), static_cast<double>(row.memory_size)};
    for (size_t j = 0; j < output_names.size(); ++j) {
      cells.push_back(targets[t][j]);
      for (int m = 0; m < kMethods; ++m) cells.push_back(row.answered[m] ? row.mean[m][j] : nan);
      cells.push_back(row.answered[kMethods - 1] ? row.interval[j] : nan);
    }
    stream.push_back(std::move(cells));
  }
  if (absl::Status s = out.WriteCsv(prefix + "stream.csv", header, stream); !s.ok()) return s;

  header = {"row_begin", "row_end", "memory_size", "rows"};
  for (const char* method : kMethodNames) header.push_back(absl::StrCat("rms_", method));
  header.push_back("rms_pi_llr");
  const std::vector<RmsWindow> measured =
      RmsByWindow(rows, targets, output_periods, begin, end, window);
  std::vector<RmsWindow> clean;
  if (!clean_targets.empty()) {
    clean = RmsByWindow(rows, clean_targets, output_periods, begin, end, window);
    for (const char* method : kMethodNames) header.push_back(absl::StrCat("rms_true_", method));
  }
  std::vector<std::vector<double>> table;
  for (size_t w = 0; w < measured.size(); ++w) {
    const RmsWindow& win = measured[w];
    std::vector<double> cells = {static_cast<double>(win.begin), static_cast<double>(win.end),
                                 win.memory_size, static_cast<double>(win.rows)};
    cells.insert(cells.end(), win.rms.begin(), win.rms.end());
    cells.push_back(win.rms_interval);
    if (!clean.empty()) cells.insert(cells.end(), clean[w].rms.begin(), clean[w].rms.end());
    table.push_back(std::move(cells));
  }
  return out.WriteCsv(prefix + "rms_vs_memory.csv", header, table);
}

}  // namespace dynamem
