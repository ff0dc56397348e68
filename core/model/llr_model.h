// LlrModel: Local Linear Regression over a Memory (thesis Section 3-3, Appendix A). A query
// finds the K nearest stored inputs, fits y = [x; 1]^T beta on them by least squares and answers
// the prediction with a 100(1-alpha)% prediction interval per output, optionally after PRESS
// outlier rejection or with a locally chosen K; the nearest-neighbour and K-NN-average baselines
// of Section 3-4-2 share the interface.
//
// Ownership: borrows the Memory, which must outlive the model; owns its options and its table of
// t quantiles (filled in Create, read-only afterwards). Thread safety: Predict is const and safe
// to call concurrently, as long as nobody mutates the Memory; per-call scratch is thread-local,
// so nothing is shared between calls.
#ifndef DYNAMEM_CORE_MODEL_LLR_MODEL_H_
#define DYNAMEM_CORE_MODEL_LLR_MODEL_H_

#include <limits>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/memory/memory.h"
#include "core/model/student_t.h"

namespace dynamem {

enum class Estimator {
  kLinear,  // local linear regression (the thesis' LLR)
  // The baselines below report infinite intervals (they have no interval theory), so with an
  // interval_limit they are never accepted; without one they always are.
  kNearest,  // output of the nearest neighbour (K = 1 baseline); `k` is ignored
  kMean,     // average output of the K nearest neighbours
};

// How LlrOptions::outlier_threshold is compared with a standardized deleted residual.
enum class OutlierRule {
  // The threshold is read as a standard normal quantile z (the thesis' 1.96 "cuts off the 5%
  // area of a normal distribution"); the same two-sided tail, 2 (1 - Phi(z)), is cut off the
  // residual's exact distribution, Student t with K - p - 1 degrees of freedom. So 1.96 rejects
  // 5% of ordinary neighbours at every K, and the threshold tends to z as K grows.
  kStudentT,
  // Compared as given. At small K the t distribution's heavy tails then reject far more than the
  // nominal share: with K - p - 1 = 1 (the thesis' K = 4 in 1-D), 1.96 rejects about 30%.
  kRaw,
};

enum class KSelection {
  kFixed,  // always `k`
  // Per query, the K in [k_min, k_max] whose fit has the smallest interval score: the largest
  // I_j / interval_limit[j] over the outputs when limits are given (the K most likely to be
  // accepted), else the largest I_j. Ties go to the smaller K. The k_max nearest are searched
  // once and prefixes are fitted; PRESS, when on, is applied to the chosen K only.
  kLocal,
};

// An output that is an angle: predicted across the seam by regressing the wrapped difference to
// a reference value, then wrapping the answer into [-period/2, period/2) (a pendulum passing
// theta = pi is not predicted near 0).
struct PeriodicOutput {
  int output = -1;      // which output dimension
  double period = 0.0;  // > 0, e.g. 2 pi
  // Input dimension whose query value is the reference (theta for theta'); -1 uses the nearest
  // neighbour's own output value.
  int reference_input = -1;
};

struct LlrOptions {
  Estimator estimator = Estimator::kLinear;
  // Number of neighbours (thesis: 5 for the pendulum, 10 for the two-link arm, 40 for Leo).
  // [3, 4096] for kLinear (one slope, the bias and one degree of freedom), [1, 4096] otherwise.
  int k = 5;
  KSelection k_selection = KSelection::kFixed;
  int k_min = 3;  // kLocal range, inclusive: 3 <= k_min <= k_max <= 4096
  int k_max = 20;
  // Confidence level of the prediction interval, 1 - alpha, in (0, 1). Default 0.95.
  double confidence = 0.95;
  // Acceptance rule of Section 4-3-1: accepted when I_j <= interval_limit[j] for every output j.
  // Empty means no limit (every answer with an interval is accepted); otherwise one entry per
  // output, each >= 0 (infinity: no limit on that output).
  std::vector<double> interval_limit;
  // PRESS outlier rejection (Section 3-3-2, kLinear only): neighbours whose standardized deleted
  // residual e_i / (s_(i) sqrt(1 - h_i)) exceeds the threshold in any output are left out and the
  // model refitted once. s_(i) is the residual standard deviation with neighbour i deleted (closed
  // form, no refit): with s from the full fit the statistic is bounded by sqrt(K - p), which is
  // below 1.96 for the thesis' K = 4 in 1-D, so no outlier could ever be found. Needs K - p >= 2
  // (smaller fits are answered without rejection) and leaves out at most K - p - 1 neighbours,
  // the most extreme first, so that the refit keeps a degree of freedom.
  bool reject_outliers = false;
  double outlier_threshold = 1.96;  // in (0, 8], read by outlier_rule
  OutlierRule outlier_rule = OutlierRule::kStudentT;
  std::vector<PeriodicOutput> periodic_outputs;

  // Checks every field against the memory's dimensions; the message names the field.
  absl::Status Validate(int input_dim, int output_dim) const;
};

enum class Verdict {
  kAccepted,         // every interval within its limit
  kIntervalTooWide,  // an interval exceeds its limit: `failed_output` says which
  kNoAnswer,         // no fit possible: `reason` says why (too few samples, degenerate, not finite)
};

struct Prediction {
  Verdict verdict = Verdict::kNoAnswer;
  std::string reason;               // for kNoAnswer; empty otherwise
  int failed_output = -1;           // for kIntervalTooWide: the first output over its limit
  std::vector<double> mean;         // output_dim predicted values (empty for kNoAnswer)
  std::vector<double> interval;     // output_dim half-widths I_j (infinite for kNearest/kMean)
  int k = 0;                        // neighbours used in the final fit (after outliers)
  int dof = 0;                      // degrees of freedom K - p of the final fit (0: baselines)
  std::vector<SampleId> neighbors;  // the K nearest, nearest first (including outliers)
  std::vector<SampleId> outliers;   // neighbours left out by PRESS

  bool accepted() const { return verdict == Verdict::kAccepted; }
};

class LlrModel {
 public:
  // INVALID_ARGUMENT when the options do not fit the memory.
  static absl::StatusOr<LlrModel> Create(const Memory& memory, const LlrOptions& options);

  // Predicts the output at `query` (input_dim finite values, else INVALID_ARGUMENT). An empty or
  // too small memory is not an error: the Prediction says kNoAnswer with the reason.
  absl::StatusOr<Prediction> Predict(absl::Span<const double> query) const;
  // The same into `*out`, reusing the capacity of its vectors: no heap allocation once warm.
  absl::Status Predict(absl::Span<const double> query, Prediction* out) const;
  // Answers from given neighbours (nearest first, as FindNearest returns them, from a memory with
  // this model's dimensions) instead of searching: the first `k` (kFixed) or the best prefix
  // (kLocal). Used for leave-one-out evaluation and to time the fit alone.
  absl::Status PredictFromNeighbors(absl::Span<const double> query,
                                    absl::Span<const Neighbor> neighbors, Prediction* out) const;

  // How many neighbours Predict asks the memory for.
  int search_k() const;
  const LlrOptions& options() const { return options_; }
  const Memory& memory() const { return *memory_; }

 private:
  struct Workspace;
  LlrModel(const Memory& memory, const LlrOptions& options);
  absl::Status CheckQuery(absl::Span<const double> query) const;
  void Answer(absl::Span<const double> query, absl::Span<const Neighbor> neighbors, Workspace& ws,
              Prediction* out) const;
  void AnswerBaseline(absl::Span<const Neighbor> neighbors, Workspace& ws, Prediction* out) const;
  void AnswerLinear(absl::Span<const double> query, absl::Span<const Neighbor> neighbors,
                    Workspace& ws, Prediction* out) const;
  // AnswerLinear's steps. The first k_hi neighbours as the fit's rows (ws.x_rows, ws.y_rows).
  void PrepareRows(absl::Span<const double> query, absl::Span<const Neighbor> neighbors, int k_hi,
                   Workspace& ws) const;
  // The fit over the first k rows, in ws.fit.
  bool FitRows(absl::Span<const double> query, int k, Workspace& ws) const;
  // kLocal: the K in [k_lo, k_hi] of the best IntervalScore, or -1 with out->reason set.
  int ChooseK(absl::Span<const double> query, int k_lo, int k_hi, Workspace& ws,
              Prediction* out) const;
  // Flags PRESS outliers among the k rows of ws.fit and fits the rest again; false with
  // out->reason set when that fit fails.
  bool RefitWithoutOutliers(absl::Span<const double> query, absl::Span<const Neighbor> neighbors,
                            int k, Workspace& ws, Prediction* out) const;
  // The answer's means and intervals from ws.fit.
  void FillFromFit(const Workspace& ws, Prediction* out) const;
  // Score of a successful fit for kLocal (see KSelection::kLocal).
  double IntervalScore(const Workspace& ws) const;
  // Sets the verdict of an answer: kNoAnswer if a mean or a kLinear interval is not finite,
  // else accepted or not against interval_limit.
  void Judge(Prediction* out) const;

  const Memory* memory_;
  LlrOptions options_;
  StudentTTable t_table_;
  // Outlier thresholds by the deleted fit's degrees of freedom, for OutlierRule::kStudentT.
  StudentTTable outlier_table_;
  std::vector<double> input_periods_;  // per input dimension, 0 = not periodic
  // Per output dimension: period (0 = not periodic) and reference input (-1 = nearest's output).
  std::vector<double> output_periods_;
  std::vector<int> output_references_;
};

// A labelled point for evaluating a model away from its memory.
struct LabeledSample {
  std::vector<double> input;
  std::vector<double> output;
};

struct GlobalKResult {
  int best_k = 0;           // the K with the least RMS error (the smaller K on ties)
  std::vector<int> ks;      // k_min, ..., k_max
  std::vector<double> rms;  // RMS error per K: sqrt(mean over points of sum_j (yhat_j - y_j)^2)
  int evaluated = 0;        // points answered at every K; the RMS is over exactly these
  // Points that some K left without an answer (kNoAnswer) or with a squared error that
  // overflows (not finite, so not comparable across K).
  int skipped = 0;
};

// The globally optimal K of Section 3-4-1: the K in [k_min, k_max] with the least RMS error
// (errors of periodic outputs wrapped), with `base`'s estimator, PRESS and periodic settings.
// Without `validation` the error is leave-one-out over the memory (each sample predicted from
// its k + 1 nearest minus itself); with it, over the validation pairs. INVALID_ARGUMENT for a bad
// range, options or validation sample; FAILED_PRECONDITION when no point is answered at every K.
absl::StatusOr<GlobalKResult> SelectGlobalK(const Memory& memory, const LlrOptions& base, int k_min,
                                            int k_max,
                                            absl::Span<const LabeledSample> validation = {});

}  // namespace dynamem

#endif  // DYNAMEM_CORE_MODEL_LLR_MODEL_H_
