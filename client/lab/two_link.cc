// `dynamem lab two-link`: thesis Section 3-4-2, LLR against the nearest neighbour and the K-NN
// average on transitions of the simulated two-link arm.
#include <cmath>
#include <iostream>
#include <random>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/cli/flag_parser.h"
#include "client/lab/lab_commands.h"
#include "client/lab/lab_output.h"
#include "client/lab/memory_study.h"
#include "core/sim/random_input.h"
#include "core/sim/two_link_arm.h"

namespace dynamem {
namespace {

constexpr char kDescription[] =
    "Drives the simulated two-link arm (thesis Section 3-4-2) from hanging at rest with a random\n"
    "input: each voltage uniform within its limit (|u1| <= 1.5, |u2| <= 1), held for 1 to 5\n"
    "steps (uniform), Ts = 0.05 s. White noise of variance 0.01 is added to every measured state.\n"
    "Each transition (x_t, u_t) -> x_t+1 of the measured states is predicted from the memory of\n"
    "the transitions before it (nearest neighbour, K-NN average and LLR, K = 10, the angles\n"
    "periodic), then added. After the last sample another 5 s trajectory is predicted from the\n"
    "full memory. Writes:\n"
    "  transitions.csv          all transitions (measured, plus the noise-free next state)\n"
    "  stream.csv               per transition: memory size, measured next state, the three\n"
    "                           predictions and the LLR interval (Fig. 3-12: rows 200 and 4000 "
    "on)\n"
    "  rms_vs_memory.csv        RMS error per 100 transitions against memory size (Fig. 3-13),\n"
    "                           against the measured and the noise-free next state\n"
    "  validation_stream.csv    the 5 s trajectory predicted from the full memory (Fig. 3-14)\n"
    "  validation_rms_vs_memory.csv  its RMS errors";

constexpr double kNoiseSd = 0.1;       // variance 0.01
constexpr int kValidationSteps = 100;  // 5 s
const std::vector<std::string> kStateNames = {"theta1", "theta2", "omega1", "omega2"};

// What DriveArm recorded, one row per transition t: the measured state and the input (x_t,
// u_t), the measured next state, the noise-free next state, and all three in one row.
struct ArmRecord {
  std::vector<std::vector<double>> inputs, outputs, clean, transitions;
};

// Drives `arm` from hanging at rest for `total` steps of `input`, measuring every state with
// white noise; `seed` seeds the input and the noise (one generator, in the order of the steps).
ArmRecord DriveArm(const TwoLinkArm& arm, RandomHeldInput& input, uint64_t seed, int total) {
  // One measurement per time step: it is the output of transition t - 1 and the input of t.
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, kNoiseSd);
  const auto measure = [&](const TwoLinkArm::State& x) {
    std::vector<double> y(4);
    for (int i = 0; i < 4; ++i) y[i] = x[i] + noise(rng);
    y[0] = WrapAngle(y[0]);
    y[1] = WrapAngle(y[1]);
    return y;
  };
  ArmRecord record;
  TwoLinkArm::State x(-M_PI, 0.0, 0.0, 0.0);
  std::vector<double> y = measure(x);
  for (int t = 0; t < total; ++t) {
    const std::vector<double>& u = input.Next(rng);
    x = arm.Step(x, TwoLinkArm::Input(u[0], u[1]));
    std::vector<double> next = measure(x);
    record.inputs.push_back({y[0], y[1], y[2], y[3], u[0], u[1]});
    record.outputs.push_back(next);
    record.clean.push_back({x[0], x[1], x[2], x[3]});
    std::vector<double> row = record.inputs.back();
    row.insert(row.end(), next.begin(), next.end());
    row.insert(row.end(), record.clean.back().begin(), record.clean.back().end());
    record.transitions.push_back(std::move(row));
    y = std::move(next);
  }
  return record;
}

// transitions.csv: every transition at full precision, so that model-study on the file
// reproduces the lab's numbers exactly.
absl::Status WriteTransitions(const LabOutput& out, const ArmRecord& record) {
  std::vector<std::string> header = kStateNames;
  header.insert(header.end(), {"u1", "u2"});
  for (const std::string& s : kStateNames) header.push_back("next_" + s);
  for (const std::string& s : kStateNames) header.push_back("true_next_" + s);
  return out.WriteCsv("transitions.csv", header, record.transitions, 17);
}

}  // namespace

absl::Status RunLabTwoLink(const std::string& path, absl::Span<const std::string> args) {
  uint64_t seed = 1;
  std::string out_dir = "lab-out/two-link";
  int samples = 5000;
  int k = 10;
  bool no_plots = false;
  FlagParser parser(path, "[--seed S] [--out DIR]", kDescription);
  parser.AddUint64("seed", &seed, "seed of the input signal and the noise");
  parser.AddString("out", &out_dir, "folder for the CSV and PNG files");
  parser.AddInt("samples", &samples, "transitions in the growing memory (250 s at Ts = 0.05 s)",
                NumericRange::AtLeast(100));
  parser.AddInt("k", &k, "neighbours for the K-NN average and LLR", NumericRange::AtLeast(8));
  parser.AddBool("no-plots", &no_plots, "write the CSV files only");
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();
  absl::StatusOr<LabOutput> out = LabOutput::Create(out_dir);
  if (!out.ok()) return out.status();

  absl::StatusOr<TwoLinkArm> arm = TwoLinkArm::Create({});
  if (!arm.ok()) return arm.status();
  RandomHeldInputOptions input_options;
  input_options.limit = {arm->options().max_u1, arm->options().max_u2};
  absl::StatusOr<RandomHeldInput> input = RandomHeldInput::Create(input_options);
  if (!input.ok()) return input.status();

  const int total = samples + kValidationSteps;
  const ArmRecord record = DriveArm(*arm, *input, seed, total);
  if (absl::Status s = WriteTransitions(*out, record); !s.ok()) return s;
  const std::vector<std::vector<double>>& outputs = record.outputs;
  const std::vector<std::vector<double>>& clean = record.clean;

  MemoryStudyOptions options;
  options.memory.input_dim = 6;
  options.memory.output_dim = 4;
  options.memory.metric.periods = {2 * M_PI, 2 * M_PI, 0, 0, 0, 0};
  options.llr.k = k;
  options.llr.periodic_outputs = {{0, 2 * M_PI, 0}, {1, 2 * M_PI, 1}};
  options.output_periods = {2 * M_PI, 2 * M_PI, 0, 0};
  options.memory_rows = samples;
  absl::StatusOr<std::vector<RowPrediction>> rows = RunMemoryStudy(record.inputs, outputs, options);
  if (!rows.ok()) return rows.status();
  std::vector<std::string> names;
  for (const std::string& s : kStateNames) names.push_back("next_" + s);
  if (absl::Status s = WriteMemoryStudy(*out, "", names, *rows, outputs, clean,
                                        options.output_periods, 0, samples, 100);
      !s.ok()) {
    return s;
  }
  if (absl::Status s = WriteMemoryStudy(*out, "validation_", names, *rows, outputs, clean,
                                        options.output_periods, samples, total, kValidationSteps);
      !s.ok()) {
    return s;
  }
  PrintMemoryStudySummary(
      RmsByWindow(*rows, outputs, options.output_periods, 0, samples, 100),
      RmsByWindow(*rows, outputs, options.output_periods, samples, total, kValidationSteps),
      std::cout);
  return no_plots ? absl::OkStatus() : out->Plot("two-link");
}

}  // namespace dynamem
