// `dynamem lab llr-1d`: thesis Section 3-4-1 on the test function of Eq. (3-3).
#include <algorithm>
#include <cmath>
#include <iostream>
#include <memory>
#include <random>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/cli/flag_parser.h"
#include "client/lab/lab_commands.h"
#include "client/lab/lab_output.h"
#include "core/memory/memory.h"
#include "core/model/llr_model.h"
#include "core/sim/test_functions.h"

namespace dynamem {
namespace {

constexpr char kDescription[] =
    "Local linear regression of y = x - sin^3(2 pi x^3) cos(2 pi x^3) exp(x^4) from N = 100\n"
    "uniform random samples with noise variance 0.01, estimated at x = 0, 0.01, ..., 1:\n"
    "  fig_3_6.csv   K = 4 estimate, prediction interval and error |y_hat - y|\n"
    "  fig_3_7.csv   four samples replaced by faulty values at x = 0.2, 0.4, 0.6, 0.8 (the sample\n"
    "                nearest each moved there, y = f(x) +/- 1.5), without and with PRESS outlier\n"
    "                rejection; fig_3_7_data.csv flags the planted outliers and those rejected\n"
    "                in at least half of the query neighbourhoods they belong to\n"
    "  fig_3_9.csv   RMS error against K, on the query grid against the true function and\n"
    "                leave-one-out on the samples\n"
    "  fig_3_10.csv  globally fixed K = 4 against the locally optimal K (smallest interval,\n"
    "                K in [3, 20]) per query, which is also Fig. 3-9(b)";

constexpr int kSamples = 100;
constexpr double kNoiseSd = 0.1;  // variance 0.01
constexpr int kGlobalK = 4;
constexpr int kGridPoints = 101;

struct Dataset {
  std::vector<double> x, y;
};

absl::StatusOr<std::unique_ptr<Memory>> MakeMemory(const Dataset& data) {
  MemoryOptions options;
  options.input_dim = 1;
  options.output_dim = 1;
  absl::StatusOr<std::unique_ptr<Memory>> memory = Memory::Create(options);
  if (!memory.ok()) return memory.status();
  for (size_t i = 0; i < data.x.size(); ++i) {
    if (absl::StatusOr<SampleId> id = (*memory)->Add({data.x[i]}, {data.y[i]}); !id.ok()) {
      return id.status();
    }
  }
  return memory;
}

double GridX(int i) { return i / static_cast<double>(kGridPoints - 1); }

absl::StatusOr<std::vector<Prediction>> PredictGrid(const Memory& memory,
                                                    const LlrOptions& options) {
  absl::StatusOr<LlrModel> model = LlrModel::Create(memory, options);
  if (!model.ok()) return model.status();
  std::vector<Prediction> out(kGridPoints);
  for (int i = 0; i < kGridPoints; ++i) {
    if (absl::Status s = model->Predict({GridX(i)}, &out[i]); !s.ok()) return s;
  }
  return out;
}

double Mean(const std::vector<Prediction>& p, double (*value)(const Prediction&), double lo,
            double hi) {
  double sum = 0.0;
  int n = 0;
  for (int i = 0; i < kGridPoints; ++i) {
    if (GridX(i) < lo || GridX(i) > hi || p[i].verdict == Verdict::kNoAnswer) continue;
    sum += value(p[i]);
    ++n;
  }
  return n == 0 ? std::nan("") : sum / n;
}

double IntervalOf(const Prediction& p) { return p.interval[0]; }

// RMS of y_hat - f(x) over the grid points in [lo, hi] that have an answer.
double RmsError(const std::vector<Prediction>& p, double lo = 0.0, double hi = 1.0) {
  double sum = 0.0;
  int n = 0;
  for (int i = 0; i < kGridPoints; ++i) {
    if (GridX(i) < lo || GridX(i) > hi || p[i].verdict == Verdict::kNoAnswer) continue;
    const double e = p[i].mean[0] - ThesisTestFunction(GridX(i));
    sum += e * e;
    ++n;
  }
  return std::sqrt(sum / n);
}

double Cell(const Prediction& p, bool interval) {
  if (p.verdict == Verdict::kNoAnswer) return std::nan("");
  return interval ? p.interval[0] : p.mean[0];
}

absl::Status Figure36(const LabOutput& out, const Memory& memory, const Dataset& data) {
  std::vector<std::vector<double>> rows;
  for (size_t i = 0; i < data.x.size(); ++i) {
    rows.push_back({data.x[i], data.y[i], ThesisTestFunction(data.x[i])});
  }
  if (absl::Status s = out.WriteCsv("fig_3_6_data.csv", {"x", "y", "f"}, rows); !s.ok()) return s;
  LlrOptions options;
  options.k = kGlobalK;
  absl::StatusOr<std::vector<Prediction>> p = PredictGrid(memory, options);
  if (!p.ok()) return p.status();
  rows.clear();
  int covered = 0, answered = 0;
  double sum_err = 0, sum_pi = 0, sum_err_pi = 0, sum_err2 = 0, sum_pi2 = 0;
  for (int i = 0; i < kGridPoints; ++i) {
    const double f = ThesisTestFunction(GridX(i));
    const double err = std::fabs(Cell((*p)[i], false) - f);
    rows.push_back({GridX(i), f, Cell((*p)[i], false), Cell((*p)[i], true), err});
    if ((*p)[i].verdict == Verdict::kNoAnswer) continue;
    const double pi = (*p)[i].interval[0];
    ++answered;
    covered += err <= pi;
    sum_err += err, sum_pi += pi, sum_err_pi += err * pi, sum_err2 += err * err, sum_pi2 += pi * pi;
  }
  const double n = answered;
  const double corr = (sum_err_pi / n - sum_err / n * sum_pi / n) /
                      std::sqrt((sum_err2 / n - sum_err * sum_err / (n * n)) *
                                (sum_pi2 / n - sum_pi * sum_pi / (n * n)));
  if (absl::Status s = out.WriteCsv("fig_3_6.csv", {"x", "f", "y_hat", "pi", "abs_error"}, rows);
      !s.ok()) {
    return s;
  }
  std::cout << absl::StrFormat(
      "fig 3-6: K = 4, RMS error %.4f; mean interval %.3f on x < 0.5, %.3f on x > 0.8; |error| <= "
      "interval at %d of %d queries; corr(|error|, interval) = %.2f\n",
      RmsError(*p), Mean(*p, IntervalOf, 0.0, 0.5), Mean(*p, IntervalOf, 0.8, 1.0), covered,
      answered, corr);
  return absl::OkStatus();
}

// Fig. 3-7's four planted outliers: the sample nearest each location is moved there and given a
// spike of +/- 1.5 (15 noise standard deviations: faulty data, a measurement error rather than
// noise; the thesis does not give its values), alternating in sign so that the spikes do not
// tilt the fit one way. Returns which samples were planted.
std::vector<bool> PlantOutliers(Dataset& data) {
  constexpr double kSpike = 1.5;
  const double locations[] = {0.2, 0.4, 0.6, 0.8};
  std::vector<bool> faulty(data.x.size(), false);
  for (int f = 0; f < 4; ++f) {
    size_t nearest = 0;
    for (size_t i = 0; i < data.x.size(); ++i) {
      if (!faulty[i] &&
          std::fabs(data.x[i] - locations[f]) < std::fabs(data.x[nearest] - locations[f])) {
        nearest = i;
      }
    }
    faulty[nearest] = true;
    data.x[nearest] = locations[f];
    data.y[nearest] = ThesisTestFunction(locations[f]) + (f % 2 == 0 ? kSpike : -kSpike);
  }
  return faulty;
}

absl::Status Figure37(const LabOutput& out, const Dataset& clean) {
  Dataset data = clean;
  const std::vector<bool> faulty = PlantOutliers(data);
  absl::StatusOr<std::unique_ptr<Memory>> memory = MakeMemory(data);
  if (!memory.ok()) return memory.status();
  LlrOptions options;
  options.k = kGlobalK;
  absl::StatusOr<std::vector<Prediction>> plain = PredictGrid(**memory, options);
  if (!plain.ok()) return plain.status();
  options.reject_outliers = true;
  absl::StatusOr<std::vector<Prediction>> press = PredictGrid(**memory, options);
  if (!press.ok()) return press.status();
  // The thesis' 1.96 compared literally (OutlierRule::kRaw), for comparison.
  options.outlier_rule = OutlierRule::kRaw;
  absl::StatusOr<std::vector<Prediction>> raw = PredictGrid(**memory, options);
  if (!raw.ok()) return raw.status();
  std::vector<int> raw_flagged(data.x.size(), 0);
  for (const Prediction& p : *raw) {
    for (SampleId id : p.outliers) ++raw_flagged[id];
  }

  // A sample is reported as an outlier when PRESS rejects it in at least half of the query
  // neighbourhoods it belongs to: with K = 4 the deleted-residual test has one degree of freedom
  // and also rejects ordinary samples now and then.
  std::vector<int> member(data.x.size(), 0), flagged(data.x.size(), 0);
  std::vector<std::vector<double>> rows;
  for (int i = 0; i < kGridPoints; ++i) {
    const Prediction& p = (*press)[i];
    for (SampleId id : p.neighbors) ++member[id];  // ids are insertion order: sample i is id i
    for (SampleId id : p.outliers) ++flagged[id];
    rows.push_back({GridX(i), ThesisTestFunction(GridX(i)), Cell((*plain)[i], false),
                    Cell((*plain)[i], true), Cell(p, false), Cell(p, true),
                    static_cast<double>(p.outliers.size())});
  }
  if (absl::Status s = out.WriteCsv(
          "fig_3_7.csv", {"x", "f", "y_hat", "pi", "y_hat_press", "pi_press", "outliers"}, rows);
      !s.ok()) {
    return s;
  }
  rows.clear();
  std::vector<std::pair<double, bool>> detected;  // x, planted
  int ever_flagged = 0, planted_found = 0, raw_ever_flagged = 0, raw_planted_found = 0;
  for (size_t i = 0; i < data.x.size(); ++i) {
    const bool found = flagged[i] > 0 && 2 * flagged[i] >= member[i];
    rows.push_back({data.x[i], data.y[i], faulty[i] ? 1.0 : 0.0, static_cast<double>(member[i]),
                    static_cast<double>(flagged[i]), found ? 1.0 : 0.0});
    ever_flagged += flagged[i] > 0;
    planted_found += found && faulty[i];
    raw_ever_flagged += raw_flagged[i] > 0;
    raw_planted_found += faulty[i] && 2 * raw_flagged[i] >= member[i] && raw_flagged[i] > 0;
    if (found) detected.emplace_back(data.x[i], faulty[i]);
  }
  std::sort(detected.begin(), detected.end());
  std::string list;
  for (const auto& [x, planted] : detected) {
    absl::StrAppend(&list, list.empty() ? "" : ", ", absl::StrFormat("%.3f", x),
                    planted ? " (planted)" : "");
  }
  if (absl::Status s = out.WriteCsv(
          "fig_3_7_data.csv", {"x", "y", "planted", "neighborhoods", "flagged", "detected"}, rows);
      !s.ok()) {
    return s;
  }
  std::cout << absl::StrFormat(
      "fig 3-7: %d of 4 planted outliers detected; outliers (rejected in >= half of their "
      "neighbourhoods) at x = %s; %d samples rejected at least once\n"
      "fig 3-7: RMS error %.4f without and %.4f with outlier rejection; mean interval %.3f "
      "without, %.3f with\n"
      "fig 3-7: with the threshold 1.96 compared literally (OutlierRule::kRaw): %d of 4 planted "
      "outliers detected, %d samples rejected at least once, RMS error %.4f\n",
      planted_found, list.empty() ? "(none)" : list, ever_flagged, RmsError(*plain),
      RmsError(*press), Mean(*plain, IntervalOf, 0, 1), Mean(*press, IntervalOf, 0, 1),
      raw_planted_found, raw_ever_flagged, RmsError(*raw));
  return absl::OkStatus();
}

absl::Status Figure39And310(const LabOutput& out, const Memory& memory) {
  constexpr int kMinK = 3, kMaxK = 25;
  std::vector<LabeledSample> grid;
  for (int i = 0; i < kGridPoints; ++i) {
    grid.push_back({{GridX(i)}, {ThesisTestFunction(GridX(i))}});
  }
  LlrOptions options;
  absl::StatusOr<GlobalKResult> on_grid = SelectGlobalK(memory, options, kMinK, kMaxK, grid);
  if (!on_grid.ok()) return on_grid.status();
  absl::StatusOr<GlobalKResult> loo = SelectGlobalK(memory, options, kMinK, kMaxK);
  if (!loo.ok()) return loo.status();
  std::vector<std::vector<double>> rows;
  for (size_t i = 0; i < on_grid->ks.size(); ++i) {
    rows.push_back({static_cast<double>(on_grid->ks[i]), on_grid->rms[i], loo->rms[i]});
  }
  if (absl::Status s = out.WriteCsv("fig_3_9.csv", {"k", "rms_grid", "rms_loo"}, rows); !s.ok()) {
    return s;
  }

  options.k = kGlobalK;
  absl::StatusOr<std::vector<Prediction>> global = PredictGrid(memory, options);
  if (!global.ok()) return global.status();
  options.k_selection = KSelection::kLocal;
  options.k_min = 3;
  options.k_max = 20;
  absl::StatusOr<std::vector<Prediction>> local = PredictGrid(memory, options);
  if (!local.ok()) return local.status();
  rows.clear();
  for (int i = 0; i < kGridPoints; ++i) {
    rows.push_back({GridX(i), ThesisTestFunction(GridX(i)), Cell((*global)[i], false),
                    Cell((*global)[i], true), Cell((*local)[i], false), Cell((*local)[i], true),
                    static_cast<double>((*local)[i].k)});
  }
  if (absl::Status s = out.WriteCsv(
          "fig_3_10.csv",
          {"x", "f", "y_hat_global", "pi_global", "y_hat_local", "pi_local", "k_local"}, rows);
      !s.ok()) {
    return s;
  }
  const auto k_of = [](const Prediction& p) { return static_cast<double>(p.k); };
  std::cout << absl::StrFormat(
      "fig 3-9: globally optimal K = %d on the grid against f (RMS %.4f), K = %d by "
      "leave-one-out on the samples\n"
      "fig 3-9: locally optimal K averages %.1f on x < 0.5 and %.1f on x > 0.8\n"
      "fig 3-10: RMS error global K = 4: %.4f (x < 0.5: %.4f, x > 0.8: %.4f); local K: %.4f "
      "(x < 0.5: %.4f, x > 0.8: %.4f); mean interval %.3f global, %.3f local\n",
      on_grid->best_k, on_grid->rms[on_grid->best_k - kMinK], loo->best_k,
      Mean(*local, +k_of, 0.0, 0.5), Mean(*local, +k_of, 0.8, 1.0), RmsError(*global),
      RmsError(*global, 0.0, 0.5), RmsError(*global, 0.8, 1.0), RmsError(*local),
      RmsError(*local, 0.0, 0.5), RmsError(*local, 0.8, 1.0), Mean(*global, IntervalOf, 0, 1),
      Mean(*local, IntervalOf, 0, 1));
  return absl::OkStatus();
}

}  // namespace

absl::Status RunLabLlr1d(const std::string& path, absl::Span<const std::string> args) {
  uint64_t seed = 1;
  std::string out_dir = "lab-out/llr-1d";
  bool no_plots = false;
  FlagParser parser(path, "[--seed S] [--out DIR]", kDescription);
  parser.AddUint64("seed", &seed, "seed of the sample positions and the noise");
  parser.AddString("out", &out_dir, "folder for the CSV and PNG files");
  parser.AddBool("no-plots", &no_plots, "write the CSV files only");
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();
  absl::StatusOr<LabOutput> out = LabOutput::Create(out_dir);
  if (!out.ok()) return out.status();

  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, kNoiseSd);
  Dataset data;
  for (int i = 0; i < kSamples; ++i) {
    data.x.push_back(uniform(rng));
    data.y.push_back(ThesisTestFunction(data.x.back()) + noise(rng));
  }
  absl::StatusOr<std::unique_ptr<Memory>> memory = MakeMemory(data);
  if (!memory.ok()) return memory.status();
  if (absl::Status s = Figure36(*out, **memory, data); !s.ok()) return s;
  if (absl::Status s = Figure37(*out, data); !s.ok()) return s;
  if (absl::Status s = Figure39And310(*out, **memory); !s.ok()) return s;
  return no_plots ? absl::OkStatus() : out->Plot("llr-1d");
}

}  // namespace dynamem
