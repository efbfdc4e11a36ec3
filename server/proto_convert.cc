#include "server/proto_convert.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/data/bvh.h"
#include "core/data/imported_motion.h"
#include "core/motion/motion_clip.h"
#include "core/motion/rotation.h"
#include "core/motion/smplx_layout.h"
#include "core/util/status_macros.h"
#include "core/util/version.h"

namespace persona::server {
namespace {

persona::v1::Profile ToProto(engine::ProfileKind kind) {
  switch (kind) {
    case engine::ProfileKind::kQuality:
      return persona::v1::PROFILE_QUALITY;
    case engine::ProfileKind::kLowLatency:
      return persona::v1::PROFILE_LOW_LATENCY;
    case engine::ProfileKind::kLive:
      return persona::v1::PROFILE_LIVE;
  }
  return persona::v1::PROFILE_UNSPECIFIED;
}

using persona::v1::OutputOptions;

bool WantsRot6d(const OutputOptions& output) {
  return output.rotation_format() == persona::v1::ROTATION_FORMAT_ROT6D;
}

// Appends joints [first, first + count) of `poses` in the output format.
void AppendJoints(const float* poses, int first, int count, bool rot6d,
                  google::protobuf::RepeatedField<float>* out) {
  for (int joint = first; joint < first + count; ++joint) {
    const float* axis_angle = poses + 3 * joint;
    if (rot6d) {
      float six[6];
      motion::AxisAngleToRot6d(axis_angle, six);
      out->Add(six, six + 6);
    } else {
      out->Add(axis_angle, axis_angle + 3);
    }
  }
}

absl::StatusOr<motion::MotionClip> ClipFromProto(const persona::v1::SmplxClip& proto, absl::string_view field) {
  const int64_t frames = proto.num_frames();
  if (frames <= 0) return absl::InvalidArgumentError(absl::StrCat(field, ".num_frames must be > 0"));
  if (proto.poses_size() != frames * motion::kPoseDims) {
    return absl::InvalidArgumentError(absl::StrCat(field, ".poses has ", proto.poses_size(), " values, expected ",
                                                   frames, " x ", motion::kPoseDims));
  }
  if (proto.expressions_size() != 0 && proto.expressions_size() != frames * motion::kNumExpressions) {
    return absl::InvalidArgumentError(absl::StrCat(field, ".expressions has ", proto.expressions_size(),
                                                   " values, expected 0 or ", frames, " x ",
                                                   motion::kNumExpressions));
  }
  if (proto.transl_size() != 0 && proto.transl_size() != frames * 3) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ".transl has ", proto.transl_size(), " values, expected 0 or ", frames, " x 3"));
  }
  motion::MotionClip clip;
  clip.num_frames = static_cast<int>(frames);
  clip.poses.assign(proto.poses().begin(), proto.poses().end());
  if (proto.expressions_size() > 0) {
    clip.expressions.assign(proto.expressions().begin(), proto.expressions().end());
  } else {
    clip.expressions.assign(static_cast<size_t>(frames) * motion::kNumExpressions, 0.0f);
  }
  if (proto.transl_size() > 0) {
    clip.trans.assign(proto.transl().begin(), proto.transl().end());
  } else {
    clip.trans.assign(static_cast<size_t>(frames) * 3, 0.0);
  }
  clip.betas.assign(motion::kNumBetas, 0.0f);
  return clip;
}

// The clip of a style reference and the styled parts it captures.
absl::StatusOr<model::StyleReference> StyleReferenceFromProto(const persona::v1::StyleReference& proto,
                                                              absl::string_view field, const ServerOptions& limits) {
  data::ImportedMotion imported;
  switch (proto.source_case()) {
    case persona::v1::StyleReference::kBeat2Npz: {
      auto clip = motion::ReadBeat2NpzBytes(proto.beat2_npz(), absl::StrCat(field, ".beat2_npz"),
                                            motion::Beat2NpzLimitsForFrames(limits.max_style_frames));
      if (!clip.ok()) return absl::InvalidArgumentError(clip.status().message());
      imported.clip = *std::move(clip);
      break;
    }
    case persona::v1::StyleReference::kClip: {
      PERSONA_ASSIGN_OR_RETURN(imported.clip, ClipFromProto(proto.clip(), absl::StrCat(field, ".clip")));
      break;
    }
    case persona::v1::StyleReference::kBvh: {
      data::BvhLimits bvh_limits;
      bvh_limits.max_frames = 4 * limits.max_style_frames;  // Up to 120 fps before resampling.
      auto bvh = data::ReadBvhBytes(proto.bvh(), absl::StrCat(field, ".bvh"), bvh_limits);
      if (!bvh.ok()) return absl::InvalidArgumentError(bvh.status().message());
      imported = *std::move(bvh);
      break;
    }
    case persona::v1::StyleReference::SOURCE_NOT_SET:
      return absl::InvalidArgumentError(absl::StrCat(field, " has no beat2_npz, clip or bvh"));
  }
  const motion::MotionClip& clip = imported.clip;
  PERSONA_RETURN_IF_ERROR(model::ValidateStyleClip(clip, field, limits.max_style_frames));
  model::StyleReference reference;
  const std::array<bool, motion::kNumBodyParts> captured = motion::CapturedParts(clip);
  for (int part = 0; part < motion::kNumBodyParts; ++part) {
    reference.parts[part] = model::kAllStyledParts[part] && imported.part_known[part] && captured[part];
  }
  reference.clip = std::move(imported.clip);
  return reference;
}

// The engine's part for a styled proto part; nullopt for the face or an
// unknown value.
std::optional<motion::BodyPart> StyledPartFromProto(persona::v1::BodyPart part) {
  switch (part) {
    case persona::v1::BODY_PART_UPPER:
      return motion::BodyPart::kUpper;
    case persona::v1::BODY_PART_HANDS:
      return motion::BodyPart::kHands;
    case persona::v1::BODY_PART_LOWER:
      return motion::BodyPart::kLower;
    default:
      return std::nullopt;
  }
}

persona::v1::BodyPart ToProto(motion::BodyPart part) {
  switch (part) {
    case motion::BodyPart::kUpper:
      return persona::v1::BODY_PART_UPPER;
    case motion::BodyPart::kHands:
      return persona::v1::BODY_PART_HANDS;
    case motion::BodyPart::kLower:
      return persona::v1::BODY_PART_LOWER;
    case motion::BodyPart::kFace:
      return persona::v1::BODY_PART_FACE;
  }
  return persona::v1::BODY_PART_UNSPECIFIED;
}

// Style references in the order EncodeStyles reads them: part_styles first
// (each driving its one part), then `style` for the parts left.
absl::Status ApplyStyles(const persona::v1::GenerationOptions& proto, const ServerOptions& limits,
                         engine::SessionOptions* options) {
  model::StyledParts taken{};
  for (int i = 0; i < proto.part_styles_size(); ++i) {
    const persona::v1::PartStyle& part_style = proto.part_styles(i);
    const std::string field = absl::StrCat("part_styles[", i, "]");
    const std::optional<motion::BodyPart> part = StyledPartFromProto(part_style.part());
    if (!part) {
      return absl::InvalidArgumentError(absl::StrCat(field, ".part is ", persona::v1::BodyPart_Name(part_style.part()),
                                                     "; a styled part is BODY_PART_UPPER, _HANDS or _LOWER"));
    }
    const int index = static_cast<int>(*part);
    if (taken[index]) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".part ", persona::v1::BodyPart_Name(part_style.part()), " is listed twice"));
    }
    PERSONA_ASSIGN_OR_RETURN(model::StyleReference reference,
                             StyleReferenceFromProto(part_style.style(), absl::StrCat(field, ".style"), limits));
    if (!reference.parts[index]) {
      return absl::InvalidArgumentError(absl::StrCat(field, ".style does not capture ",
                                                     persona::v1::BodyPart_Name(part_style.part()),
                                                     " (its rotations rest in every frame, or its source has none)"));
    }
    reference.parts = {};
    reference.parts[index] = true;
    taken[index] = true;
    options->style_references.push_back(std::move(reference));
  }
  if (proto.has_style()) {
    PERSONA_ASSIGN_OR_RETURN(model::StyleReference reference, StyleReferenceFromProto(proto.style(), "style", limits));
    bool captures_any = false;
    for (int part = 0; part < motion::kNumBodyParts; ++part) captures_any = captures_any || reference.parts[part];
    if (!captures_any) {
      return absl::InvalidArgumentError("style captures no styled part (every rotation rests in every frame)");
    }
    bool drives_any = false;
    for (int part = 0; part < motion::kNumBodyParts; ++part) {
      reference.parts[part] = reference.parts[part] && !taken[part];
      drives_any = drives_any || reference.parts[part];
    }
    if (drives_any) options->style_references.push_back(std::move(reference));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ApplyGenerationOptions(const persona::v1::GenerationOptions& proto, const engine::Engine& engine,
                                    const ServerOptions& limits, engine::SessionOptions* options) {
  const model::ModelConfig& config = engine.model_config();
  const std::string speaker = proto.speaker_id().empty() ? config.default_speaker_id : proto.speaker_id();
  options->speaker_index = config.SpeakerIndex(speaker);
  if (options->speaker_index < 0) {
    std::vector<std::string> known;
    for (const auto& s : config.speakers) known.push_back(s.id);
    return absl::InvalidArgumentError(absl::StrCat("unknown speaker_id '", speaker, "'; this model knows: ",
                                                   absl::StrJoin(known, ", ")));
  }
  PERSONA_RETURN_IF_ERROR(ApplyStyles(proto, limits, options));
  if (proto.profile() == persona::v1::PROFILE_UNSPECIFIED || proto.profile() == persona::v1::PROFILE_QUALITY) {
    options->profile = engine.Profile(engine::ProfileKind::kQuality);
  } else if (proto.profile() == persona::v1::PROFILE_LOW_LATENCY) {
    options->profile = engine.Profile(engine::ProfileKind::kLowLatency);
  } else if (proto.profile() == persona::v1::PROFILE_LIVE) {
    options->profile = engine.Profile(engine::ProfileKind::kLive);
  } else {
    return absl::InvalidArgumentError(absl::StrCat("unknown profile ", proto.profile()));
  }
  if (!persona::v1::RotationFormat_IsValid(proto.output().rotation_format())) {
    return absl::InvalidArgumentError(
        absl::StrCat("unknown output.rotation_format ", proto.output().rotation_format()));
  }
  options->seed = proto.seed();
  return absl::OkStatus();
}

absl::StatusOr<engine::SessionOptions> SessionOptionsFromProto(const persona::v1::SessionConfig& config,
                                                               const engine::Engine& engine,
                                                               const ServerOptions& limits) {
  engine::SessionOptions options;
  const persona::v1::AudioFormat& audio = config.audio();
  if (audio.encoding() == persona::v1::AUDIO_ENCODING_PCM_S16LE) {
    options.audio.encoding = audio::PcmEncoding::kS16le;
  } else if (audio.encoding() == persona::v1::AUDIO_ENCODING_PCM_F32LE) {
    options.audio.encoding = audio::PcmEncoding::kF32le;
  } else {
    return absl::InvalidArgumentError("audio.encoding must be AUDIO_ENCODING_PCM_S16LE or AUDIO_ENCODING_PCM_F32LE");
  }
  // 0 channels means mono; checked on the unsigned fields, before narrowing.
  const uint32_t num_channels = audio.num_channels() == 0 ? 1 : audio.num_channels();
  PERSONA_RETURN_IF_ERROR(engine::ValidateAudioFormat(audio.sample_rate_hz(), num_channels));
  options.audio.sample_rate_hz = static_cast<int>(audio.sample_rate_hz());
  options.audio.num_channels = static_cast<int>(num_channels);
  PERSONA_RETURN_IF_ERROR(ApplyGenerationOptions(config.options(), engine, limits, &options));
  return options;
}

absl::StatusOr<std::vector<engine::WordTiming>> WordsFromProto(const persona::v1::WordTimings& words) {
  std::vector<engine::WordTiming> out;
  for (const auto& word : words.words()) {
    engine::WordTiming timing{word.word(), word.start_seconds(), word.end_seconds()};
    PERSONA_RETURN_IF_ERROR(engine::ValidateWordTiming(timing));
    out.push_back(std::move(timing));
  }
  return out;
}

persona::v1::ChannelLayout LayoutFor(const OutputOptions& output) {
  persona::v1::ChannelLayout layout;
  const bool rot6d = WantsRot6d(output);
  layout.set_rotation_format(rot6d ? persona::v1::ROTATION_FORMAT_ROT6D : persona::v1::ROTATION_FORMAT_AXIS_ANGLE);
  layout.set_values_per_joint(rot6d ? 6 : 3);
  for (int joint = 1; joint <= 21; ++joint) layout.add_body_joint_names(motion::JointName(joint));
  for (int joint = 25; joint < motion::kNumJoints; ++joint) layout.add_hand_joint_names(motion::JointName(joint));
  layout.set_has_face(!output.omit_face());
  layout.set_num_expressions(output.omit_face() ? 0 : motion::kNumExpressions);
  return layout;
}

persona::v1::SessionStarted MakeSessionStarted(const std::string& session_id, const engine::Engine& engine,
                                               const engine::SessionOptions& options,
                                               const OutputOptions& output) {
  persona::v1::SessionStarted started;
  started.set_session_id(session_id);
  started.set_model_name(engine.model_config().name);
  started.set_frame_rate_hz(motion::kFrameRateHz);
  *started.mutable_layout() = LayoutFor(output);
  const std::vector<float>& betas = engine.speaker_betas(options.speaker_index);
  started.mutable_betas()->Add(betas.begin(), betas.end());
  started.set_profile(ToProto(options.profile.kind));
  started.set_window_frames(options.profile.plan.window_frames);
  started.set_hop_frames(options.profile.plan.hop_frames);
  for (motion::BodyPart part : motion::kAllBodyParts) {
    for (const model::StyleReference& reference : options.style_references) {
      if (reference.parts[static_cast<int>(part)]) {
        started.add_style_parts(ToProto(part));
        break;
      }
    }
  }
  return started;
}

void AppendFrames(const std::vector<engine::OutputFrame>& frames, const OutputOptions& output,
                  persona::v1::MotionFrames* out) {
  const bool rot6d = WantsRot6d(output);
  for (const engine::OutputFrame& frame : frames) {
    persona::v1::MotionFrame* proto = out->add_frames();
    proto->set_index(static_cast<uint64_t>(frame.index));
    proto->set_time_code_seconds(frame.time_code_seconds);
    const float* poses = frame.poses.data();
    AppendJoints(poses, 0, 1, rot6d, proto->mutable_global_orient());
    AppendJoints(poses, 1, 21, rot6d, proto->mutable_body_pose());
    AppendJoints(poses, motion::kLeftHandOffset / 3, 30, rot6d, proto->mutable_hand_pose());
    if (!output.omit_face()) {
      AppendJoints(poses, motion::kJawJoint, 1, rot6d, proto->mutable_jaw_pose());
      AppendJoints(poses, motion::kLeftEyeJoint, 2, rot6d, proto->mutable_eye_pose());
      proto->mutable_expressions()->Add(frame.expressions.begin(), frame.expressions.end());
    }
    proto->mutable_transl()->Add(frame.transl.begin(), frame.transl.end());
  }
}

persona::v1::StreamSummary MakeSummary(const engine::SessionSummary& summary, const model::ModelConfig& config) {
  persona::v1::StreamSummary proto;
  proto.set_frames(static_cast<uint64_t>(summary.frames));
  proto.set_audio_seconds(summary.audio_seconds);
  proto.set_compute_seconds(summary.compute_seconds);
  proto.set_first_frame_latency_seconds(summary.first_frame_latency_seconds);
  constexpr float kSmallestReportedWeight = 0.01f;
  std::vector<int> speakers;
  const std::vector<float>& weights = summary.style_resembled_speakers;
  for (int s = 0; s < static_cast<int>(weights.size()) && s < config.num_speakers(); ++s) {
    if (weights[s] >= kSmallestReportedWeight) speakers.push_back(s);
  }
  std::stable_sort(speakers.begin(), speakers.end(), [&](int a, int b) { return weights[a] > weights[b]; });
  for (int s : speakers) {
    persona::v1::SpeakerWeight* entry = proto.add_style_speakers();
    entry->set_speaker_id(config.speakers[s].id);
    entry->set_name(config.speakers[s].name);
    entry->set_weight(weights[s]);
  }
  return proto;
}

persona::v1::ModelInfo MakeModelInfo(const engine::Engine& engine, const ServerOptions& options) {
  const model::ModelConfig& config = engine.model_config();
  persona::v1::ModelInfo info;
  info.set_model_name(config.name);
  info.set_model_config(config.preset);
  info.set_server_version(Version());
  info.set_frame_rate_hz(motion::kFrameRateHz);
  for (const auto& speaker : config.speakers) {
    auto* s = info.add_speakers();
    s->set_id(speaker.id);
    s->set_name(speaker.name);
    s->set_has_default_style(speaker.has_default_style);
  }
  info.set_default_speaker_id(config.default_speaker_id);
  for (const engine::StreamProfile& profile : engine.profiles()) {
    auto* p = info.add_profiles();
    p->set_profile(ToProto(profile.kind));
    p->set_name(std::string(profile.name()));
    p->set_window_frames(profile.plan.window_frames);
    p->set_hop_frames(profile.plan.hop_frames);
    p->set_locked_prefix_tokens(profile.plan.locked_prefix_tokens());
    p->set_decoding_steps(profile.decoding.steps);
    p->set_algorithmic_latency_seconds(profile.plan.AlgorithmicLatencySeconds());
    p->set_body_delay_frames(static_cast<uint32_t>(profile.plan.body_delay_frames));
  }
  persona::v1::Limits* limits = info.mutable_limits();
  limits->set_max_sessions(options.max_sessions);
  limits->set_max_chunk_bytes(static_cast<uint32_t>(options.max_chunk_bytes));
  limits->set_min_sample_rate_hz(engine::kMinSampleRateHz);
  limits->set_max_sample_rate_hz(engine::kMaxSampleRateHz);
  limits->set_idle_timeout_seconds(options.idle_timeout_seconds);
  limits->set_max_stream_audio_seconds(options.max_stream_audio_seconds);
  limits->set_max_upload_bytes(static_cast<uint64_t>(options.max_upload_bytes));
  limits->set_max_style_frames(options.max_style_frames);
  limits->set_resume_window_seconds(options.resume_window_seconds);
  info.set_device(engine.device());
  info.set_precision(engine.precision());
  info.set_speech_encoder(config.speech.kind);
  return info;
}

}  // namespace persona::server
