#include "client/motion_output.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/motion/rotation.h"
#include "core/motion/smplx_layout.h"

namespace persona::client {
namespace {

// Writes `count` joints from `values` (3 or 6 per joint) as axis-angle.
absl::Status CopyJoints(const google::protobuf::RepeatedField<float>& values, int first_joint, int count,
                        int per_joint, const char* field, float* poses) {
  if (values.size() == 0) return absl::OkStatus();  // Omitted (no face).
  if (values.size() != count * per_joint) {
    return absl::DataLossError(absl::StrCat("frame field ", field, " has ", values.size(), " values, expected ",
                                            count * per_joint));
  }
  for (int j = 0; j < count; ++j) {
    float* out = poses + 3 * (first_joint + j);
    const float* in = values.data() + j * per_joint;
    if (per_joint == 6) {
      motion::Rot6dToAxisAngle(in, out);
    } else {
      std::copy_n(in, 3, out);
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status MotionOutput::Open(const std::string& jsonl_path) {
  if (jsonl_path.empty()) return absl::OkStatus();
  jsonl_ = std::make_unique<std::ofstream>(jsonl_path, std::ios::trunc);
  if (!*jsonl_) return absl::PermissionDeniedError(absl::StrCat(jsonl_path, ": cannot create"));
  return absl::OkStatus();
}

void MotionOutput::Start(const persona::v1::SessionStarted& started) {
  layout_ = started.layout();
  clip_ = motion::MotionClip();
  clip_.betas.assign(started.betas().begin(), started.betas().end());
  clip_.betas.resize(motion::kNumBetas, 0.0f);
  clip_.frame_rate_hz = static_cast<int>(started.frame_rate_hz());
}

absl::Status MotionOutput::Add(const persona::v1::MotionFrame& frame) {
  if (frame.index() != static_cast<uint64_t>(clip_.num_frames)) {
    return absl::DataLossError(absl::StrCat("frame index ", frame.index(), " arrived, expected ", clip_.num_frames));
  }
  const int per_joint = layout_.values_per_joint() == 6 ? 6 : 3;
  std::vector<float> poses(motion::kPoseDims, 0.0f);
  absl::Status status = CopyJoints(frame.global_orient(), 0, 1, per_joint, "global_orient", poses.data());
  if (status.ok()) status = CopyJoints(frame.body_pose(), 1, 21, per_joint, "body_pose", poses.data());
  if (status.ok()) status = CopyJoints(frame.jaw_pose(), motion::kJawJoint, 1, per_joint, "jaw_pose", poses.data());
  if (status.ok()) status = CopyJoints(frame.eye_pose(), motion::kLeftEyeJoint, 2, per_joint, "eye_pose", poses.data());
  if (status.ok()) status = CopyJoints(frame.hand_pose(), 25, 30, per_joint, "hand_pose", poses.data());
  if (!status.ok()) return status;
  if (frame.transl_size() != 3) return absl::DataLossError("frame transl must have 3 values");
  clip_.poses.insert(clip_.poses.end(), poses.begin(), poses.end());
  std::vector<float> expressions(motion::kNumExpressions, 0.0f);
  std::copy_n(frame.expressions().begin(), std::min<int>(frame.expressions_size(), motion::kNumExpressions),
              expressions.begin());
  clip_.expressions.insert(clip_.expressions.end(), expressions.begin(), expressions.end());
  for (float t : frame.transl()) clip_.trans.push_back(t);
  ++clip_.num_frames;
  if (jsonl_ != nullptr) {
    *jsonl_ << "{\"index\":" << frame.index() << ",\"time_code_seconds\":" << frame.time_code_seconds()
            << ",\"poses\":[" << absl::StrJoin(poses, ",") << "],\"expressions\":["
            << absl::StrJoin(expressions, ",") << "],\"transl\":[" << absl::StrJoin(frame.transl(), ",") << "]}\n";
  }
  return absl::OkStatus();
}

}  // namespace persona::client
