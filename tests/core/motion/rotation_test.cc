#include "core/motion/rotation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace persona::motion {
namespace {

constexpr double kPi = 3.14159265358979323846;

template <typename T>
T MaxAbsDiff(const T* a, const T* b, int n) {
  T worst = 0;
  for (int i = 0; i < n; ++i) worst = std::max(worst, std::abs(a[i] - b[i]));
  return worst;
}

template <typename T>
void ExpectRotation(const T* m, T tolerance) {
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      T dot = 0;
      for (int k = 0; k < 3; ++k) dot += m[3 * i + k] * m[3 * j + k];
      EXPECT_NEAR(dot, i == j ? 1 : 0, tolerance);
    }
  }
  const T det = m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) +
                m[2] * (m[3] * m[7] - m[4] * m[6]);
  EXPECT_NEAR(det, 1, tolerance);
}

// Random axis, angle in [0, max_angle].
void RandomAxisAngle(std::mt19937& rng, double max_angle, double* aa) {
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform(0.0, max_angle);
  double axis[3] = {normal(rng), normal(rng), normal(rng)};
  const double n = std::sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
  const double angle = uniform(rng);
  for (int i = 0; i < 3; ++i) aa[i] = axis[i] / n * angle;
}

TEST(RotationTest, QuarterTurnAboutZHasTheExpectedMatrixAndRot6d) {
  const double aa[3] = {0, 0, kPi / 2};
  double m[9];
  AxisAngleToMatrix(aa, m);
  const double expected[9] = {0, -1, 0, 1, 0, 0, 0, 0, 1};
  EXPECT_LT(MaxAbsDiff(m, expected, 9), 1e-15);
  double r[6];
  MatrixToRot6d(m, r);
  const double first_two_rows[6] = {0, -1, 0, 1, 0, 0};  // pytorch3d: rows, not columns.
  EXPECT_LT(MaxAbsDiff(r, first_two_rows, 6), 1e-15);
}

TEST(RotationTest, Rot6dToMatrixIsPytorch3dGramSchmidt) {
  // a1 = (2, 0, 0), a2 = (1, 3, 0): b1 = x, b2 = y, b3 = z.
  const double r[6] = {2, 0, 0, 1, 3, 0};
  double m[9];
  Rot6dToMatrix(r, m);
  const double identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  EXPECT_LT(MaxAbsDiff(m, identity, 9), 1e-15);
  // A noisy rot6d of a real rotation maps back near that rotation.
  const double aa[3] = {0.3, -0.8, 0.5};
  double exact[9], noisy_r[6], back[9];
  AxisAngleToMatrix(aa, exact);
  MatrixToRot6d(exact, noisy_r);
  for (double& v : noisy_r) v *= 1.3;
  noisy_r[4] += 0.01;
  Rot6dToMatrix(noisy_r, back);
  ExpectRotation(back, 1e-12);
  EXPECT_LT(RotationAngleBetween(exact, back), 0.02);
}

TEST(RotationTest, RandomRoundTripsAreExactToWorkingPrecision) {
  std::mt19937 rng(7);
  double worst_double = 0;
  float worst_float = 0;
  for (int i = 0; i < 20000; ++i) {
    double aa[3], m[9], r[6], back[3];
    RandomAxisAngle(rng, kPi - 1e-3, aa);
    AxisAngleToRot6d(aa, r);
    Rot6dToAxisAngle(r, back);
    worst_double = std::max(worst_double, MaxAbsDiff(aa, back, 3));
    AxisAngleToMatrix(aa, m);
    ExpectRotation(m, 1e-12);
    const float aa_f[3] = {static_cast<float>(aa[0]), static_cast<float>(aa[1]), static_cast<float>(aa[2])};
    float r_f[6], back_f[3];
    AxisAngleToRot6d(aa_f, r_f);
    Rot6dToAxisAngle(r_f, back_f);
    worst_float = std::max(worst_float, MaxAbsDiff(aa_f, back_f, 3));
  }
  EXPECT_LT(worst_double, 1e-12);
  EXPECT_LT(worst_float, 2e-6f);
}

TEST(RotationTest, TinyAnglesKeepTheirDirectionAndSize) {
  for (double scale : {0.0, 1e-12, 1e-9, 1e-7, 1e-5, 1e-3}) {
    const double aa[3] = {scale, -2 * scale, 0.5 * scale};
    double m[9], back[3];
    AxisAngleToMatrix(aa, m);
    ExpectRotation(m, 1e-14);
    // First order: R = I + skew(aa).
    EXPECT_NEAR(m[7], aa[0], 1e-15 + scale * scale);  // Second-order terms remain.
    EXPECT_NEAR(m[2], aa[1], 1e-15 + scale * scale);
    MatrixToAxisAngle(m, back);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(back[i], aa[i], 1e-15 + 1e-9 * scale) << scale;
    const float aa_f[3] = {static_cast<float>(aa[0]), static_cast<float>(aa[1]), static_cast<float>(aa[2])};
    float m_f[9], back_f[3];
    AxisAngleToMatrix(aa_f, m_f);
    MatrixToAxisAngle(m_f, back_f);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(back_f[i], aa_f[i], 1e-7f) << scale;
  }
}

TEST(RotationTest, AnglesNearPiRoundTripAsRotations) {
  std::mt19937 rng(11);
  for (double delta : {1e-3, 1e-6, 1e-9, 0.0, -1e-9, -1e-6}) {
    for (int trial = 0; trial < 200; ++trial) {
      double aa[3];
      RandomAxisAngle(rng, 1.0, aa);
      const double n = std::sqrt(aa[0] * aa[0] + aa[1] * aa[1] + aa[2] * aa[2]);
      for (double& v : aa) v *= (kPi - delta) / n;
      double m[9], back[3], m_back[9];
      AxisAngleToMatrix(aa, m);
      MatrixToAxisAngle(m, back);
      AxisAngleToMatrix(back, m_back);
      EXPECT_LT(RotationAngleBetween(m, m_back), 1e-7) << delta;
      const double angle = std::sqrt(back[0] * back[0] + back[1] * back[1] + back[2] * back[2]);
      EXPECT_LE(angle, kPi + 1e-12);
      if (delta > 1e-7) {
        double canonical[3];
        CanonicalAxisAngle(aa, canonical);
        EXPECT_LT(MaxAbsDiff(canonical, back, 3), 1e-6) << delta;
      }
    }
  }
}

TEST(RotationTest, CanonicalAxisAngleFoldsAnglesIntoZeroToPi) {
  double out[3];
  const double three_quarters[3] = {0, 0, 1.5 * kPi};
  CanonicalAxisAngle(three_quarters, out);
  EXPECT_NEAR(out[2], -0.5 * kPi, 1e-12);
  const double over_full_turn[3] = {2 * kPi + 0.1, 0, 0};
  CanonicalAxisAngle(over_full_turn, out);
  EXPECT_NEAR(out[0], 0.1, 1e-12);
  const double minus_pi_x[3] = {-kPi, 0, 0};  // Same rotation as +pi about x.
  CanonicalAxisAngle(minus_pi_x, out);
  EXPECT_NEAR(out[0], kPi, 1e-12);
  const double zero[3] = {0, 0, 0};
  CanonicalAxisAngle(zero, out);
  EXPECT_EQ(out[0], 0);
  // Every canonical form is the same rotation as its input.
  std::mt19937 rng(3);
  for (int i = 0; i < 1000; ++i) {
    double aa[3], m_a[9], m_b[9];
    RandomAxisAngle(rng, 20.0, aa);
    CanonicalAxisAngle(aa, out);
    AxisAngleToMatrix(aa, m_a);
    AxisAngleToMatrix(out, m_b);
    EXPECT_LT(RotationAngleBetween(m_a, m_b), 1e-9);
    EXPECT_LE(std::sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2]), kPi + 1e-12);
  }
}

TEST(RotationTest, DegenerateRot6dStillGivesARotation) {
  const double cases[][6] = {{0, 0, 0, 0, 0, 0}, {1, 0, 0, 2, 0, 0}, {0, 0, 1e-20, 0, 1, 0}, {0, 3, 0, 0, -1, 0}};
  for (const auto& r : cases) {
    double m[9];
    Rot6dToMatrix(r, m);
    ExpectRotation(m, 1e-12);
  }
  const double nan_r[6] = {NAN, 0, 0, 0, 1, 0};
  double aa[3];
  Rot6dToAxisAngle(nan_r, aa);
  for (double v : aa) EXPECT_TRUE(std::isfinite(v));
}

TEST(RotationTest, MatrixToAxisAngleHandlesEveryShepperdBranch) {
  // Rotations by 2.5 rad about x, y and z exercise the x/y/z-dominant
  // branches; a small one the trace branch.
  const double cases[][3] = {{2.5, 0.1, -0.2}, {0.1, 2.5, 0.3}, {-0.2, 0.3, 2.5}, {0.1, 0.2, 0.3}};
  for (const auto& aa : cases) {
    double m[9], back[3];
    AxisAngleToMatrix(aa, m);
    MatrixToAxisAngle(m, back);
    EXPECT_LT(MaxAbsDiff(aa, back, 3), 1e-13);
  }
}

}  // namespace
}  // namespace persona::motion
