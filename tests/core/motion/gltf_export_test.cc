#include "core/motion/gltf_export.h"

#include <gtest/gtest.h>

#include <string>

#include "core/motion/smplx_layout.h"
#include "core/util/file_io.h"
#include "nlohmann/json.hpp"
#include "tests/core/motion/export_test_clips.h"
#include "tests/core/numpy_runner.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::motion {
namespace {

// An independent reader: parses the .glb with numpy from the glTF 2.0
// specification alone and compares it with the npz the same clip was written
// to. Prints one JSON object of findings for the test to check.
constexpr char kReadGlb[] = R"PY(
import json, struct, sys
import numpy as np

glb_path, npz_path = sys.argv[1], sys.argv[2]
data = open(glb_path, 'rb').read()
magic, version, length = struct.unpack_from('<III', data, 0)
assert magic == 0x46546C67 and version == 2 and length == len(data), 'bad GLB header'
json_length, json_type = struct.unpack_from('<II', data, 12)
assert json_type == 0x4E4F534A, 'first chunk is not JSON'
gltf = json.loads(data[20:20 + json_length])
bin_offset = 20 + json_length
bin_length, bin_type = struct.unpack_from('<II', data, bin_offset)
assert bin_type == 0x004E4942, 'second chunk is not BIN'
binary = data[bin_offset + 8:bin_offset + 8 + bin_length]
assert gltf['buffers'][0]['byteLength'] <= bin_length

DTYPES = {5121: np.uint8, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
WIDTH = {'SCALAR': 1, 'VEC3': 3, 'VEC4': 4, 'MAT4': 16}
def accessor(index):
    a = gltf['accessors'][index]
    view = gltf['bufferViews'][a['bufferView']]
    assert 'byteStride' not in view
    width = WIDTH[a['type']]
    start = view.get('byteOffset', 0) + a.get('byteOffset', 0)
    values = np.frombuffer(binary, DTYPES[a['componentType']], a['count'] * width, start)
    assert start + values.nbytes <= view.get('byteOffset', 0) + view['byteLength']
    return values.reshape(a['count'], width).astype(np.float64), a

nodes = gltf['nodes']
parent = [-1] * len(nodes)
for i, node in enumerate(nodes):
    for child in node.get('children', []):
        assert parent[child] == -1, 'a node with two parents'
        parent[child] = i
skin = gltf['skins'][0]
joints = skin['joints']
names = [nodes[j]['name'] for j in joints]
joint_parents = [joints.index(parent[j]) if parent[j] in joints else -1 for j in joints]

# Rest world positions (no rest rotations) and the inverse bind matrices.
world = {}
for j in joints:
    chain, k = [], j
    while k != -1:
        chain.append(k)
        k = parent[k]
    world[j] = sum(np.array(nodes[k].get('translation', [0, 0, 0]), np.float64) for k in chain)
ibm, _ = accessor(skin['inverseBindMatrices'])
bind_error = 0.0
for n, j in enumerate(joints):
    m = np.eye(4)
    m[:3, 3] = world[j]
    inverse = ibm[n].reshape(4, 4).T  # column-major
    bind_error = max(bind_error, float(np.abs(inverse @ m - np.eye(4)).max()))

npz = np.load(npz_path)
poses = npz['poses'].reshape(len(npz['poses']), 55, 3).astype(np.float64)
trans = npz['trans'].astype(np.float64)
frames = len(poses)

def rodrigues(aa):
    angle = np.linalg.norm(aa, axis=-1, keepdims=True)
    axis = np.where(angle > 1e-12, aa / np.maximum(angle, 1e-12), 0.0)
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    K = np.zeros(aa.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 0] = -z, y, z
    K[..., 1, 2], K[..., 2, 0], K[..., 2, 1] = -x, -y, x
    s, c = np.sin(angle)[..., None], np.cos(angle)[..., None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)

def quaternion_matrix(q):
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1).reshape(-1, 3, 3)

animation = gltf['animations'][0]
rotation_error, translation_error, time_error, animated = 0.0, 0.0, 0.0, 0
for channel in animation['channels']:
    sampler = animation['samplers'][channel['sampler']]
    assert sampler.get('interpolation', 'LINEAR') == 'LINEAR'
    times, time_accessor = accessor(sampler['input'])
    assert abs(time_accessor['max'][0] - times.max()) < 1e-6 and abs(time_accessor['min'][0] - times.min()) < 1e-6
    time_error = max(time_error, float(np.abs(times[:, 0] - np.arange(frames) / 30.0).max()))
    output, _ = accessor(sampler['output'])
    node = channel['target']['node']
    joint = joints.index(node)
    if channel['target']['path'] == 'rotation':
        animated += 1
        relative = np.swapaxes(rodrigues(poses[:, joint]), 1, 2) @ quaternion_matrix(output)
        cos = np.clip((np.trace(relative, axis1=1, axis2=2) - 1) / 2, -1, 1)
        rotation_error = max(rotation_error, float(np.arccos(cos).max()))
    elif channel['target']['path'] == 'translation':
        rest = np.array(nodes[node]['translation'], np.float64)
        translation_error = max(translation_error, float(np.abs(output - rest - trans).max()))

mesh_node = [n for n in nodes if 'mesh' in n][0]
primitive = gltf['meshes'][mesh_node['mesh']]['primitives'][0]
positions, position_accessor = accessor(primitive['attributes']['POSITION'])
bounds_ok = bool(np.allclose(positions.min(0), position_accessor['min'], atol=1e-6)
                 and np.allclose(positions.max(0), position_accessor['max'], atol=1e-6))
weights, _ = accessor(primitive['attributes']['WEIGHTS_0'])
print(json.dumps({
    'names': names, 'parents': joint_parents, 'bind_error': bind_error, 'frames': frames,
    'rotation_error': rotation_error, 'translation_error': translation_error, 'time_error': time_error,
    'animated_joints': animated, 'mesh_skin': mesh_node.get('skin'), 'bounds_ok': bounds_ok,
    'weights_sum_error': float(np.abs(weights.sum(1) - 1).max()),
    'triangles': len(accessor(primitive['indices'])[0]) // 3,
}))
)PY";

// Writes `clip` as .glb and .npz, reads both back in numpy; the findings.
nlohmann::json ReadBackWithNumpy(const MotionClip& clip, const std::string& name) {
  const std::string dir = testing::MakeTempDir(name);
  PERSONA_EXPECT_OK(WriteGlb(dir + "/clip.glb", clip));
  PERSONA_EXPECT_OK(WriteBeat2Npz(dir + "/clip.npz", clip));
  const testing::CommandResult run = testing::RunNumpy(kReadGlb, {dir + "/clip.glb", dir + "/clip.npz"});
  EXPECT_EQ(run.exit_code, 0) << run.stderr_text;
  return run.exit_code == 0 ? nlohmann::json::parse(run.stdout_text) : nlohmann::json::object();
}

void ExpectGlbMatchesClip(const nlohmann::json& found, const MotionClip& clip) {
  ASSERT_TRUE(found.contains("names"));
  ASSERT_EQ(found["names"].size(), static_cast<size_t>(kNumJoints));
  for (int joint = 0; joint < kNumJoints; ++joint) {
    EXPECT_EQ(found["names"][joint], JointName(joint));
    EXPECT_EQ(found["parents"][joint], JointParent(joint)) << JointName(joint);
  }
  EXPECT_EQ(found["frames"], clip.num_frames);
  EXPECT_EQ(found["animated_joints"], kNumJoints);
  EXPECT_LT(found["rotation_error"].get<double>(), 1e-4) << "radians, worst joint and frame";
  EXPECT_LT(found["translation_error"].get<double>(), 1e-5) << "metres";
  EXPECT_LT(found["time_error"].get<double>(), 1e-6) << "seconds";
  EXPECT_LT(found["bind_error"].get<double>(), 1e-6);
  EXPECT_EQ(found["mesh_skin"], 0);
  EXPECT_TRUE(found["bounds_ok"].get<bool>());
  EXPECT_LT(found["weights_sum_error"].get<double>(), 1e-6);
  EXPECT_GE(found["triangles"].get<int>(), 8 * (kNumJoints - 1) - 8 * 2);  // A bone per joint (eyes may be short).
}

TEST(GltfExportTest, RandomPosesReadBackByAnIndependentReader) {
  PERSONA_REQUIRE_NUMPY();
  const MotionClip clip = testing::RandomPoseClip(/*frames=*/45, /*seed=*/11);
  ExpectGlbMatchesClip(ReadBackWithNumpy(clip, "glb_random"), clip);
}

TEST(GltfExportTest, RealCaptureReadsBack) {
  PERSONA_REQUIRE_NUMPY();
  PERSONA_REQUIRE_FIXTURE(npz, "2_scott_0_1_1.npz");
  PERSONA_ASSERT_OK_AND_ASSIGN(MotionClip full, ReadBeat2Npz(npz));
  const MotionClip clip = SliceMotionClip(full, 0, 300);
  ExpectGlbMatchesClip(ReadBackWithNumpy(clip, "glb_real"), clip);
}

TEST(GltfExportTest, AssimpLoadsTheSkinnedSkeletonAndItsAnimation) {
  if (!testing::HaveAssimp()) GTEST_SKIP() << "assimp (Debian assimp-utils) is not installed";
  const std::string path = testing::MakeTempDir("glb_assimp") + "/clip.glb";
  PERSONA_ASSERT_OK(WriteGlb(path, testing::RandomPoseClip(30, 5)));
  const testing::CommandResult info = testing::RunCommand({testing::kAssimp, "info", path}, absl::Seconds(60));
  ASSERT_EQ(info.exit_code, 0) << info.stdout_text << info.stderr_text;
  EXPECT_NE(info.stdout_text.find("Animations:         1"), std::string::npos) << info.stdout_text;
  EXPECT_NE(info.stdout_text.find("Meshes:             1"), std::string::npos) << info.stdout_text;
  EXPECT_NE(info.stdout_text.find("right_thumb3"), std::string::npos) << info.stdout_text;
}

TEST(GltfExportTest, TheContainerCheckAcceptsOursAndNamesDamage) {
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string glb, MotionClipToGlb(ZeroMotionClip(5)));
  PERSONA_EXPECT_OK(CheckGlbContainer(glb, "ok.glb"));
  const absl::Status cut = CheckGlbContainer(glb.substr(0, glb.size() - 10), "cut.glb");
  EXPECT_EQ(cut.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(cut.message().find("cut.glb"), std::string::npos) << cut;
  std::string not_glb = glb;
  not_glb[0] = 'x';
  EXPECT_NE(CheckGlbContainer(not_glb, "x.glb").message().find("magic"), std::string::npos);
}

TEST(GltfExportTest, AClipWithoutFramesIsRefused) {
  const absl::StatusOr<std::string> glb = MotionClipToGlb(ZeroMotionClip(0));
  ASSERT_FALSE(glb.ok());
  EXPECT_NE(glb.status().message().find("no frames"), std::string::npos) << glb.status();
}

}  // namespace
}  // namespace persona::motion
