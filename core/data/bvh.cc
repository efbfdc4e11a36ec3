#include "core/data/bvh.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <optional>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/motion/rotation.h"
#include "core/motion/skeleton.h"
#include "core/util/file_io.h"
#include "core/util/status_macros.h"

namespace persona::data {
namespace {

// ---------------------------------------------------------------- parsing

// Whitespace-separated tokens with the line each starts on.
class TokenReader {
 public:
  TokenReader(absl::string_view text, absl::string_view name) : text_(text), name_(name) {}

  // The next token, or empty at the end of the text.
  absl::string_view Next() {
    SkipSpace();
    token_line_ = line_;
    const size_t start = pos_;
    while (pos_ < text_.size() && !IsSpace(text_[pos_])) ++pos_;
    return text_.substr(start, pos_ - start);
  }

  absl::string_view Peek() {
    const size_t pos = pos_;
    const int line = line_;
    absl::string_view token = Next();
    pos_ = pos;
    line_ = line;
    return token;
  }

  // An error at the line of the last token read.
  absl::Status Error(absl::string_view what) const {
    return absl::InvalidArgumentError(absl::StrCat(name_, ":", token_line_, ": ", what));
  }

  absl::Status Expect(absl::string_view expected, absl::string_view context) {
    absl::string_view token = Next();
    if (token != expected) {
      return Error(absl::StrCat("expected '", expected, "' ", context, ", got ", Quoted(token)));
    }
    return absl::OkStatus();
  }

  absl::StatusOr<double> Number(absl::string_view what) {
    double value = 0;
    if (!NextNumber(&value)) return NumberError(what);
    return value;
  }

  // The fast path for the motion values: no error text unless needed.
  bool NextNumber(double* value) {
    last_token_ = Next();
    return absl::SimpleAtod(last_token_, value) && std::isfinite(*value);
  }
  absl::Status NumberError(absl::string_view what) const {
    return Error(absl::StrCat("expected a finite number for ", what, ", got ", Quoted(last_token_)));
  }

  absl::StatusOr<int64_t> Integer(absl::string_view what) {
    absl::string_view token = Next();
    int64_t value = 0;
    if (!absl::SimpleAtoi(token, &value)) {
      return Error(absl::StrCat("expected an integer for ", what, ", got ", Quoted(token)));
    }
    return value;
  }

  static std::string Quoted(absl::string_view token) {
    if (token.empty()) return "the end of the file";
    return absl::StrCat("'", token.substr(0, 40), token.size() > 40 ? "...'" : "'");
  }

 private:
  static bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v'; }

  void SkipSpace() {
    while (pos_ < text_.size() && IsSpace(text_[pos_])) {
      if (text_[pos_] == '\n') ++line_;
      ++pos_;
    }
  }

  absl::string_view text_;
  absl::string_view name_;
  absl::string_view last_token_;
  size_t pos_ = 0;
  int line_ = 1;
  int token_line_ = 1;
};

std::optional<BvhChannel> ChannelNamed(absl::string_view token) {
  static constexpr std::pair<const char*, BvhChannel> kNames[] = {
      {"xposition", BvhChannel::kXposition}, {"yposition", BvhChannel::kYposition},
      {"zposition", BvhChannel::kZposition}, {"xrotation", BvhChannel::kXrotation},
      {"yrotation", BvhChannel::kYrotation}, {"zrotation", BvhChannel::kZrotation}};
  const std::string lower = absl::AsciiStrToLower(token);
  for (const auto& [channel_name, channel] : kNames) {
    if (lower == channel_name) return channel;
  }
  return std::nullopt;
}

class HierarchyParser {
 public:
  HierarchyParser(TokenReader* reader, const BvhLimits& limits, BvhMotion* motion)
      : reader_(*reader), limits_(limits), motion_(*motion) {}

  // Parses "<name> { OFFSET ... [CHANNELS ...] (JOINT ... | End Site {...})* }"
  // after ROOT or JOINT, iteratively so nesting depth cannot exhaust the stack.
  absl::Status ParseTree() {
    PERSONA_RETURN_IF_ERROR(BeginJoint(-1));
    std::vector<int> open{0};  // Joints whose '}' is still to come.
    while (!open.empty()) {
      absl::string_view token = reader_.Next();
      if (token == "}") {
        open.pop_back();
      } else if (token == "JOINT") {
        PERSONA_RETURN_IF_ERROR(BeginJoint(open.back()));
        open.push_back(static_cast<int>(motion_.joints.size()) - 1);
      } else if (token == "End") {
        PERSONA_RETURN_IF_ERROR(reader_.Expect("Site", "after 'End'"));
        PERSONA_RETURN_IF_ERROR(reader_.Expect("{", "after 'End Site'"));
        PERSONA_RETURN_IF_ERROR(reader_.Expect("OFFSET", "in an End Site"));
        for (int k = 0; k < 3; ++k) PERSONA_RETURN_IF_ERROR(reader_.Number("an End Site offset").status());
        PERSONA_RETURN_IF_ERROR(reader_.Expect("}", "closing an End Site"));
      } else {
        return reader_.Error(absl::StrCat("expected JOINT, End Site or '}' in joint '",
                                          motion_.joints[open.back()].name, "', got ",
                                          TokenReader::Quoted(token)));
      }
    }
    return absl::OkStatus();
  }

 private:
  absl::Status BeginJoint(int parent) {
    absl::string_view joint_name = reader_.Next();
    if (joint_name.empty() || joint_name == "{") return reader_.Error("a joint without a name");
    if (static_cast<int>(motion_.joints.size()) >= limits_.max_joints) {
      return reader_.Error(absl::StrCat("more than ", limits_.max_joints, " joints"));
    }
    if (!names_.emplace(std::string(joint_name), motion_.joints.size()).second) {
      return reader_.Error(absl::StrCat("joint name '", joint_name, "' is used twice"));
    }
    BvhJoint joint;
    joint.name = std::string(joint_name);
    joint.parent = parent;
    PERSONA_RETURN_IF_ERROR(reader_.Expect("{", absl::StrCat("after joint '", joint_name, "'")));
    PERSONA_RETURN_IF_ERROR(reader_.Expect("OFFSET", absl::StrCat("first in joint '", joint_name, "'")));
    for (int k = 0; k < 3; ++k) {
      PERSONA_ASSIGN_OR_RETURN(joint.offset[k], reader_.Number(absl::StrCat("the offset of joint '", joint_name, "'")));
    }
    if (reader_.Peek() == "CHANNELS") {
      reader_.Next();
      PERSONA_ASSIGN_OR_RETURN(const int64_t count, reader_.Integer("the channel count"));
      if (count < 0 || count > 6) {
        return reader_.Error(absl::StrCat("joint '", joint_name, "' declares ", count, " channels; allowed 0..6"));
      }
      for (int64_t c = 0; c < count; ++c) {
        absl::string_view token = reader_.Next();
        std::optional<BvhChannel> channel = ChannelNamed(token);
        if (!channel) {
          return reader_.Error(absl::StrCat("unknown channel ", TokenReader::Quoted(token), " in joint '",
                                            joint_name, "' (expected X/Y/Z position or rotation)"));
        }
        if (std::find(joint.channels.begin(), joint.channels.end(), *channel) != joint.channels.end()) {
          return reader_.Error(absl::StrCat("channel '", token, "' twice in joint '", joint_name, "'"));
        }
        joint.channels.push_back(*channel);
      }
    }
    joint.first_channel = motion_.channels_per_frame;
    motion_.channels_per_frame += static_cast<int>(joint.channels.size());
    motion_.joints.push_back(std::move(joint));
    return absl::OkStatus();
  }

  TokenReader& reader_;
  const BvhLimits& limits_;
  BvhMotion& motion_;
  absl::flat_hash_map<std::string, size_t> names_;
};

absl::Status ParseMotionSection(TokenReader& reader, const BvhLimits& limits, BvhMotion* motion) {
  PERSONA_RETURN_IF_ERROR(reader.Expect("MOTION", "after the hierarchy"));
  PERSONA_RETURN_IF_ERROR(reader.Expect("Frames:", "after MOTION"));
  PERSONA_ASSIGN_OR_RETURN(const int64_t frames, reader.Integer("Frames"));
  if (frames < 1 || frames > limits.max_frames) {
    return reader.Error(absl::StrCat("Frames is ", frames, "; allowed 1..", limits.max_frames));
  }
  PERSONA_RETURN_IF_ERROR(reader.Expect("Frame", "after the frame count"));
  PERSONA_RETURN_IF_ERROR(reader.Expect("Time:", "after 'Frame'"));
  PERSONA_ASSIGN_OR_RETURN(motion->frame_time_seconds, reader.Number("Frame Time"));
  if (motion->frame_time_seconds < 1.0 / 1000 || motion->frame_time_seconds > 1.0) {
    return reader.Error(absl::StrCat("Frame Time is ", motion->frame_time_seconds, " s; allowed 0.001..1"));
  }
  motion->num_frames = static_cast<int>(frames);
  const int64_t count = frames * motion->channels_per_frame;
  motion->values.reserve(count);
  for (int64_t i = 0; i < count; ++i) {
    double value = 0;
    if (!reader.NextNumber(&value)) {
      return reader.NumberError(absl::StrCat("frame ", i / motion->channels_per_frame, " (of ", frames, ", ",
                                             motion->channels_per_frame, " values each)"));
    }
    motion->values.push_back(static_cast<float>(value));
  }
  if (absl::string_view extra = reader.Next(); !extra.empty()) {
    return reader.Error(absl::StrCat("more values than Frames (", frames, ") x ", motion->channels_per_frame,
                                     " channels, starting with ", TokenReader::Quoted(extra)));
  }
  return absl::OkStatus();
}

// ------------------------------------------------------------ retargeting

using Mat3 = std::array<double, 9>;
using Vec3 = std::array<double, 3>;

constexpr Mat3 kIdentity = {1, 0, 0, 0, 1, 0, 0, 0, 1};

Mat3 Mul(const Mat3& a, const Mat3& b) {
  Mat3 c{};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      for (int k = 0; k < 3; ++k) c[i * 3 + j] += a[i * 3 + k] * b[k * 3 + j];
    }
  }
  return c;
}

Mat3 Transposed(const Mat3& a) { return {a[0], a[3], a[6], a[1], a[4], a[7], a[2], a[5], a[8]}; }

Vec3 Apply(const Mat3& a, const Vec3& v) {
  return {a[0] * v[0] + a[1] * v[1] + a[2] * v[2], a[3] * v[0] + a[4] * v[1] + a[5] * v[2],
          a[6] * v[0] + a[7] * v[1] + a[8] * v[2]};
}

Vec3 Sub(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec3 Add(const Vec3& a, const Vec3& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
Vec3 Scaled(const Vec3& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }
double Dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
double Norm(const Vec3& a) { return std::sqrt(Dot(a, a)); }
Vec3 Cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

Mat3 AxisAngleMatrix(const Vec3& axis_angle) {
  Mat3 m;
  motion::AxisAngleToMatrix(axis_angle.data(), m.data());
  return m;
}

Vec3 MatrixAxisAngle(const Mat3& m) {
  Vec3 v;
  motion::MatrixToAxisAngle(m.data(), v.data());
  return v;
}

// The smallest rotation taking unit direction `from` onto unit direction `to`.
Mat3 RotationBetween(const Vec3& from, const Vec3& to) {
  const Vec3 axis = Cross(from, to);
  const double sine = Norm(axis), cosine = Dot(from, to);
  if (sine < 1e-9) {
    if (cosine > 0) return kIdentity;
    // Opposite: half a turn about any axis perpendicular to `from`.
    Vec3 perpendicular = Cross(from, std::abs(from[0]) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0});
    return AxisAngleMatrix(Scaled(perpendicular, M_PI / Norm(perpendicular)));
  }
  return AxisAngleMatrix(Scaled(axis, std::atan2(sine, cosine) / sine));
}

// The rig names each SMPL-X joint may have, normalised (lower case, no '_'
// or ' ', namespace before ':' dropped), in order of preference. Spine
// joints prefer the rig's joint at the same height (ZEGGS has four spine
// joints, Mixamo three).
struct JointNames {
  const char* smplx;
  std::vector<const char*> rig;
};

const std::vector<JointNames>& MappingTable() {
  static const auto* table = new std::vector<JointNames>{
      {"pelvis", {"hips", "pelvis", "hip", "root"}},
      {"left_hip", {"leftupleg", "leftthigh", "lthigh", "lefthip", "lhip", "leftupperleg"}},
      {"right_hip", {"rightupleg", "rightthigh", "rthigh", "righthip", "rhip", "rightupperleg"}},
      {"spine1", {"spine", "spine1", "abdomen", "lowerback"}},
      {"left_knee", {"leftleg", "leftshin", "lshin", "leftknee", "lknee", "leftlowerleg"}},
      {"right_knee", {"rightleg", "rightshin", "rshin", "rightknee", "rknee", "rightlowerleg"}},
      {"spine2", {"spine1", "spine2", "chest"}},
      {"left_ankle", {"leftfoot", "lfoot", "leftankle", "lankle"}},
      {"right_ankle", {"rightfoot", "rfoot", "rightankle", "rankle"}},
      {"spine3", {"spine3", "spine2", "upperchest", "chest2"}},
      {"left_foot", {"lefttoebase", "lefttoe", "ltoe", "lefttoes"}},
      {"right_foot", {"righttoebase", "righttoe", "rtoe", "righttoes"}},
      {"neck", {"neck", "neck1"}},
      {"left_collar", {"leftshoulder", "leftcollar", "lcollar", "leftclavicle", "lclavicle"}},
      {"right_collar", {"rightshoulder", "rightcollar", "rcollar", "rightclavicle", "rclavicle"}},
      {"head", {"head"}},
      {"left_shoulder", {"leftarm", "leftupperarm", "luparm", "lshldr"}},
      {"right_shoulder", {"rightarm", "rightupperarm", "ruparm", "rshldr"}},
      {"left_elbow", {"leftforearm", "leftlowerarm", "lforearm", "lelbow"}},
      {"right_elbow", {"rightforearm", "rightlowerarm", "rforearm", "relbow"}},
      {"left_wrist", {"lefthand", "leftwrist", "lhand", "lwrist"}},
      {"right_wrist", {"righthand", "rightwrist", "rhand", "rwrist"}},
      {"left_index1", {"lefthandindex1", "leftindex1"}},
      {"left_index2", {"lefthandindex2", "leftindex2"}},
      {"left_index3", {"lefthandindex3", "leftindex3"}},
      {"left_middle1", {"lefthandmiddle1", "leftmiddle1"}},
      {"left_middle2", {"lefthandmiddle2", "leftmiddle2"}},
      {"left_middle3", {"lefthandmiddle3", "leftmiddle3"}},
      {"left_pinky1", {"lefthandpinky1", "leftpinky1", "lefthandlittle1"}},
      {"left_pinky2", {"lefthandpinky2", "leftpinky2", "lefthandlittle2"}},
      {"left_pinky3", {"lefthandpinky3", "leftpinky3", "lefthandlittle3"}},
      {"left_ring1", {"lefthandring1", "leftring1"}},
      {"left_ring2", {"lefthandring2", "leftring2"}},
      {"left_ring3", {"lefthandring3", "leftring3"}},
      {"left_thumb1", {"lefthandthumb1", "leftthumb1"}},
      {"left_thumb2", {"lefthandthumb2", "leftthumb2"}},
      {"left_thumb3", {"lefthandthumb3", "leftthumb3"}},
      {"right_index1", {"righthandindex1", "rightindex1"}},
      {"right_index2", {"righthandindex2", "rightindex2"}},
      {"right_index3", {"righthandindex3", "rightindex3"}},
      {"right_middle1", {"righthandmiddle1", "rightmiddle1"}},
      {"right_middle2", {"righthandmiddle2", "rightmiddle2"}},
      {"right_middle3", {"righthandmiddle3", "rightmiddle3"}},
      {"right_pinky1", {"righthandpinky1", "rightpinky1", "righthandlittle1"}},
      {"right_pinky2", {"righthandpinky2", "rightpinky2", "righthandlittle2"}},
      {"right_pinky3", {"righthandpinky3", "rightpinky3", "righthandlittle3"}},
      {"right_ring1", {"righthandring1", "rightring1"}},
      {"right_ring2", {"righthandring2", "rightring2"}},
      {"right_ring3", {"righthandring3", "rightring3"}},
      {"right_thumb1", {"righthandthumb1", "rightthumb1"}},
      {"right_thumb2", {"righthandthumb2", "rightthumb2"}},
      {"right_thumb3", {"righthandthumb3", "rightthumb3"}},
  };
  return *table;
}

// SMPL-X joints with no rig counterpart to look for: their rotations rest.
bool AlwaysRests(int smplx_joint) {
  return smplx_joint == motion::kJawJoint || smplx_joint == motion::kLeftEyeJoint ||
         smplx_joint == motion::kRightEyeJoint;
}

// SMPL-X joints a rig may lack: spine joints and collars (their rotation
// folds into the next mapped joint, whose world rotation stays right), the
// toes and the fingers (they rest). The others carry the body.
bool Optional(int smplx_joint) {
  switch (smplx_joint) {
    case 3: case 6: case 9:  // spine1..3
    case 10: case 11:        // toes
    case 13: case 14:        // collars
      return true;
    default:
      return smplx_joint >= 25;
  }
}

// The child whose direction gives each SMPL-X joint's bone for the rest-pose
// alignment; -1 where the joint ends a chain (it keeps its parent's).
constexpr int kBoneChild[] = {
    3,  4,  5,  6,  7,  8,  9,  10, 11, 12, -1, -1, 15, 16, 17, -1, 18, 19, 20, 21, 28, 43, -1, -1, -1, 26, 27, -1,
    29, 30, -1, 32, 33, -1, 35, 36, -1, 38, 39, -1, 41, 42, -1, 44, 45, -1, 47, 48, -1, 50, 51, -1, 53, 54, -1};

static_assert(sizeof(kBoneChild) / sizeof(kBoneChild[0]) == motion::kNumJoints);

std::string NormalisedName(absl::string_view name) {
  if (size_t colon = name.rfind(':'); colon != absl::string_view::npos) name.remove_prefix(colon + 1);
  std::string out;
  for (char c : name) {
    if (c != '_' && c != ' ' && c != '-') out.push_back(absl::ascii_tolower(static_cast<unsigned char>(c)));
  }
  return out;
}

// Per rig joint and frame: world rotation and position (rig frame and units).
struct RigPose {
  std::vector<Mat3> rotation;
  std::vector<Vec3> position;
};

RigPose RigForwardKinematics(const BvhMotion& bvh, int frame) {
  const size_t n = bvh.joints.size();
  RigPose pose{std::vector<Mat3>(n), std::vector<Vec3>(n)};
  for (size_t j = 0; j < n; ++j) {
    const BvhJoint& joint = bvh.joints[j];
    Mat3 local = kIdentity;
    Vec3 translation = joint.offset;  // The rest pose (frame -1) has no channel values.
    bool has_position = false;
    for (size_t c = 0; frame >= 0 && c < joint.channels.size(); ++c) {
      const double value = bvh.values[static_cast<size_t>(frame) * bvh.channels_per_frame + joint.first_channel + c];
      const int axis = static_cast<int>(joint.channels[c]) % 3;
      if (joint.channels[c] <= BvhChannel::kZposition) {
        // Position channels replace the offset (the usual reading of BVH).
        if (!has_position) translation = {0, 0, 0};
        has_position = true;
        translation[axis] = value;
      } else {
        Vec3 axis_angle{0, 0, 0};
        axis_angle[axis] = value * M_PI / 180.0;
        local = Mul(local, AxisAngleMatrix(axis_angle));
      }
    }
    if (joint.parent < 0) {
      pose.rotation[j] = local;
      pose.position[j] = translation;
    } else {
      pose.rotation[j] = Mul(pose.rotation[joint.parent], local);
      pose.position[j] = Add(pose.position[joint.parent], Apply(pose.rotation[joint.parent], translation));
    }
  }
  return pose;
}

// Slerps the local rotations and lerps the translation of `clip` (recorded
// every `source_frame_seconds`) onto the 30 fps grid.
motion::MotionClip ResampledTo30Fps(const motion::MotionClip& clip, double source_frame_seconds) {
  using namespace motion;  // NOLINT: the SMPL-X layout constants.
  const double duration = (clip.num_frames - 1) * source_frame_seconds;
  const int frames = std::max(1, static_cast<int>(std::floor(duration * kFrameRateHz + 1e-6)) + 1);
  MotionClip out = ZeroMotionClip(frames);
  out.betas = clip.betas;
  for (int t = 0; t < frames; ++t) {
    const double source = std::min<double>(t / static_cast<double>(kFrameRateHz) / source_frame_seconds,
                                           clip.num_frames - 1);
    const int a = static_cast<int>(std::floor(source));
    const int b = std::min(a + 1, clip.num_frames - 1);
    const double f = source - a;
    for (int j = 0; j < kNumJoints; ++j) {
      const float* pa = clip.poses.data() + static_cast<size_t>(a) * kPoseDims + 3 * j;
      const float* pb = clip.poses.data() + static_cast<size_t>(b) * kPoseDims + 3 * j;
      const Mat3 ra = AxisAngleMatrix({pa[0], pa[1], pa[2]}), rb = AxisAngleMatrix({pb[0], pb[1], pb[2]});
      const Mat3 r = Mul(ra, AxisAngleMatrix(Scaled(MatrixAxisAngle(Mul(Transposed(ra), rb)), f)));
      const Vec3 v = MatrixAxisAngle(r);
      for (int k = 0; k < 3; ++k) out.poses[static_cast<size_t>(t) * kPoseDims + 3 * j + k] = static_cast<float>(v[k]);
    }
    for (int k = 0; k < 3; ++k) {
      out.trans[3 * t + k] = (1 - f) * clip.trans[3 * a + k] + f * clip.trans[3 * b + k];
    }
  }
  return out;
}

}  // namespace

absl::StatusOr<BvhMotion> ParseBvh(absl::string_view text, absl::string_view name, const BvhLimits& limits) {
  TokenReader reader(text, name);
  BvhMotion motion;
  PERSONA_RETURN_IF_ERROR(reader.Expect("HIERARCHY", "at the start of a BVH file"));
  PERSONA_RETURN_IF_ERROR(reader.Expect("ROOT", "after HIERARCHY"));
  HierarchyParser hierarchy(&reader, limits, &motion);
  PERSONA_RETURN_IF_ERROR(hierarchy.ParseTree());
  PERSONA_RETURN_IF_ERROR(ParseMotionSection(reader, limits, &motion));
  return motion;
}

absl::StatusOr<ImportedMotion> RetargetBvhToSmplx(const BvhMotion& bvh, absl::string_view name) {
  using namespace motion;  // NOLINT: the SMPL-X layout constants.
  // Which rig joint drives each SMPL-X joint (-1: none).
  absl::flat_hash_map<std::string, int> rig_index;
  for (size_t j = 0; j < bvh.joints.size(); ++j) {
    rig_index.emplace(NormalisedName(bvh.joints[j].name), static_cast<int>(j));
  }
  std::array<int, kNumJoints> source{};
  source.fill(-1);
  // A rig named as SMPL-X itself (persona-client's BVH export, SMPL-X
  // tooling) maps one to one, and must: its "left_shoulder" is the upper arm,
  // where Mixamo's "LeftShoulder" (the same normalised name) is the collar.
  absl::flat_hash_map<std::string, int> exact_index;
  for (size_t j = 0; j < bvh.joints.size(); ++j) {
    exact_index.emplace(absl::AsciiStrToLower(bvh.joints[j].name), static_cast<int>(j));
  }
  bool smplx_named = exact_index.contains("left_collar") && exact_index.contains("right_collar");
  for (int k = 0; k < kNumJoints && smplx_named; ++k) {
    smplx_named = AlwaysRests(k) || Optional(k) || exact_index.contains(JointName(k));
  }
  std::vector<std::string> missing;
  for (int k = 0; k < kNumJoints; ++k) {
    if (AlwaysRests(k)) continue;
    if (smplx_named) {
      if (auto it = exact_index.find(JointName(k)); it != exact_index.end()) source[k] = it->second;
      continue;
    }
    const JointNames* names = nullptr;
    for (const JointNames& entry : MappingTable()) {
      if (absl::string_view(entry.smplx) == JointName(k)) names = &entry;
    }
    if (names == nullptr) continue;
    for (const char* candidate : names->rig) {
      auto it = rig_index.find(candidate);
      // One rig joint drives one SMPL-X joint (Mixamo's Spine1 is spine2,
      // not spine1 a second time).
      if (it != rig_index.end() && std::find(source.begin(), source.end(), it->second) == source.end()) {
        source[k] = it->second;
        break;
      }
    }
    if (source[k] < 0 && !Optional(k)) {
      missing.push_back(absl::StrCat(JointName(k), " (tried ", absl::StrJoin(names->rig, ", "), ")"));
    }
  }
  if (!missing.empty()) {
    std::vector<std::string> rig_names;
    for (const BvhJoint& joint : bvh.joints) rig_names.push_back(joint.name);
    return absl::InvalidArgumentError(absl::StrCat(name, ": cannot map SMPL-X joints ", absl::StrJoin(missing, "; "),
                                                   " to this rig's joints: ", absl::StrJoin(rig_names, ", ")));
  }
  bool hands_known = true;
  for (int k = 25; k < kNumJoints; ++k) hands_known = hands_known && source[k] >= 0;
  if (!hands_known) {
    for (int k = 25; k < kNumJoints; ++k) source[k] = -1;
  }

  // The rig's axes in SMPL-X's frame (x left, y up, z forward), from its rest:
  // the file axes nearest to hips-to-head and right-to-left hip. Rigs are
  // authored on axes; snapping keeps a slightly leaning rest pose from
  // tilting the whole clip.
  const RigPose rest = RigForwardKinematics(bvh, -1);
  auto rest_at = [&](int smplx_joint) { return rest.position[source[smplx_joint]]; };
  auto nearest_axis = [](const Vec3& v) {
    int axis = 0;
    for (int i = 1; i < 3; ++i) axis = std::abs(v[i]) > std::abs(v[axis]) ? i : axis;
    Vec3 unit{0, 0, 0};
    unit[axis] = v[axis] < 0 ? -1 : 1;
    return unit;
  };
  const Vec3 up_raw = Sub(rest_at(15), rest_at(0));
  const Vec3 left_raw = Sub(rest_at(1), rest_at(2));
  if (Norm(up_raw) < 1e-9 || Norm(left_raw) < 1e-9) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": the rest pose has the head on the hips or both hips in one place"));
  }
  const Vec3 up = nearest_axis(up_raw);
  const Vec3 left = nearest_axis(left_raw);
  if (Dot(up, left) != 0) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": the rest pose's hips lie along its spine"));
  }
  const Vec3 forward = Cross(left, up);
  const Mat3 rig_to_smplx = {left[0], left[1], left[2], up[0], up[1], up[2], forward[0], forward[1], forward[2]};

  // Rest-pose alignment per joint and the leg-length scale.
  const SmplxSkeleton& skeleton = SmplxSkeleton::Default();
  const auto& target_rest = skeleton.rest_joints();
  auto target_at = [&](int k) { return Vec3{target_rest[3 * k], target_rest[3 * k + 1], target_rest[3 * k + 2]}; };
  std::array<Mat3, kNumJoints> alignment;
  for (int k = 0; k < kNumJoints; ++k) {
    const int parent = JointParent(k);
    alignment[k] = parent < 0 ? kIdentity : alignment[parent];
    int child = kBoneChild[k];  // The nearest mapped joint down the chain.
    while (child >= 0 && source[child] < 0) child = kBoneChild[child];
    if (source[k] < 0 || child < 0) continue;
    const Vec3 target_bone = Sub(target_at(child), target_at(k));
    const Vec3 rig_bone = Apply(rig_to_smplx, Sub(rest_at(child), rest_at(k)));
    if (Norm(target_bone) < 1e-9 || Norm(rig_bone) < 1e-9) continue;
    // The parent's alignment first, then the least rotation still needed: a
    // chain keeps one twist (an A-pose arm lowers the hand with the arm).
    const Vec3 inherited = Apply(alignment[k], Scaled(target_bone, 1 / Norm(target_bone)));
    alignment[k] = Mul(RotationBetween(inherited, Scaled(rig_bone, 1 / Norm(rig_bone))), alignment[k]);
  }
  const double rig_leg = Norm(Sub(rest_at(4), rest_at(1))) + Norm(Sub(rest_at(7), rest_at(4)));
  const double target_leg = Norm(Sub(target_at(4), target_at(1))) + Norm(Sub(target_at(7), target_at(4)));
  if (rig_leg < 1e-9) return absl::InvalidArgumentError(absl::StrCat(name, ": the rest pose's legs have no length"));
  const double scale = target_leg / rig_leg;
  float floor_y = target_rest[1];
  for (int k = 0; k < kNumJoints; ++k) floor_y = std::min(floor_y, target_rest[3 * k + 1]);

  ImportedMotion imported;
  imported.part_known[static_cast<int>(BodyPart::kFace)] = false;
  imported.part_known[static_cast<int>(BodyPart::kHands)] = hands_known;
  MotionClip clip = ZeroMotionClip(bvh.num_frames);
  const Vec3 rest_pelvis = Apply(rig_to_smplx, rest_at(0));
  Vec3 first_pelvis{};
  for (int t = 0; t < bvh.num_frames; ++t) {
    const RigPose pose = RigForwardKinematics(bvh, t);
    std::array<Mat3, kNumJoints> world;
    float* out = clip.poses.data() + static_cast<size_t>(t) * kPoseDims;
    for (int k = 0; k < kNumJoints; ++k) {
      const int parent = JointParent(k);
      if (source[k] < 0) {
        world[k] = parent < 0 ? kIdentity : world[parent];
        continue;  // Its local rotation stays the identity.
      }
      world[k] = Mul(Mul(Mul(rig_to_smplx, pose.rotation[source[k]]), Transposed(rig_to_smplx)), alignment[k]);
      const Mat3 local = parent < 0 ? world[k] : Mul(Transposed(world[parent]), world[k]);
      const Vec3 axis_angle = MatrixAxisAngle(local);
      for (int i = 0; i < 3; ++i) out[3 * k + i] = static_cast<float>(axis_angle[i]);
    }
    const Vec3 pelvis = Scaled(Sub(Apply(rig_to_smplx, pose.position[source[0]]), rest_pelvis), scale);
    if (t == 0) first_pelvis = pelvis;
    clip.trans[3 * t] = pelvis[0] - first_pelvis[0];
    clip.trans[3 * t + 1] = pelvis[1] - floor_y;
    clip.trans[3 * t + 2] = pelvis[2] - first_pelvis[2];
  }
  const double frame_seconds = bvh.frame_time_seconds;
  if (std::abs(frame_seconds * kFrameRateHz - 1.0) > 1e-3) clip = ResampledTo30Fps(clip, frame_seconds);
  PERSONA_RETURN_IF_ERROR(clip.Validate(name));
  imported.clip = std::move(clip);
  return imported;
}

absl::StatusOr<ImportedMotion> ReadBvhBytes(absl::string_view bytes, absl::string_view name,
                                            const BvhLimits& limits) {
  PERSONA_ASSIGN_OR_RETURN(const BvhMotion bvh, ParseBvh(bytes, name, limits));
  return RetargetBvhToSmplx(bvh, name);
}

absl::StatusOr<ImportedMotion> ReadBvh(const std::string& path, const BvhLimits& limits) {
  PERSONA_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path));
  return ReadBvhBytes(bytes, path, limits);
}

}  // namespace persona::data
