// Clips and tools shared by the BVH and glTF export tests. Not thread-safe
// (RunCommand spawns processes).
#ifndef PERSONA_TESTS_CORE_MOTION_EXPORT_TEST_CLIPS_H_
#define PERSONA_TESTS_CORE_MOTION_EXPORT_TEST_CLIPS_H_

#include <unistd.h>

#include <random>

#include "core/motion/motion_clip.h"
#include "tests/testing/subprocess.h"

namespace persona::testing {

// assimp's command-line tool (Debian assimp-utils): a second reader of the
// exported files, written by other people than our importer.
inline constexpr char kAssimp[] = "/usr/bin/assimp";
inline bool HaveAssimp() { return access(kAssimp, X_OK) == 0; }

// `frames` frames of independent random rotations (angles up to about
// 3.5 rad, so some wrap past pi) on every joint and a random root path.
inline motion::MotionClip RandomPoseClip(int frames, unsigned seed) {
  motion::MotionClip clip = motion::ZeroMotionClip(frames);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> angle(-2.0f, 2.0f);
  std::uniform_real_distribution<double> position(-1.0, 1.0);
  for (float& v : clip.poses) v = angle(rng);
  for (double& v : clip.trans) v = position(rng);
  return clip;
}

}  // namespace persona::testing

#endif  // PERSONA_TESTS_CORE_MOTION_EXPORT_TEST_CLIPS_H_
