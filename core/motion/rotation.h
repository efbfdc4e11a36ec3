// Rotation conversions between axis-angle (3), 3x3 matrices (9, row-major)
// and the continuous 6-D representation (6), in pytorch3d's convention:
// rot6d = the first two ROWS of R, [R00 R01 R02 R10 R11 R12]; rot6d -> R by
// Gram-Schmidt (b1 = normalize(a1), b2 = normalize(a2 - (b1.a2) b1),
// b3 = b1 x b2, stacked as rows). Safe near angle 0 (series expansions) and
// near pi (matrix -> axis-angle goes through a Shepperd quaternion).
// Instantiated for float and double; pure functions, thread-safe. Input and
// output arrays must not overlap.
#ifndef PERSONA_CORE_MOTION_ROTATION_H_
#define PERSONA_CORE_MOTION_ROTATION_H_

namespace persona::motion {

// Rodrigues: the rotation by |axis_angle| radians about axis_angle's axis.
template <typename T>
void AxisAngleToMatrix(const T* axis_angle, T* matrix);

// The axis-angle of the rotation `matrix`, angle in [0, pi]. `matrix` should
// be orthonormal; small deviations are absorbed by the quaternion route.
template <typename T>
void MatrixToAxisAngle(const T* matrix, T* axis_angle);

template <typename T>
void MatrixToRot6d(const T* matrix, T* rot6d);

// Gram-Schmidt as pytorch3d. Unlike pytorch3d, degenerate input (a zero
// first row, or rows that are parallel) still yields a rotation: an
// arbitrary orthonormal completion instead of NaN or zeros.
template <typename T>
void Rot6dToMatrix(const T* rot6d, T* matrix);

template <typename T>
void AxisAngleToRot6d(const T* axis_angle, T* rot6d);

template <typename T>
void Rot6dToAxisAngle(const T* rot6d, T* axis_angle);

// The same rotation with its angle in [0, pi] (an angle theta > pi about k
// becomes 2 pi - theta about -k; whole turns are removed). At exactly pi,
// where k and -k are the same rotation, the largest axis component is made
// positive. Lets round trips compare axis-angles component-wise.
template <typename T>
void CanonicalAxisAngle(const T* axis_angle, T* canonical);

// Geodesic distance between two rotation matrices in radians, in [0, pi].
template <typename T>
T RotationAngleBetween(const T* matrix_a, const T* matrix_b);

}  // namespace persona::motion

#endif  // PERSONA_CORE_MOTION_ROTATION_H_
