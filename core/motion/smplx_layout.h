// The SMPL-X / BEAT2 pose layout and PersonaGest's body-part split.
//
// BEAT2 stores 55 joints as axis-angle (165 values per frame) in the order of
// EMAGE's `beat_smplx_joints` (docs/data.md). PersonaGest models four parts:
// upper (13 joints), hands (30), lower (9 joints + 3 translation features)
// and face (jaw + 100 FLAME expressions). Each frame becomes one 421-d
// feature vector laid out upper | hands | lower | face. Everything here is a
// constexpr table or function: thread-safe, no initialisation.
#ifndef PERSONA_CORE_MOTION_SMPLX_LAYOUT_H_
#define PERSONA_CORE_MOTION_SMPLX_LAYOUT_H_

#include "absl/types/span.h"

namespace persona::motion {

inline constexpr int kNumJoints = 55;
inline constexpr int kPoseDims = 3 * kNumJoints;  // 165
inline constexpr int kNumExpressions = 100;
inline constexpr int kNumBetas = 300;
inline constexpr int kFrameRateHz = 30;
inline constexpr int kRot6dDims = 6;

// Offsets into the 165-d axis-angle pose vector.
inline constexpr int kGlobalOrientOffset = 0;
inline constexpr int kBodyPoseOffset = 3;  // 21 body joints.
inline constexpr int kJawOffset = 66;
inline constexpr int kLeftEyeOffset = 69;
inline constexpr int kRightEyeOffset = 72;
inline constexpr int kLeftHandOffset = 75;   // 15 joints.
inline constexpr int kRightHandOffset = 120;  // 15 joints.

inline constexpr int kJawJoint = 22;
inline constexpr int kLeftEyeJoint = 23;
inline constexpr int kRightEyeJoint = 24;

enum class BodyPart { kUpper = 0, kHands = 1, kLower = 2, kFace = 3 };
inline constexpr int kNumBodyParts = 4;
inline constexpr BodyPart kAllBodyParts[kNumBodyParts] = {BodyPart::kUpper, BodyPart::kHands,
                                                          BodyPart::kLower, BodyPart::kFace};

inline constexpr int kUpperDims = 13 * kRot6dDims;           // 78
inline constexpr int kHandsDims = 30 * kRot6dDims;           // 180
inline constexpr int kLowerRot6dDims = 9 * kRot6dDims;       // 54
inline constexpr int kLowerDims = kLowerRot6dDims + 3;       // 57
inline constexpr int kFaceDims = kRot6dDims + kNumExpressions;  // 106
inline constexpr int kFrameFeatureDims = kUpperDims + kHandsDims + kLowerDims + kFaceDims;  // 421

// Offsets inside the 421-d frame feature vector.
inline constexpr int kUpperOffset = 0;
inline constexpr int kHandsOffset = kUpperOffset + kUpperDims;    // 78
inline constexpr int kLowerOffset = kHandsOffset + kHandsDims;    // 258
inline constexpr int kFaceOffset = kLowerOffset + kLowerDims;     // 315
// Lower part: 54 rot6d dims, then [dx, y, dz] (x/z frame deltas in metres,
// y the absolute height in metres).
inline constexpr int kTranslationFeatureOffset = kLowerOffset + kLowerRot6dDims;  // 312
// Face part: jaw rot6d (6), then the 100 expressions.
inline constexpr int kJawFeatureOffset = kFaceOffset;                       // 315
inline constexpr int kExpressionFeatureOffset = kFaceOffset + kRot6dDims;  // 321

namespace smplx_internal {

// EMAGE data_tools.py joints_list["beat_smplx_joints"].
inline constexpr const char* kJointNames[kNumJoints] = {
    "pelvis",        "left_hip",       "right_hip",      "spine1",          "left_knee",
    "right_knee",    "spine2",         "left_ankle",     "right_ankle",     "spine3",
    "left_foot",     "right_foot",     "neck",           "left_collar",     "right_collar",
    "head",          "left_shoulder",  "right_shoulder", "left_elbow",      "right_elbow",
    "left_wrist",    "right_wrist",    "jaw",            "left_eye_smplhf", "right_eye_smplhf",
    "left_index1",   "left_index2",    "left_index3",    "left_middle1",    "left_middle2",
    "left_middle3",  "left_pinky1",    "left_pinky2",    "left_pinky3",     "left_ring1",
    "left_ring2",    "left_ring3",     "left_thumb1",    "left_thumb2",     "left_thumb3",
    "right_index1",  "right_index2",   "right_index3",   "right_middle1",   "right_middle2",
    "right_middle3", "right_pinky1",   "right_pinky2",   "right_pinky3",    "right_ring1",
    "right_ring2",   "right_ring3",    "right_thumb1",   "right_thumb2",    "right_thumb3",
};

// The SMPL-X kinematic tree (the model's kintree_table) for these joints.
inline constexpr int kJointParents[kNumJoints] = {
    -1, 0,  0,  0,  1,  2,  3,  4,  5,  6,  7,  8,  9,  9,  9,  12, 13, 14, 16,
    17, 18, 19, 15, 15, 15, 20, 25, 26, 20, 28, 29, 20, 31, 32, 20, 34, 35, 20,
    37, 38, 21, 40, 41, 21, 43, 44, 21, 46, 47, 21, 49, 50, 21, 52, 53,
};

inline constexpr int kUpperJoints[] = {3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21};
inline constexpr int kHandJoints[] = {25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38, 39,
                                      40, 41, 42, 43, 44, 45, 46, 47, 48, 49, 50, 51, 52, 53, 54};
inline constexpr int kLowerJoints[] = {0, 1, 2, 4, 5, 7, 8, 10, 11};
inline constexpr int kFaceJoints[] = {kJawJoint};

struct JointFeatureOffsetTable {
  int offset[kNumJoints];
};

constexpr JointFeatureOffsetTable MakeJointFeatureOffsets() {
  JointFeatureOffsetTable table{};
  for (int& offset : table.offset) offset = -1;
  int k = 0;
  for (int joint : kUpperJoints) table.offset[joint] = kUpperOffset + kRot6dDims * k++;
  k = 0;
  for (int joint : kHandJoints) table.offset[joint] = kHandsOffset + kRot6dDims * k++;
  k = 0;
  for (int joint : kLowerJoints) table.offset[joint] = kLowerOffset + kRot6dDims * k++;
  table.offset[kJawJoint] = kJawFeatureOffset;
  return table;
}
inline constexpr JointFeatureOffsetTable kJointFeatureOffsets = MakeJointFeatureOffsets();

static_assert(sizeof(kUpperJoints) / sizeof(int) * kRot6dDims == kUpperDims);
static_assert(sizeof(kHandJoints) / sizeof(int) * kRot6dDims == kHandsDims);
static_assert(sizeof(kLowerJoints) / sizeof(int) * kRot6dDims == kLowerRot6dDims);
static_assert(kFrameFeatureDims == 421);

}  // namespace smplx_internal

// Name of joint `joint` ("pelvis", "left_index1"...), "" when out of range.
constexpr const char* JointName(int joint) {
  return joint >= 0 && joint < kNumJoints ? smplx_internal::kJointNames[joint] : "";
}

// Parent in the SMPL-X kinematic tree, -1 for the pelvis (and out of
// range). Parents precede their children.
constexpr int JointParent(int joint) {
  return joint >= 0 && joint < kNumJoints ? smplx_internal::kJointParents[joint] : -1;
}

// "upper", "hands", "lower", "face".
constexpr const char* BodyPartName(BodyPart part) {
  constexpr const char* kNames[kNumBodyParts] = {"upper", "hands", "lower", "face"};
  const int index = static_cast<int>(part);
  return index >= 0 && index < kNumBodyParts ? kNames[index] : "";
}

// The joints whose rot6d the part holds, in feature order. Face holds [22]
// (the jaw); the eyes (23, 24) belong to no part.
constexpr absl::Span<const int> PartJoints(BodyPart part) {
  switch (part) {
    case BodyPart::kUpper:
      return smplx_internal::kUpperJoints;
    case BodyPart::kHands:
      return smplx_internal::kHandJoints;
    case BodyPart::kLower:
      return smplx_internal::kLowerJoints;
    case BodyPart::kFace:
      return smplx_internal::kFaceJoints;
  }
  return {};
}

// Dimensions of `part` (78, 180, 57, 106).
constexpr int PartDims(BodyPart part) {
  constexpr int kDims[kNumBodyParts] = {kUpperDims, kHandsDims, kLowerDims, kFaceDims};
  const int index = static_cast<int>(part);
  return index >= 0 && index < kNumBodyParts ? kDims[index] : 0;
}

// Offset of `part` in the 421-d frame feature vector (0, 78, 258, 315).
constexpr int PartOffset(BodyPart part) {
  constexpr int kOffsets[kNumBodyParts] = {kUpperOffset, kHandsOffset, kLowerOffset, kFaceOffset};
  const int index = static_cast<int>(part);
  return index >= 0 && index < kNumBodyParts ? kOffsets[index] : 0;
}

// Where joint `joint`'s rot6d lives in the 421-d frame vector, or -1 for
// the eyes (modelled by no part) and out-of-range joints.
constexpr int JointFeatureOffset(int joint) {
  return joint >= 0 && joint < kNumJoints ? smplx_internal::kJointFeatureOffsets.offset[joint] : -1;
}

}  // namespace persona::motion

#endif  // PERSONA_CORE_MOTION_SMPLX_LAYOUT_H_
