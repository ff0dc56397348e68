#include "client/lab/lab_commands.h"

#include "client/lab/pendulum.h"

namespace dynamem {

const std::vector<Command>& LabCommands() {
  static const std::vector<Command>* const commands = new std::vector<Command>{
      {"llr-1d", "LLR on the 1-D test function: intervals, outliers, K (Figs. 3-6 to 3-10)",
       RunLabLlr1d},
      {"two-link", "LLR vs NN vs K-NN on the simulated two-link arm (Figs. 3-12 to 3-14)",
       RunLabTwoLink},
      {"model-study", "error against memory size on your own logged transitions (CSV)",
       RunLabModelStudy},
      {"pendulum", "SARSA, Dyna, PS and LA Dyna learning the pendulum swing-up (Chapter 4)",
       RunLabPendulum},
      {"pendulum-probe", "model answers of Dyna, PS, LA Dyna checked against the exact pendulum",
       RunLabPendulumProbe},
  };
  return *commands;
}

}  // namespace dynamem
