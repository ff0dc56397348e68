// LlrModel: Local Linear Regression over a Memory (thesis Section 3-3, Appendix A). A query
// finds the K nearest stored inputs, fits y = [x; 1]^T beta on them by least squares and answers
// the prediction with a 100(1-alpha)% prediction interval per output, optionally after PRESS
// outlier rejection or with a locally chosen K; the nearest-neighbour and K-NN-average baselines
// of Section 3-4-2 share the interface.
//
// Ownership: borrows the Memory, which must outlive the model. Thread safety: Predict is const
// and safe to call concurrently (no shared scratch), as long as nobody mutates the Memory.
#ifndef DYNAMEM_CORE_MODEL_LLR_MODEL_H_
#define DYNAMEM_CORE_MODEL_LLR_MODEL_H_

#include <limits>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/memory/memory.h"

namespace dynamem {

enum class Estimator {
  kLinear,   // local linear regression (the thesis' LLR)
  kNearest,  // output of the nearest neighbour (K = 1 baseline)
  kMean,     // average output of the K nearest neighbours
};

enum class KSelection {
  kFixed,  // always `k`
  kLocal,  // per query, the K in [k_min, k_max] with the smallest prediction interval (3-4-1)
};

// An output that is an angle: predicted across the seam by regressing the wrapped difference to
// a reference value, then wrapping the answer (a pendulum passing theta = pi is not predicted
// near 0).
struct PeriodicOutput {
  int output = -1;           // which output dimension
  double period = 0.0;       // > 0, e.g. 2 pi
  // Input dimension whose query value is the reference (theta for theta'); -1 uses the nearest
  // neighbour's own output value.
  int reference_input = -1;
};

struct LlrOptions {
  Estimator estimator = Estimator::kLinear;
  // Number of neighbours (thesis: 5 for the pendulum, 10 for the two-link arm, 40 for Leo).
  int k = 5;
  KSelection k_selection = KSelection::kFixed;
  int k_min = 3;   // kLocal range, inclusive
  int k_max = 20;
  // Confidence level of the prediction interval, 1 - alpha. Default 0.95 (alpha = 0.05).
  double confidence = 0.95;
  // Acceptance rule of Section 4-3-1: accepted when I_j <= interval_limit[j] for every output j.
  // Empty means no limit (every answer with an interval is accepted).
  std::vector<double> interval_limit;
  // PRESS outlier rejection (Section 3-3-2): neighbours whose standardized deleted residual
  // exceeds the threshold in any output are left out and the model refitted once.
  bool reject_outliers = false;
  double outlier_threshold = 1.96;
  std::vector<PeriodicOutput> periodic_outputs;

  // Checks every field against the memory's dimensions; the message names the field.
  absl::Status Validate(int input_dim, int output_dim) const;
};

enum class Verdict {
  kAccepted,        // every interval within its limit
  kIntervalTooWide, // an interval exceeds its limit: `failed_output` says which
  kNoAnswer,        // no fit possible: `reason` says why (too few samples, degenerate)
};

struct Prediction {
  Verdict verdict = Verdict::kNoAnswer;
  std::string reason;             // for kNoAnswer; empty otherwise
  int failed_output = -1;         // for kIntervalTooWide: the first output over its limit
  std::vector<double> mean;       // output_dim predicted values (empty for kNoAnswer)
  std::vector<double> interval;   // output_dim half-widths I_j (infinite for kNearest/kMean)
  int k = 0;                      // neighbours used in the final fit (after outliers)
  int dof = 0;                    // degrees of freedom K - p of the final fit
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

  const LlrOptions& options() const;
  const Memory& memory() const;
  // ... (implementation state: options, t-quantile table cached by degrees of freedom)
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_MODEL_LLR_MODEL_H_
