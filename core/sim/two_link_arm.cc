#include "core/sim/two_link_arm.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "Eigen/Dense"
#include "absl/strings/str_cat.h"
#include "core/sim/integrator.h"
#include "core/util/validate.h"

namespace dynamem {
namespace {}  // namespace

absl::Status TwoLinkArmOptions::Validate() const {
  const TwoLinkArmParams& p = params;
  for (const auto& [field, value] : {std::pair<const char*, double>{"params.g", p.g},
                                     {"params.l1", p.l1},
                                     {"params.l2", p.l2},
                                     {"params.m1", p.m1},
                                     {"params.m2", p.m2},
                                     {"params.c1", p.c1},
                                     {"params.c2", p.c2},
                                     {"sample_time", sample_time},
                                     {"max_u1", max_u1},
                                     {"max_u2", max_u2}}) {
    if (absl::Status s = CheckPositive(absl::StrCat("TwoLinkArmOptions.", field), value); !s.ok())
      return s;
  }
  for (const auto& [field, value] : {std::pair<const char*, double>{"params.I1", p.I1},
                                     {"params.I2", p.I2},
                                     {"params.b1", p.b1},
                                     {"params.b2", p.b2}}) {
    if (absl::Status s = CheckNonNegative(absl::StrCat("TwoLinkArmOptions.", field), value);
        !s.ok())
      return s;
  }
  if (substeps < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("TwoLinkArmOptions.substeps must be >= 1, got ", substeps));
  }
  return absl::OkStatus();
}

absl::StatusOr<TwoLinkArm> TwoLinkArm::Create(const TwoLinkArmOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  return TwoLinkArm(options);
}

TwoLinkArm::TwoLinkArm(const TwoLinkArmOptions& options) : options_(options) {
  const TwoLinkArmParams& p = options.params;
  p1_ = p.m1 * p.c1 * p.c1 + p.m2 * p.l1 * p.l1 + p.I1;
  p2_ = p.m2 * p.c2 * p.c2 + p.I2;
  p3_ = p.m2 * p.l1 * p.c2;
  g1_ = (p.m1 * p.c1 + p.m2 * p.l1) * p.g;
  g2_ = p.m2 * p.c2 * p.g;
}

Eigen::Matrix2d TwoLinkArm::MassMatrix(const Eigen::Vector2d& theta) const {
  const double c2 = std::cos(theta[1]);
  Eigen::Matrix2d m;
  m << p1_ + p2_ + 2.0 * p3_ * c2, p2_ + p3_ * c2,  //
      p2_ + p3_ * c2, p2_;
  return m;
}

Eigen::Matrix2d TwoLinkArm::CoriolisMatrix(const Eigen::Vector2d& theta,
                                           const Eigen::Vector2d& omega) const {
  const double s2 = std::sin(theta[1]);
  Eigen::Matrix2d c;
  c << options_.params.b1 - p3_ * omega[1] * s2, -p3_ * (omega[0] + omega[1]) * s2,  //
      p3_ * omega[0] * s2, options_.params.b2;
  return c;
}

Eigen::Vector2d TwoLinkArm::Gravity(const Eigen::Vector2d& theta) const {
  const double s12 = std::sin(theta[0] + theta[1]);
  return Eigen::Vector2d(-g1_ * std::sin(theta[0]) - g2_ * s12, -g2_ * s12);
}

TwoLinkArm::State TwoLinkArm::Derivative(const State& x, const Input& u) const {
  const Eigen::Vector2d theta = x.head<2>();
  const Eigen::Vector2d omega = x.tail<2>();
  const Eigen::Vector2d rhs = u - CoriolisMatrix(theta, omega) * omega - Gravity(theta);
  // M is 2x2 symmetric positive definite: its closed-form inverse is exact and cheap.
  const Eigen::Vector2d alpha = MassMatrix(theta).inverse() * rhs;
  State dx;
  dx << omega, alpha;
  return dx;
}

TwoLinkArm::Input TwoLinkArm::ClipInput(const Input& u) const {
  return Input(std::clamp(u[0], -options_.max_u1, options_.max_u1),
               std::clamp(u[1], -options_.max_u2, options_.max_u2));
}

TwoLinkArm::State TwoLinkArm::Step(const State& x, const Input& u) const {
  const Input held = ClipInput(u);
  State next = Rk4Integrate([this](const State& s, const Input& v) { return Derivative(s, v); }, x,
                            held, options_.sample_time, options_.substeps);
  next[0] = WrapAngle(next[0]);
  next[1] = WrapAngle(next[1]);
  return next;
}

double TwoLinkArm::Energy(const State& x) const {
  const Eigen::Vector2d theta = x.head<2>();
  const Eigen::Vector2d omega = x.tail<2>();
  const double kinetic = 0.5 * omega.dot(MassMatrix(theta) * omega);
  const double potential = g1_ * std::cos(theta[0]) + g2_ * std::cos(theta[0] + theta[1]);
  return kinetic + potential;
}

}  // namespace dynamem
