#include "core/motion/gltf_export.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/motion/smplx_layout.h"
#include "core/util/file_io.h"
#include "core/util/status_macros.h"
#include "nlohmann/json.hpp"

namespace persona::motion {
namespace {

// glTF's numeric codes (glTF 2.0 specification, 5.1 Accessor).
constexpr int kUnsignedByte = 5121;
constexpr int kUnsignedShort = 5123;
constexpr int kFloat = 5126;
constexpr int kArrayBuffer = 34962;
constexpr int kElementArrayBuffer = 34963;
constexpr uint32_t kGlbMagic = 0x46546C67;    // "glTF"
constexpr uint32_t kJsonChunkType = 0x4E4F534A;  // "JSON"
constexpr uint32_t kBinChunkType = 0x004E4942;   // "BIN\0"
constexpr int kMeshNode = kNumJoints;

using Vec3 = std::array<double, 3>;

// The binary chunk and the accessors that describe it.
class BufferBuilder {
 public:
  // Appends `values` as one buffer view and accessor; returns the accessor.
  template <typename T>
  int Add(const std::vector<T>& values, int component_type, const char* type, int count, int target = 0) {
    while (bytes_.size() % 4 != 0) bytes_.push_back('\0');
    const size_t offset = bytes_.size();
    bytes_.resize(offset + values.size() * sizeof(T));
    std::memcpy(bytes_.data() + offset, values.data(), values.size() * sizeof(T));
    nlohmann::json view = {{"buffer", 0}, {"byteOffset", offset}, {"byteLength", values.size() * sizeof(T)}};
    if (target != 0) view["target"] = target;
    views_.push_back(view);
    accessors_.push_back({{"bufferView", views_.size() - 1},
                          {"componentType", component_type},
                          {"count", count},
                          {"type", type}});
    return static_cast<int>(accessors_.size() - 1);
  }
  // Adds the per-component min and max glTF requires of some accessors.
  void SetBounds(int accessor, const std::vector<float>& values, int components) {
    std::vector<float> low(components, INFINITY), high(components, -INFINITY);
    for (size_t i = 0; i < values.size(); ++i) {
      low[i % components] = std::min(low[i % components], values[i]);
      high[i % components] = std::max(high[i % components], values[i]);
    }
    accessors_[accessor]["min"] = low;
    accessors_[accessor]["max"] = high;
  }
  std::string& bytes() { return bytes_; }
  nlohmann::json& views() { return views_; }
  nlohmann::json& accessors() { return accessors_; }

 private:
  std::string bytes_;
  nlohmann::json views_ = nlohmann::json::array();
  nlohmann::json accessors_ = nlohmann::json::array();
};

Vec3 RestJoint(const SmplxSkeleton& skeleton, int joint) {
  const float* p = &skeleton.rest_joints()[3 * joint];
  return {p[0], p[1], p[2]};
}

// A thin octahedron from joint `parent` to joint `child` (rest pose),
// weighted wholly to `parent`. Appends vertices, joints, weights, indices.
void AppendBone(const Vec3& from, const Vec3& to, int parent, std::vector<float>* positions,
                std::vector<uint8_t>* joints, std::vector<float>* weights, std::vector<uint16_t>* indices) {
  Vec3 axis = {to[0] - from[0], to[1] - from[1], to[2] - from[2]};
  const double length = std::hypot(axis[0], axis[1], axis[2]);
  if (length < 1e-4) return;
  for (double& a : axis) a /= length;
  // Two unit vectors perpendicular to the bone.
  const Vec3 helper = std::abs(axis[1]) < 0.9 ? Vec3{0, 1, 0} : Vec3{1, 0, 0};
  Vec3 u = {axis[1] * helper[2] - axis[2] * helper[1], axis[2] * helper[0] - axis[0] * helper[2],
            axis[0] * helper[1] - axis[1] * helper[0]};
  const double u_norm = std::hypot(u[0], u[1], u[2]);
  for (double& a : u) a /= u_norm;
  const Vec3 v = {axis[1] * u[2] - axis[2] * u[1], axis[2] * u[0] - axis[0] * u[2], axis[0] * u[1] - axis[1] * u[0]};
  const double radius = std::clamp(0.12 * length, 0.004, 0.025);
  const Vec3 middle = {from[0] + 0.2 * length * axis[0], from[1] + 0.2 * length * axis[1],
                       from[2] + 0.2 * length * axis[2]};
  const uint16_t first = static_cast<uint16_t>(positions->size() / 3);
  auto vertex = [&](const Vec3& p) {
    for (double c : p) positions->push_back(static_cast<float>(c));
    joints->insert(joints->end(), {static_cast<uint8_t>(parent), 0, 0, 0});
    weights->insert(weights->end(), {1.0f, 0.0f, 0.0f, 0.0f});
  };
  vertex(from);
  vertex(to);
  const double ring[4][2] = {{1, 0}, {0, 1}, {-1, 0}, {0, -1}};
  for (const auto& r : ring) {
    vertex({middle[0] + radius * (r[0] * u[0] + r[1] * v[0]), middle[1] + radius * (r[0] * u[1] + r[1] * v[1]),
            middle[2] + radius * (r[0] * u[2] + r[1] * v[2])});
  }
  for (uint16_t k = 0; k < 4; ++k) {
    const uint16_t a = first + 2 + k, b = first + 2 + (k + 1) % 4;
    indices->insert(indices->end(), {first, b, a, static_cast<uint16_t>(first + 1), a, b});
  }
}

// Unit quaternion (x, y, z, w) of an axis-angle rotation.
std::array<float, 4> AxisAngleToQuaternion(const float* axis_angle) {
  const double angle = std::hypot(axis_angle[0], axis_angle[1], axis_angle[2]);
  if (angle < 1e-12) return {0, 0, 0, 1};
  const double s = std::sin(0.5 * angle) / angle;
  return {static_cast<float>(axis_angle[0] * s), static_cast<float>(axis_angle[1] * s),
          static_cast<float>(axis_angle[2] * s), static_cast<float>(std::cos(0.5 * angle))};
}

void AppendU32(std::string* out, uint32_t value) {
  char bytes[4];
  std::memcpy(bytes, &value, 4);  // glTF is little-endian, as is every target of this project.
  out->append(bytes, 4);
}

uint32_t ReadU32(absl::string_view bytes, size_t offset) {
  uint32_t value;
  std::memcpy(&value, bytes.data() + offset, 4);
  return value;
}

}  // namespace

absl::StatusOr<std::string> MotionClipToGlb(const MotionClip& clip, const SmplxSkeleton& skeleton) {
  PERSONA_RETURN_IF_ERROR(clip.Validate("glTF export"));
  if (clip.num_frames == 0) return absl::InvalidArgumentError("glTF export: the clip has no frames");
  const size_t frames = static_cast<size_t>(clip.num_frames);
  BufferBuilder buffer;

  // Skeleton nodes and the skin.
  nlohmann::json nodes = nlohmann::json::array();
  std::vector<std::vector<int>> children(kNumJoints);
  for (int joint = 1; joint < kNumJoints; ++joint) children[JointParent(joint)].push_back(joint);
  std::vector<float> inverse_bind;
  for (int joint = 0; joint < kNumJoints; ++joint) {
    const float* offset = &skeleton.offsets()[3 * joint];
    nlohmann::json node = {{"name", JointName(joint)}, {"translation", {offset[0], offset[1], offset[2]}}};
    if (!children[joint].empty()) node["children"] = children[joint];
    nodes.push_back(node);
    // Rest rotations are identity, so the bind matrix is a translation to
    // the rest joint; its inverse (column-major) translates back.
    const Vec3 rest = RestJoint(skeleton, joint);
    inverse_bind.insert(inverse_bind.end(), {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, static_cast<float>(-rest[0]),
                                             static_cast<float>(-rest[1]), static_cast<float>(-rest[2]), 1});
  }
  const int inverse_bind_accessor = buffer.Add(inverse_bind, kFloat, "MAT4", kNumJoints);

  // The bone mesh.
  std::vector<float> positions, weights;
  std::vector<uint8_t> joint_indices;
  std::vector<uint16_t> indices;
  for (int joint = 1; joint < kNumJoints; ++joint) {
    const int parent = JointParent(joint);
    AppendBone(RestJoint(skeleton, parent), RestJoint(skeleton, joint), parent, &positions, &joint_indices, &weights,
               &indices);
  }
  const int vertices = static_cast<int>(positions.size() / 3);
  const int position_accessor = buffer.Add(positions, kFloat, "VEC3", vertices, kArrayBuffer);
  buffer.SetBounds(position_accessor, positions, 3);
  const int joints_accessor = buffer.Add(joint_indices, kUnsignedByte, "VEC4", vertices, kArrayBuffer);
  const int weights_accessor = buffer.Add(weights, kFloat, "VEC4", vertices, kArrayBuffer);
  const int index_accessor =
      buffer.Add(indices, kUnsignedShort, "SCALAR", static_cast<int>(indices.size()), kElementArrayBuffer);
  nodes.push_back({{"name", "skeleton_mesh"}, {"mesh", 0}, {"skin", 0}});

  // The animation.
  std::vector<float> times(frames);
  for (size_t t = 0; t < frames; ++t) times[t] = static_cast<float>(static_cast<double>(t) / clip.frame_rate_hz);
  const int time_accessor = buffer.Add(times, kFloat, "SCALAR", clip.num_frames);
  buffer.SetBounds(time_accessor, times, 1);
  nlohmann::json samplers = nlohmann::json::array(), channels = nlohmann::json::array();
  auto add_sampler = [&](int output_accessor, int node, const char* path) {
    samplers.push_back({{"input", time_accessor}, {"output", output_accessor}, {"interpolation", "LINEAR"}});
    channels.push_back({{"sampler", samplers.size() - 1}, {"target", {{"node", node}, {"path", path}}}});
  };
  std::vector<float> root_translation(3 * frames);
  for (size_t t = 0; t < frames; ++t) {
    for (int k = 0; k < 3; ++k) {
      root_translation[3 * t + k] = skeleton.offsets()[k] + static_cast<float>(clip.trans[3 * t + k]);
    }
  }
  add_sampler(buffer.Add(root_translation, kFloat, "VEC3", clip.num_frames), 0, "translation");
  for (int joint = 0; joint < kNumJoints; ++joint) {
    std::vector<float> rotations(4 * frames);
    for (size_t t = 0; t < frames; ++t) {
      std::array<float, 4> q = AxisAngleToQuaternion(&clip.poses[t * kPoseDims + 3 * joint]);
      // q and -q are one rotation; keep neighbours in one hemisphere so
      // interpolation takes the short way.
      if (t > 0) {
        const float* previous = &rotations[4 * (t - 1)];
        if (q[0] * previous[0] + q[1] * previous[1] + q[2] * previous[2] + q[3] * previous[3] < 0) {
          for (float& c : q) c = -c;
        }
      }
      std::copy(q.begin(), q.end(), rotations.begin() + 4 * t);
    }
    add_sampler(buffer.Add(rotations, kFloat, "VEC4", clip.num_frames), joint, "rotation");
  }

  std::vector<int> skin_joints(kNumJoints);
  for (int joint = 0; joint < kNumJoints; ++joint) skin_joints[joint] = joint;
  while (buffer.bytes().size() % 4 != 0) buffer.bytes().push_back('\0');
  nlohmann::json gltf = {
      {"asset", {{"version", "2.0"}, {"generator", "persona-serve"}}},
      {"scene", 0},
      {"scenes", {{{"name", "gesture"}, {"nodes", {0, kMeshNode}}}}},
      {"nodes", nodes},
      {"skins", {{{"name", "smplx"}, {"joints", skin_joints}, {"skeleton", 0},
                  {"inverseBindMatrices", inverse_bind_accessor}}}},
      {"materials", {{{"name", "bone"}, {"doubleSided", true},
                      {"pbrMetallicRoughness", {{"baseColorFactor", {0.8, 0.55, 0.3, 1.0}},
                                                {"metallicFactor", 0.0}, {"roughnessFactor", 0.8}}}}}},
      {"meshes", {{{"name", "bones"},
                   {"primitives", {{{"attributes", {{"POSITION", position_accessor}, {"JOINTS_0", joints_accessor},
                                                    {"WEIGHTS_0", weights_accessor}}},
                                    {"indices", index_accessor}, {"material", 0}}}}}}},
      {"animations", {{{"name", "motion"}, {"samplers", samplers}, {"channels", channels}}}},
      {"buffers", {{{"byteLength", buffer.bytes().size()}}}},
      {"bufferViews", buffer.views()},
      {"accessors", buffer.accessors()},
  };
  std::string json = gltf.dump();
  while (json.size() % 4 != 0) json.push_back(' ');

  std::string glb;
  const size_t total = 12 + 8 + json.size() + 8 + buffer.bytes().size();
  if (total > UINT32_MAX) return absl::InvalidArgumentError("glTF export: the clip is too long for one .glb");
  glb.reserve(total);
  AppendU32(&glb, kGlbMagic);
  AppendU32(&glb, 2);
  AppendU32(&glb, static_cast<uint32_t>(total));
  AppendU32(&glb, static_cast<uint32_t>(json.size()));
  AppendU32(&glb, kJsonChunkType);
  glb += json;
  AppendU32(&glb, static_cast<uint32_t>(buffer.bytes().size()));
  AppendU32(&glb, kBinChunkType);
  glb += buffer.bytes();
  return glb;
}

absl::Status WriteGlb(const std::string& path, const MotionClip& clip, const SmplxSkeleton& skeleton) {
  PERSONA_ASSIGN_OR_RETURN(std::string glb, MotionClipToGlb(clip, skeleton));
  return WriteStringToFile(path, glb);
}

absl::Status CheckGlbContainer(absl::string_view bytes, absl::string_view name) {
  auto fault = [&](absl::string_view what) { return absl::InvalidArgumentError(absl::StrCat(name, ": ", what)); };
  if (bytes.size() < 20) return fault("too short for a GLB header and a chunk");
  if (ReadU32(bytes, 0) != kGlbMagic) return fault("not a GLB file (no 'glTF' magic)");
  if (ReadU32(bytes, 4) != 2) return fault(absl::StrCat("GLB version ", ReadU32(bytes, 4), ", expected 2"));
  if (ReadU32(bytes, 8) != bytes.size()) {
    return fault(absl::StrCat("header declares ", ReadU32(bytes, 8), " bytes, the file has ", bytes.size()));
  }
  size_t offset = 12;
  int chunk = 0;
  while (offset < bytes.size()) {
    if (bytes.size() - offset < 8) return fault(absl::StrCat("chunk ", chunk, " header is cut off"));
    const uint32_t length = ReadU32(bytes, offset), type = ReadU32(bytes, offset + 4);
    if (chunk == 0 && type != kJsonChunkType) return fault("the first chunk is not JSON");
    if (length > bytes.size() - offset - 8) return fault(absl::StrCat("chunk ", chunk, " runs past the end"));
    offset += 8 + length;
    ++chunk;
  }
  return absl::OkStatus();
}

}  // namespace persona::motion
