#include "core/model/llr_model.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "core/model/linear_fit.h"
#include "core/util/validate.h"

namespace dynamem {
namespace {

constexpr int kMaxK = 4096;
constexpr double kInf = std::numeric_limits<double>::infinity();
// An output whose residual sum of squares is below (this x its magnitude)^2 is fitted exactly up
// to rounding; its residuals are noise of rounding and must not be judged as outliers.
constexpr double kExactFitTolerance = 1e-10;
// A neighbour with 1 - h_i below this determines its own fitted value: its residual is zero
// whatever its output, so PRESS cannot judge it.
constexpr double kFullLeverage = 1e-12;

// x wrapped into [-period/2, period/2).
double Wrap(double x, double period) { return x - period * std::floor(x / period + 0.5); }

absl::Status CheckRange(const char* field, int value, int lo, int hi) {
  if (value < lo || value > hi) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": must be in [", lo, ", ", hi, "], got ", value));
  }
  return absl::OkStatus();
}

// PRESS (Section 3-3-2): marks in `is_outlier` the rows of a fit (with dof >= 2 and its
// diagnostics computed) whose standardized deleted residual t_ij = e_ij / (s_(i),j sqrt(1 - h_i))
// exceeds `threshold` in some output j. s_(i),j^2 = (RSS_j - e_ij^2 / (1 - h_i)) / (K - p - 1) is
// the noise estimate without row i. At most K - p - 1 rows are marked, the most extreme first, so
// that the refit keeps a degree of freedom (with the thesis' K = 4 in 1-D that is one row).
void FlagOutliers(const LinearFit& fit, absl::Span<const double* const> y_rows, double threshold,
                  std::vector<double>* score, std::vector<int>* order,
                  std::vector<char>* is_outlier) {
  const int k = fit.rows();
  const int dof = fit.dof();
  score->assign(k, 0.0);
  for (int j = 0; j < fit.output_dim(); ++j) {
    double y2 = 0.0;
    for (int i = 0; i < k; ++i) y2 += y_rows[i][j] * y_rows[i][j];
    const double rss = fit.rss(j);
    if (rss <= kExactFitTolerance * kExactFitTolerance * y2) continue;
    for (int i = 0; i < k; ++i) {
      const double one_minus_h = 1.0 - fit.leverage(i);
      if (one_minus_h <= kFullLeverage) continue;
      const double e2 = fit.residual(i, j) * fit.residual(i, j);
      const double s2_deleted = std::max(rss - e2 / one_minus_h, 0.0) / (dof - 1);
      // t^2; infinite when the other rows fit exactly and this one does not.
      const double t2 =
          s2_deleted > 0.0 ? e2 / (s2_deleted * one_minus_h) : (e2 > 0.0 ? kInf : 0.0);
      (*score)[i] = std::max((*score)[i], t2);
    }
  }
  order->clear();
  for (int i = 0; i < k; ++i) {
    if ((*score)[i] > threshold * threshold) order->push_back(i);
  }
  // Most extreme first, ties to the nearer neighbour (std::sort: no temporary buffer).
  std::sort(order->begin(), order->end(), [&](int a, int b) {
    return (*score)[a] > (*score)[b] || ((*score)[a] == (*score)[b] && a < b);
  });
  if (static_cast<int>(order->size()) > dof - 1) order->resize(dof - 1);
  is_outlier->assign(k, 0);
  for (int i : *order) (*is_outlier)[i] = 1;
}

void Clear(Prediction* out) {
  out->verdict = Verdict::kNoAnswer;
  out->reason.clear();
  out->failed_output = -1;
  out->mean.clear();
  out->interval.clear();
  out->k = 0;
  out->dof = 0;
  out->neighbors.clear();
  out->outliers.clear();
}

}  // namespace

// Per-thread scratch of Predict: grows to the largest query seen and is then reused, so that
// concurrent const calls share nothing and warm calls allocate nothing.
struct LlrModel::Workspace {
  std::vector<Neighbor> neighbors;
  std::vector<const double*> x_rows, y_rows, kept_x_rows, kept_y_rows;
  std::vector<double> x_buffer, y_buffer;  // neighbour rows rewritten for periodic dimensions
  std::vector<double> references;          // per output: reference of a periodic output
  std::vector<double> outlier_score;
  std::vector<int> order;
  std::vector<char> is_outlier;
  LinearFit fit;

  static Workspace& ForThisThread() {
    thread_local Workspace workspace;
    return workspace;
  }
};

absl::Status LlrOptions::Validate(int input_dim, int output_dim) const {
  const bool linear = estimator == Estimator::kLinear;
  if (absl::Status s = CheckRange("k", k, linear ? 3 : 1, kMaxK); !s.ok()) return s;
  if (k_selection == KSelection::kLocal) {
    if (!linear) {
      return absl::InvalidArgumentError(
          "k_selection: kLocal compares prediction intervals, so it needs estimator kLinear");
    }
    if (absl::Status s = CheckRange("k_min", k_min, 3, kMaxK); !s.ok()) return s;
    if (absl::Status s = CheckRange("k_max", k_max, k_min, kMaxK); !s.ok()) return s;
  }
  if (!(confidence > 0.0 && confidence < 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("confidence: must be in (0, 1), got ", confidence));
  }
  if (!interval_limit.empty()) {
    if (static_cast<int>(interval_limit.size()) != output_dim) {
      return absl::InvalidArgumentError(
          absl::StrCat("interval_limit: has ", interval_limit.size(),
                       " values, expected 0 (no limit) or output_dim = ", output_dim));
    }
    for (size_t j = 0; j < interval_limit.size(); ++j) {
      if (!(interval_limit[j] >= 0.0)) {
        return absl::InvalidArgumentError(absl::StrCat(
            "interval_limit[", j, "]: must be >= 0 (infinity: no limit), got ", interval_limit[j]));
      }
    }
  }
  if (reject_outliers && !linear) {
    return absl::InvalidArgumentError(
        "reject_outliers: PRESS needs a regression, so it needs estimator kLinear");
  }
  if (!(outlier_threshold > 0.0 && outlier_threshold <= 8.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("outlier_threshold: must be in (0, 8], got ", outlier_threshold));
  }
  std::vector<char> seen(output_dim, 0);
  for (size_t i = 0; i < periodic_outputs.size(); ++i) {
    const PeriodicOutput& p = periodic_outputs[i];
    const std::string field = absl::StrCat("periodic_outputs[", i, "]");
    if (p.output < 0 || p.output >= output_dim) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".output: must be in [0, ", output_dim - 1, "], got ", p.output));
    }
    if (seen[p.output]) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".output: output ", p.output, " is listed twice"));
    }
    seen[p.output] = 1;
    if (!(p.period > 0.0 && std::isfinite(p.period))) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".period: must be finite and > 0, got ", p.period));
    }
    if (p.reference_input < -1 || p.reference_input >= input_dim) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".reference_input: must be in [-1, ", input_dim - 1,
                       "] (-1: the nearest neighbour's output), got ", p.reference_input));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<LlrModel> LlrModel::Create(const Memory& memory, const LlrOptions& options) {
  const MemoryOptions& m = memory.options();
  if (absl::Status s = options.Validate(m.input_dim, m.output_dim); !s.ok()) return s;
  return LlrModel(memory, options);
}

LlrModel::LlrModel(const Memory& memory, const LlrOptions& options)
    : memory_(&memory),
      options_(options),
      // dof = K - p <= K - 2, since p counts the bias and at least one slope.
      t_table_(options.confidence, std::max(1, search_k() - 2)),
      // The deleted fit has K - p - 1 <= K - 3 degrees of freedom; its confidence is the share of
      // a standard normal within +-outlier_threshold.
      outlier_table_(std::erf(options.outlier_threshold / std::sqrt(2.0)),
                     std::max(1, search_k() - 3)) {
  const std::vector<double>& periods = memory.options().metric.periods;
  if (std::any_of(periods.begin(), periods.end(), [](double p) { return p > 0.0; })) {
    input_periods_ = periods;
  }
  if (!options.periodic_outputs.empty()) {
    output_periods_.assign(memory.options().output_dim, 0.0);
    output_references_.assign(memory.options().output_dim, -1);
    for (const PeriodicOutput& p : options.periodic_outputs) {
      output_periods_[p.output] = p.period;
      output_references_[p.output] = p.reference_input;
    }
  }
}

int LlrModel::search_k() const {
  switch (options_.estimator) {
    case Estimator::kNearest:
      return 1;
    case Estimator::kMean:
      return options_.k;
    case Estimator::kLinear:
      break;
  }
  return options_.k_selection == KSelection::kLocal ? options_.k_max : options_.k;
}

absl::Status LlrModel::CheckQuery(absl::Span<const double> query) const {
  return CheckFiniteVector(query, memory_->options().input_dim, "query");
}

absl::StatusOr<Prediction> LlrModel::Predict(absl::Span<const double> query) const {
  Prediction prediction;
  if (absl::Status s = Predict(query, &prediction); !s.ok()) return s;
  return prediction;
}

absl::Status LlrModel::Predict(absl::Span<const double> query, Prediction* out) const {
  if (absl::Status s = CheckQuery(query); !s.ok()) return s;
  Workspace& ws = Workspace::ForThisThread();
  memory_->FindNearest(query, search_k(), &ws.neighbors);
  Answer(query, ws.neighbors, ws, out);
  return absl::OkStatus();
}

absl::Status LlrModel::PredictFromNeighbors(absl::Span<const double> query,
                                            absl::Span<const Neighbor> neighbors,
                                            Prediction* out) const {
  if (absl::Status s = CheckQuery(query); !s.ok()) return s;
  Answer(query, neighbors, Workspace::ForThisThread(), out);
  return absl::OkStatus();
}

void LlrModel::Answer(absl::Span<const double> query, absl::Span<const Neighbor> neighbors,
                      Workspace& ws, Prediction* out) const {
  Clear(out);
  const int dy = memory_->options().output_dim;
  if (neighbors.empty()) {
    out->reason = "the memory is empty";
    return;
  }
  ws.references.resize(dy);
  for (int j = 0; j < static_cast<int>(output_periods_.size()); ++j) {
    const int ref = output_references_[j];
    ws.references[j] = ref >= 0 ? query[ref] : neighbors[0].output[j];
  }
  if (options_.estimator == Estimator::kLinear) {
    AnswerLinear(query, neighbors, ws, out);
  } else {
    AnswerBaseline(neighbors, ws, out);
  }
  if (!out->mean.empty()) Judge(out);
}

void LlrModel::AnswerBaseline(absl::Span<const Neighbor> neighbors, Workspace& ws,
                              Prediction* out) const {
  const int dy = memory_->options().output_dim;
  const int k = options_.estimator == Estimator::kNearest ? 1 : options_.k;
  if (static_cast<int>(neighbors.size()) < k) {
    out->reason = absl::StrCat("only ", neighbors.size(), " samples in reach; k = ", k, " needed");
    return;
  }
  out->mean.assign(dy, 0.0);
  for (int j = 0; j < dy; ++j) {
    const double period = output_periods_.empty() ? 0.0 : output_periods_[j];
    double sum = 0.0;
    for (int i = 0; i < k; ++i) {
      const double y = neighbors[i].output[j];
      sum += period > 0.0 ? Wrap(y - ws.references[j], period) : y;
    }
    out->mean[j] = period > 0.0 ? Wrap(ws.references[j] + sum / k, period) : sum / k;
  }
  out->interval.assign(dy, kInf);
  out->k = k;
  for (int i = 0; i < k; ++i) out->neighbors.push_back(neighbors[i].id);
}

void LlrModel::AnswerLinear(absl::Span<const double> query, absl::Span<const Neighbor> neighbors,
                            Workspace& ws, Prediction* out) const {
  const int n = static_cast<int>(neighbors.size());
  const bool local = options_.k_selection == KSelection::kLocal;
  const int k_lo = local ? options_.k_min : options_.k;
  if (n < k_lo) {
    out->reason = absl::StrCat("only ", n, " samples in reach; k = ", k_lo, " needed");
    return;
  }
  const int k_hi = local ? std::min(options_.k_max, n) : k_lo;
  PrepareRows(query, neighbors, k_hi, ws);
  const int k = local ? ChooseK(query, k_lo, k_hi, ws, out) : k_lo;
  if (k < 0) return;
  for (int i = 0; i < k; ++i) out->neighbors.push_back(neighbors[i].id);
  if (!FitRows(query, k, ws)) {
    out->reason = ws.fit.Reason();
    return;
  }
  if (options_.reject_outliers && ws.fit.dof() >= 2 &&
      !RefitWithoutOutliers(query, neighbors, k, ws, out)) {
    return;
  }
  FillFromFit(ws, out);
}

void LlrModel::PrepareRows(absl::Span<const double> query, absl::Span<const Neighbor> neighbors,
                           int k_hi, Workspace& ws) const {
  const int dx = memory_->options().input_dim;
  const int dy = memory_->options().output_dim;
  // Rows as the fit sees them: straight from the memory, or rewritten so that periodic inputs lie
  // within half a period of the query and periodic outputs are offsets from their reference.
  ws.x_rows.resize(k_hi);
  ws.y_rows.resize(k_hi);
  if (!input_periods_.empty()) ws.x_buffer.resize(static_cast<size_t>(k_hi) * dx);
  if (!output_periods_.empty()) ws.y_buffer.resize(static_cast<size_t>(k_hi) * dy);
  for (int i = 0; i < k_hi; ++i) {
    const Neighbor& nb = neighbors[i];
    if (input_periods_.empty()) {
      ws.x_rows[i] = nb.input;
    } else {
      double* row = ws.x_buffer.data() + static_cast<size_t>(i) * dx;
      for (int d = 0; d < dx; ++d) {
        const double period = input_periods_[d];
        row[d] = period > 0.0 ? query[d] + Wrap(nb.input[d] - query[d], period) : nb.input[d];
      }
      ws.x_rows[i] = row;
    }
    if (output_periods_.empty()) {
      ws.y_rows[i] = nb.output;
    } else {
      double* row = ws.y_buffer.data() + static_cast<size_t>(i) * dy;
      for (int j = 0; j < dy; ++j) {
        const double period = output_periods_[j];
        row[j] = period > 0.0 ? Wrap(nb.output[j] - ws.references[j], period) : nb.output[j];
      }
      ws.y_rows[i] = row;
    }
  }
}

bool LlrModel::FitRows(absl::Span<const double> query, int k, Workspace& ws) const {
  return ws.fit.Compute(absl::MakeConstSpan(ws.x_rows.data(), k),
                        absl::MakeConstSpan(ws.y_rows.data(), k), query,
                        memory_->options().output_dim);
}

int LlrModel::ChooseK(absl::Span<const double> query, int k_lo, int k_hi, Workspace& ws,
                      Prediction* out) const {
  int best_k = -1;
  double best_score = kInf;
  for (int kk = k_lo; kk <= k_hi; ++kk) {
    if (!FitRows(query, kk, ws)) continue;
    const double score = IntervalScore(ws);
    if (best_k < 0 || score < best_score) {
      best_k = kk;
      best_score = score;
    }
  }
  if (best_k < 0) {
    out->reason = absl::StrCat("no K in [", k_lo, ", ", k_hi, "] gives a fit; at K = ", k_hi, ": ",
                               ws.fit.Reason());
  }
  return best_k;
}

bool LlrModel::RefitWithoutOutliers(absl::Span<const double> query,
                                    absl::Span<const Neighbor> neighbors, int k, Workspace& ws,
                                    Prediction* out) const {
  LinearFit& fit = ws.fit;
  fit.ComputeDiagnostics();
  const double threshold = options_.outlier_rule == OutlierRule::kStudentT
                               ? outlier_table_.Quantile(fit.dof() - 1)
                               : options_.outlier_threshold;
  FlagOutliers(fit, ws.y_rows, threshold, &ws.outlier_score, &ws.order, &ws.is_outlier);
  ws.kept_x_rows.clear();
  ws.kept_y_rows.clear();
  for (int i = 0; i < k; ++i) {
    if (ws.is_outlier[i]) {
      out->outliers.push_back(neighbors[i].id);
    } else {
      ws.kept_x_rows.push_back(ws.x_rows[i]);
      ws.kept_y_rows.push_back(ws.y_rows[i]);
    }
  }
  if (!out->outliers.empty() &&
      !fit.Compute(ws.kept_x_rows, ws.kept_y_rows, query, memory_->options().output_dim)) {
    out->reason =
        absl::StrCat("after leaving out ", out->outliers.size(), " PRESS outliers: ", fit.Reason());
    return false;
  }
  return true;
}

void LlrModel::FillFromFit(const Workspace& ws, Prediction* out) const {
  const int dy = memory_->options().output_dim;
  const LinearFit& fit = ws.fit;
  const double t = t_table_.Quantile(fit.dof());
  const double widen = std::sqrt(1.0 + fit.query_leverage());
  out->mean.resize(dy);
  out->interval.resize(dy);
  for (int j = 0; j < dy; ++j) {
    const double period = output_periods_.empty() ? 0.0 : output_periods_[j];
    out->mean[j] =
        period > 0.0 ? Wrap(ws.references[j] + fit.prediction(j), period) : fit.prediction(j);
    out->interval[j] = t * std::sqrt(fit.s2(j)) * widen;
  }
  out->k = fit.rows();
  out->dof = fit.dof();
}

double LlrModel::IntervalScore(const Workspace& ws) const {
  const LinearFit& fit = ws.fit;
  const double t = t_table_.Quantile(fit.dof());
  const double widen = std::sqrt(1.0 + fit.query_leverage());
  const std::vector<double>& limit = options_.interval_limit;
  double score = 0.0;
  for (int j = 0; j < fit.output_dim(); ++j) {
    // Evaluated exactly as the reported interval, so that the chosen K's score is reproducible.
    const double interval = t * std::sqrt(fit.s2(j)) * widen;
    // 0 / 0 (an exact fit against a zero limit) is within the limit.
    const double ratio = limit.empty() ? interval : (interval == 0.0 ? 0.0 : interval / limit[j]);
    score = std::max(score, ratio);
  }
  return score;
}

void LlrModel::Judge(Prediction* out) const {
  // Outputs near the largest double overflow the fit's sums (or the baselines' averages): such
  // an answer is degenerate, not a prediction. The baselines' intervals are infinite by design.
  const bool linear = options_.estimator == Estimator::kLinear;
  for (size_t j = 0; j < out->mean.size(); ++j) {
    const bool mean_bad = !std::isfinite(out->mean[j]);
    if (mean_bad || (linear && !std::isfinite(out->interval[j]))) {
      out->reason = absl::StrCat("the ", mean_bad ? "prediction" : "interval", " of output ", j,
                                 " is not finite (the outputs' values overflow the fit)");
      out->mean.clear();
      out->interval.clear();
      out->k = 0;
      out->dof = 0;
      out->outliers.clear();
      return;
    }
  }
  out->verdict = Verdict::kAccepted;
  const std::vector<double>& limit = options_.interval_limit;
  for (size_t j = 0; j < limit.size(); ++j) {
    if (!(out->interval[j] <= limit[j])) {
      out->verdict = Verdict::kIntervalTooWide;
      out->failed_output = static_cast<int>(j);
      return;
    }
  }
}

namespace {

// Every validation point finite and of the memory's dimensions, named validation[i].
absl::Status CheckValidation(absl::Span<const LabeledSample> validation, int dx, int dy) {
  for (size_t i = 0; i < validation.size(); ++i) {
    const std::string field = absl::StrCat("validation[", i, "]");
    if (absl::Status s = CheckFiniteVector(validation[i].input, dx, field + ".input"); !s.ok())
      return s;
    if (absl::Status s = CheckFiniteVector(validation[i].output, dy, field + ".output"); !s.ok()) {
      return s;
    }
  }
  return absl::OkStatus();
}

// One model of fixed K for each K in [k_min, k_max], on `base`'s other options.
absl::StatusOr<std::vector<LlrModel>> ModelPerK(const Memory& memory, const LlrOptions& base,
                                                int k_min, int k_max) {
  std::vector<LlrModel> models;
  for (int k = k_min; k <= k_max; ++k) {
    LlrOptions options = base;
    options.k = k;
    options.k_selection = KSelection::kFixed;
    absl::StatusOr<LlrModel> model = LlrModel::Create(memory, options);
    if (!model.ok()) return model.status();
    models.push_back(*std::move(model));
  }
  return models;
}

}  // namespace

absl::StatusOr<GlobalKResult> SelectGlobalK(const Memory& memory, const LlrOptions& base, int k_min,
                                            int k_max, absl::Span<const LabeledSample> validation) {
  if (absl::Status s = CheckRange("k_min", k_min, 1, kMaxK); !s.ok()) return s;
  if (absl::Status s = CheckRange("k_max", k_max, k_min, kMaxK); !s.ok()) return s;
  const int dy = memory.options().output_dim;
  if (absl::Status s = CheckValidation(validation, memory.options().input_dim, dy); !s.ok()) {
    return s;
  }
  absl::StatusOr<std::vector<LlrModel>> models_or = ModelPerK(memory, base, k_min, k_max);
  if (!models_or.ok()) return models_or.status();
  std::vector<LlrModel>& models = *models_or;
  std::vector<double> periods(dy, 0.0);
  for (const PeriodicOutput& p : base.periodic_outputs) periods[p.output] = p.period;

  GlobalKResult result;
  const int num_k = k_max - k_min + 1;
  std::vector<double> total(num_k, 0.0), point(num_k);
  std::vector<Neighbor> neighbors;
  Prediction prediction;
  auto evaluate = [&](absl::Span<const double> input, absl::Span<const double> output) {
    for (int c = 0; c < num_k; ++c) {
      // The query was checked when it was stored or validated above.
      models[c].PredictFromNeighbors(input, neighbors, &prediction).IgnoreError();
      if (prediction.verdict == Verdict::kNoAnswer) {
        ++result.skipped;
        return;
      }
      double sum = 0.0;
      for (int j = 0; j < dy; ++j) {
        const double diff = prediction.mean[j] - output[j];
        const double e = periods[j] > 0.0 ? Wrap(diff, periods[j]) : diff;
        sum += e * e;
      }
      if (!std::isfinite(sum)) {
        // The squared error overflows: the point is not comparable across K either.
        ++result.skipped;
        return;
      }
      point[c] = sum;
    }
    ++result.evaluated;
    for (int c = 0; c < num_k; ++c) total[c] += point[c];
  };
  if (validation.empty()) {
    memory.ForEach(
        [&](SampleId id, absl::Span<const double> input, absl::Span<const double> output) {
          memory.FindNearest(input, k_max + 1, &neighbors);
          // Leave the point itself out; if exact duplicates with smaller ids crowd it out of the
          // k_max + 1 nearest, drop the farthest instead so that k_max neighbours remain.
          auto self = std::find_if(neighbors.begin(), neighbors.end(),
                                   [id](const Neighbor& nb) { return nb.id == id; });
          neighbors.erase(self != neighbors.end() ? self : neighbors.end() - 1);
          evaluate(input, output);
        });
  } else {
    for (const LabeledSample& sample : validation) {
      memory.FindNearest(sample.input, k_max, &neighbors);
      evaluate(sample.input, sample.output);
    }
  }
  if (result.evaluated == 0) {
    return absl::FailedPreconditionError(absl::StrCat("no point was answered at every K in [",
                                                      k_min, ", ", k_max, "] (", result.skipped,
                                                      " points without an answer)"));
  }
  for (int c = 0; c < num_k; ++c) {
    result.ks.push_back(k_min + c);
    result.rms.push_back(std::sqrt(total[c] / result.evaluated));
    if (c == 0 || result.rms[c] < result.rms[result.best_k - k_min]) result.best_k = k_min + c;
  }
  return result;
}

}  // namespace dynamem
