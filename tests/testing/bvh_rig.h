// A small BVH rig for tests and fuzz seeds: Mixamo joint names, a T-pose in
// centimetres, y up, facing +z. Header-only so the fuzz build (which links
// no test library) can use it.
#ifndef PERSONA_TESTS_TESTING_BVH_RIG_H_
#define PERSONA_TESTS_TESTING_BVH_RIG_H_

#include <string>
#include <vector>

#include "absl/strings/str_cat.h"

namespace persona::testing {

// `frames` frames at 60 fps of every joint the SMPL-X retarget needs, with
// the 30 finger joints when `fingers`; the arms sway (frame-dependent
// rotations) so a style encoder sees motion.
inline std::string MinimalRigBvh(int frames, bool fingers) {
  struct Joint {
    std::string name;
    int depth;
    std::string offset;
  };
  std::vector<Joint> joints = {
      {"Hips", 0, "0 95 0"},       {"Spine", 1, "0 10 0"},      {"Spine1", 2, "0 10 0"},
      {"Spine2", 3, "0 10 0"},     {"Neck", 4, "0 20 0"},       {"Head", 5, "0 10 2"}};
  for (const char* side : {"Left", "Right"}) {
    const int sign = side[0] == 'L' ? 1 : -1;
    joints.push_back({absl::StrCat(side, "Shoulder"), 4, absl::StrCat(7 * sign, " 15 0")});
    joints.push_back({absl::StrCat(side, "Arm"), 5, absl::StrCat(10 * sign, " 0 0")});
    joints.push_back({absl::StrCat(side, "ForeArm"), 6, absl::StrCat(26 * sign, " 0 0")});
    joints.push_back({absl::StrCat(side, "Hand"), 7, absl::StrCat(26 * sign, " 0 0")});
    if (fingers) {
      const char* names[] = {"Thumb", "Index", "Middle", "Ring", "Pinky"};
      for (int f = 0; f < 5; ++f) {
        for (int k = 1; k <= 3; ++k) {
          joints.push_back({absl::StrCat(side, "Hand", names[f], k), 7 + k,
                            k == 1 ? absl::StrCat(8 * sign, " 0 ", 4 - 2 * f) : absl::StrCat(3 * sign, " 0 0")});
        }
      }
    }
  }
  for (const char* side : {"Left", "Right"}) {
    const int sign = side[0] == 'L' ? 1 : -1;
    joints.push_back({absl::StrCat(side, "UpLeg"), 1, absl::StrCat(9 * sign, " -8 0")});
    joints.push_back({absl::StrCat(side, "Leg"), 2, "0 -40 0"});
    joints.push_back({absl::StrCat(side, "Foot"), 3, "0 -40 0"});
  }
  std::string text = "HIERARCHY\n";
  int open = -1;
  for (const Joint& joint : joints) {
    for (; open >= joint.depth; --open) text += "}\n";
    absl::StrAppend(&text, joint.depth == 0 ? "ROOT " : "JOINT ", joint.name, "\n{\nOFFSET ", joint.offset,
                    joint.depth == 0 ? "\nCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n"
                                     : "\nCHANNELS 3 Zrotation Xrotation Yrotation\n");
    open = joint.depth;
  }
  for (; open >= 0; --open) text += "}\n";
  absl::StrAppend(&text, "MOTION\nFrames: ", frames, "\nFrame Time: 0.0166667\n");
  for (int frame = 0; frame < frames; ++frame) {
    absl::StrAppend(&text, "0 95 ", frame % 7, " ", frame % 11, " 0 0");
    for (size_t j = 1; j < joints.size(); ++j) {
      absl::StrAppend(&text, " ", static_cast<int>((frame * 7 + j * 3) % 50) - 25, " -3 ", j % 5);
    }
    text += "\n";
  }
  return text;
}

}  // namespace persona::testing

#endif  // PERSONA_TESTS_TESTING_BVH_RIG_H_
