// DefaultK against the LLR fit's own column count, DefaultTileCoding against a brute-force count
// of the dense features and the byte budget, and NewSessionAgentConfig's choices.
#include "core/rl/session_defaults.h"

#include <cmath>
#include <vector>

#include "core/approx/linear_q_function.h"
#include "core/model/linear_fit.h"
#include "core/rl/tile_coded_q.h"
#include "core/sim/cart_pole.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

// The columns LinearFit fits for `inputs` random inputs (none constant), the bias included.
int FittedColumns(int inputs, int rows) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal;
  std::vector<std::vector<double>> x(rows, std::vector<double>(inputs));
  std::vector<std::vector<double>> y(rows, std::vector<double>(1));
  std::vector<const double*> xp, yp;
  for (int i = 0; i < rows; ++i) {
    for (double& v : x[i]) v = normal(rng);
    y[i][0] = normal(rng);
    xp.push_back(x[i].data());
    yp.push_back(y[i].data());
  }
  LinearFit fit;
  const std::vector<double> query(inputs, 0.0);
  EXPECT_TRUE(fit.Compute(xp, yp, query, 1)) << fit.Reason();
  return fit.columns();
}

TEST(DefaultKTest, TwiceTheFittedColumns) {
  for (const auto& [d, a] : {std::pair{1, 1}, {2, 1}, {4, 1}, {6, 2}, {12, 3}}) {
    const int k = DefaultK(d, a);
    const int p = FittedColumns(d + a, k);
    EXPECT_EQ(p, d + a + 1);
    EXPECT_EQ(k, 2 * p) << d << " " << a;
    EXPECT_EQ(k - p, p);  // the degrees of freedom of the interval
  }
  EXPECT_EQ(DefaultK(2, 1), 8);
  EXPECT_EQ(DefaultK(4, 1), 12);
  EXPECT_EQ(DefaultK(4000, 1000), 4096);
}

TEST(DefaultTileCodingTest, TilesByDimensionDenseWhileTheBudgetHolds) {
  const int expected_tiles[] = {30, 30, 20, 15, 12, 10, 9, 8, 7, 6, 6, 6};
  for (int d = 1; d <= 12; ++d) {
    const TileCodedQOptions q = *DefaultTileCoding(d, 2);
    ASSERT_EQ(static_cast<int>(q.tiles.size()), d);
    EXPECT_EQ(q.tiles[0], expected_tiles[d - 1]) << d;
    EXPECT_EQ(q.num_tilings, 20);
    double dense = q.num_tilings;
    for (int t : q.tiles) dense *= t + 1;
    const double bytes = dense * 2 * sizeof(double);
    if (bytes <= kDefaultTileBudgetBytes) {
      EXPECT_EQ(q.hash_size, 0u) << d;
    } else {
      EXPECT_EQ(q.hash_size, kDefaultTileBudgetBytes / (2 * sizeof(double))) << d;
    }
  }
  // The pendulum's: the thesis' 30 x 30, dense.
  EXPECT_EQ(DefaultTileCoding(2, 3)->tiles, (std::vector<int>{30, 30}));
  EXPECT_EQ(DefaultTileCoding(2, 3)->hash_size, 0u);
  EXPECT_FALSE(DefaultTileCoding(0, 2).ok());
  EXPECT_FALSE(DefaultTileCoding(2, 0).ok());
  EXPECT_FALSE(DefaultTileCoding(2, 2, 100).ok());
}

TEST(DefaultTileCodingTest, ValueFunctionsFitTheBudget) {
  for (int d : {4, 6, 10}) {
    BoxTaskOptions box;
    box.space.lower.assign(d, -1.0);
    box.space.upper.assign(d, 1.0);
    box.actions = {{-1.0}, {1.0}};
    const BoxTask task = *BoxTask::Create(box);
    const TileCodedQOptions options = *DefaultTileCoding(d, 2);
    const std::unique_ptr<LinearQFunction> q = *MakeTileCodedQ(task, options);
    const double bytes = static_cast<double>(q->projector().num_features()) * 2 * sizeof(double);
    EXPECT_LE(bytes, kDefaultTileBudgetBytes) << d;
  }
}

TEST(NewSessionAgentConfigTest, SizedToTheTask) {
  const BoxTask task = *MakeCartPoleTask();
  const AgentConfig ps = *NewSessionAgentConfig(AgentKind::kPs, task);
  EXPECT_EQ(ps.model.k, 12);
  EXPECT_EQ(ps.q.tiles, (std::vector<int>{15, 15, 15, 15}));
  EXPECT_EQ(ps.limit, IntervalLimit::kNone);
  EXPECT_TRUE(ps.model.interval_limit.empty());
  EXPECT_TRUE(ps.model.learn_termination);
  EXPECT_TRUE(ps.model.clamp_reward);
  EXPECT_EQ(ps.td.alpha, kModelBasedAlpha);
  EXPECT_EQ(ps.dyna.start, PlanningStart::kVisited);
  EXPECT_EQ(NewSessionAgentConfig(AgentKind::kSarsa, task)->td.alpha, TdAgentOptions().alpha);
}

}  // namespace
}  // namespace dynamem
