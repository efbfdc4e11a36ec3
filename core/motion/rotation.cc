#include "core/motion/rotation.h"

#include <algorithm>
#include <cmath>

namespace persona::motion {
namespace {

// Below this angle the closed forms lose precision (1 - cos) and the
// Taylor series are exact to working precision.
template <typename T>
constexpr T SmallAngle() {
  return sizeof(T) == 4 ? T(1e-3) : T(1e-6);
}

template <typename T>
T Norm3(const T* v) {
  return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

template <typename T>
void Cross(const T* a, const T* b, T* out) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}

template <typename T>
constexpr T kPi = T(3.14159265358979323846);

}  // namespace

template <typename T>
void AxisAngleToMatrix(const T* aa, T* m) {
  const T theta2 = aa[0] * aa[0] + aa[1] * aa[1] + aa[2] * aa[2];
  const T theta = std::sqrt(theta2);
  // R = I + a K + b K^2 with K = skew(aa) (not normalised): a = sin(t)/t,
  // b = (1 - cos t)/t^2.
  T a, b;
  if (theta < SmallAngle<T>()) {
    a = T(1) - theta2 / T(6);
    b = T(0.5) - theta2 / T(24);
  } else {
    a = std::sin(theta) / theta;
    b = (T(1) - std::cos(theta)) / theta2;
  }
  const T x = aa[0], y = aa[1], z = aa[2];
  m[0] = T(1) - b * (y * y + z * z);
  m[1] = -a * z + b * x * y;
  m[2] = a * y + b * x * z;
  m[3] = a * z + b * x * y;
  m[4] = T(1) - b * (x * x + z * z);
  m[5] = -a * x + b * y * z;
  m[6] = -a * y + b * x * z;
  m[7] = a * x + b * y * z;
  m[8] = T(1) - b * (x * x + y * y);
}

template <typename T>
void MatrixToAxisAngle(const T* m, T* aa) {
  // Shepperd: divide by the largest of 4w^2, 4x^2, 4y^2, 4z^2, so no branch
  // divides by a small number (the failure of the trace formula near pi).
  T w, x, y, z;
  const T trace = m[0] + m[4] + m[8];
  if (trace > m[0] && trace > m[4] && trace > m[8]) {
    const T s = std::sqrt(std::max(T(0), T(1) + trace)) * T(2);
    w = s / T(4);
    x = (m[7] - m[5]) / s;
    y = (m[2] - m[6]) / s;
    z = (m[3] - m[1]) / s;
  } else if (m[0] >= m[4] && m[0] >= m[8]) {
    const T s = std::sqrt(std::max(T(0), T(1) + m[0] - m[4] - m[8])) * T(2);
    w = (m[7] - m[5]) / s;
    x = s / T(4);
    y = (m[1] + m[3]) / s;
    z = (m[2] + m[6]) / s;
  } else if (m[4] >= m[8]) {
    const T s = std::sqrt(std::max(T(0), T(1) + m[4] - m[0] - m[8])) * T(2);
    w = (m[2] - m[6]) / s;
    x = (m[1] + m[3]) / s;
    y = s / T(4);
    z = (m[5] + m[7]) / s;
  } else {
    const T s = std::sqrt(std::max(T(0), T(1) + m[8] - m[0] - m[4])) * T(2);
    w = (m[3] - m[1]) / s;
    x = (m[2] + m[6]) / s;
    y = (m[5] + m[7]) / s;
    z = s / T(4);
  }
  if (!(std::isfinite(w) && std::isfinite(x) && std::isfinite(y) && std::isfinite(z))) {
    aa[0] = aa[1] = aa[2] = T(0);  // Not a rotation (NaN input, zeros).
    return;
  }
  if (w < T(0)) {
    w = -w;
    x = -x;
    y = -y;
    z = -z;
  }
  const T n = std::sqrt(x * x + y * y + z * z);
  // angle = 2 atan2(n, w) is accurate at both ends; atan2(n, w) / n is
  // accurate for tiny n, only n == 0 needs the limit 1 / w.
  const T scale = n > T(0) ? T(2) * std::atan2(n, w) / n : T(2) / std::max(w, T(1e-30));
  aa[0] = x * scale;
  aa[1] = y * scale;
  aa[2] = z * scale;
}

template <typename T>
void MatrixToRot6d(const T* m, T* r) {
  for (int i = 0; i < 6; ++i) r[i] = m[i];
}

template <typename T>
void Rot6dToMatrix(const T* r, T* m) {
  constexpr T kEps = T(1e-12);
  T b1[3] = {r[0], r[1], r[2]};
  T n1 = Norm3(b1);
  if (!(n1 > kEps) || !std::isfinite(n1)) {
    b1[0] = T(1);
    b1[1] = T(0);
    b1[2] = T(0);
    n1 = T(1);
  }
  for (T& v : b1) v /= n1;
  const T dot = b1[0] * r[3] + b1[1] * r[4] + b1[2] * r[5];
  T b2[3] = {r[3] - dot * b1[0], r[4] - dot * b1[1], r[5] - dot * b1[2]};
  T n2 = Norm3(b2);
  if (!(n2 > kEps) || !std::isfinite(n2)) {
    // Any unit vector orthogonal to b1: cross it with the basis axis it is
    // least aligned with.
    T axis[3] = {T(0), T(0), T(0)};
    const T ax = std::abs(b1[0]), ay = std::abs(b1[1]), az = std::abs(b1[2]);
    axis[ax <= ay && ax <= az ? 0 : (ay <= az ? 1 : 2)] = T(1);
    Cross(b1, axis, b2);
    n2 = Norm3(b2);
  }
  for (T& v : b2) v /= n2;
  T b3[3];
  Cross(b1, b2, b3);
  for (int i = 0; i < 3; ++i) {
    m[i] = b1[i];
    m[3 + i] = b2[i];
    m[6 + i] = b3[i];
  }
}

template <typename T>
void AxisAngleToRot6d(const T* aa, T* r) {
  T m[9];
  AxisAngleToMatrix(aa, m);
  MatrixToRot6d(m, r);
}

template <typename T>
void Rot6dToAxisAngle(const T* r, T* aa) {
  T m[9];
  Rot6dToMatrix(r, m);
  MatrixToAxisAngle(m, aa);
}

template <typename T>
void CanonicalAxisAngle(const T* aa, T* out) {
  const T theta = Norm3(aa);
  if (!(theta > T(0)) || !std::isfinite(theta)) {
    for (int i = 0; i < 3; ++i) out[i] = aa[i];  // Zero, or not finite: unchanged.
    return;
  }
  T axis[3] = {aa[0] / theta, aa[1] / theta, aa[2] / theta};
  T angle = std::fmod(theta, T(2) * kPi<T>);
  if (angle > kPi<T>) {
    angle = T(2) * kPi<T> - angle;
    for (T& v : axis) v = -v;
  }
  if (std::abs(angle - kPi<T>) < SmallAngle<T>() * SmallAngle<T>()) {
    int largest = 0;
    for (int i = 1; i < 3; ++i) {
      if (std::abs(axis[i]) > std::abs(axis[largest])) largest = i;
    }
    if (axis[largest] < T(0)) {
      for (T& v : axis) v = -v;
    }
  }
  for (int i = 0; i < 3; ++i) out[i] = axis[i] * angle;
}

template <typename T>
T RotationAngleBetween(const T* a, const T* b) {
  // trace(A^T B) = 1 + 2 cos(angle); the axis-angle of A^T B is more
  // accurate near 0 than acos of the trace.
  T relative[9];
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      relative[3 * i + j] = a[i] * b[j] + a[3 + i] * b[3 + j] + a[6 + i] * b[6 + j];
    }
  }
  T aa[3];
  MatrixToAxisAngle(relative, aa);
  return Norm3(aa);
}

#define PERSONA_INSTANTIATE_ROTATIONS(T)                    \
  template void AxisAngleToMatrix<T>(const T*, T*);         \
  template void MatrixToAxisAngle<T>(const T*, T*);         \
  template void MatrixToRot6d<T>(const T*, T*);             \
  template void Rot6dToMatrix<T>(const T*, T*);             \
  template void AxisAngleToRot6d<T>(const T*, T*);          \
  template void Rot6dToAxisAngle<T>(const T*, T*);          \
  template void CanonicalAxisAngle<T>(const T*, T*);        \
  template T RotationAngleBetween<T>(const T*, const T*);

PERSONA_INSTANTIATE_ROTATIONS(float)
PERSONA_INSTANTIATE_ROTATIONS(double)
#undef PERSONA_INSTANTIATE_ROTATIONS

}  // namespace persona::motion
