#include "client/client_common.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <utility>

#include "absl/flags/flag.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"
#include "absl/time/clock.h"
#include "core/util/file_io.h"
#include "core/util/status_macros.h"

ABSL_FLAG(std::string, server, "localhost:50051", "persona-server address HOST:PORT");
ABSL_FLAG(double, timeout_seconds, 10.0, "Deadline of unary calls (info, health)");
ABSL_FLAG(std::string, tls_ca, "", "PEM root certificates: connect with TLS and verify the server");
ABSL_FLAG(std::string, tls_cert, "", "PEM client certificate chain (mutual TLS)");
ABSL_FLAG(std::string, tls_key, "", "PEM client private key (mutual TLS)");
ABSL_FLAG(std::string, speaker, "", "Speaker id (see 'info'); empty = the model's default");
ABSL_FLAG(std::string, style, "",
          "Style reference whose gestural style to follow: a BEAT2 npz (.npz) or a BVH mocap file (.bvh, any rig "
          "whose joints map to SMPL-X, retargeted by the server)");
ABSL_FLAG(std::string, style_upper, "", "Part-wise style: the upper body's own reference (.npz or .bvh)");
ABSL_FLAG(std::string, style_hands, "", "Part-wise style: the hands' own reference (.npz or .bvh)");
ABSL_FLAG(std::string, style_lower, "", "Part-wise style: the lower body's own reference (.npz or .bvh)");
ABSL_FLAG(std::string, profile, "quality", "quality, low_latency or live");
ABSL_FLAG(uint64_t, seed, 0, "Generation seed");
ABSL_FLAG(std::string, rotation, "axis_angle", "Rotation format of streamed frames: axis_angle or rot6d");
ABSL_FLAG(bool, omit_face, false, "Ask for frames without jaw, eyes and expressions");
ABSL_FLAG(bool, json, false, "Print a one-line JSON summary as the last line");

namespace persona::client {

absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel() {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 30000);
  const std::string ca = absl::GetFlag(FLAGS_tls_ca);
  const bool has_cert = !absl::GetFlag(FLAGS_tls_cert).empty(), has_key = !absl::GetFlag(FLAGS_tls_key).empty();
  if (has_cert != has_key) return absl::InvalidArgumentError("--tls_cert and --tls_key go together (mutual TLS)");
  if (ca.empty() && has_cert) {
    return absl::InvalidArgumentError("--tls_cert/--tls_key need --tls_ca (the server's root certificates)");
  }
  if (ca.empty()) {
    return grpc::CreateCustomChannel(absl::GetFlag(FLAGS_server), grpc::InsecureChannelCredentials(), args);
  }
  grpc::SslCredentialsOptions ssl;
  PERSONA_ASSIGN_OR_RETURN(ssl.pem_root_certs, ReadFileToString(ca));
  if (!absl::GetFlag(FLAGS_tls_cert).empty()) {
    PERSONA_ASSIGN_OR_RETURN(ssl.pem_cert_chain, ReadFileToString(absl::GetFlag(FLAGS_tls_cert)));
    PERSONA_ASSIGN_OR_RETURN(ssl.pem_private_key, ReadFileToString(absl::GetFlag(FLAGS_tls_key)));
  }
  return grpc::CreateCustomChannel(absl::GetFlag(FLAGS_server), grpc::SslCredentials(ssl), args);
}

std::shared_ptr<grpc::Channel> MakeChannelOrReport() {
  auto channel = MakeChannel();
  if (!channel.ok()) {
    std::fprintf(stderr, "%s\n", channel.status().ToString().c_str());
    return nullptr;
  }
  return *std::move(channel);
}

std::chrono::system_clock::time_point UnaryDeadline() {
  return absl::ToChronoTime(absl::Now() + absl::Seconds(absl::GetFlag(FLAGS_timeout_seconds)));
}

double Percentile(std::vector<double> values, double p) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  const double rank = p / 100.0 * static_cast<double>(values.size() - 1);
  const size_t low = static_cast<size_t>(rank);
  const size_t high = std::min(low + 1, values.size() - 1);
  return values[low] + (rank - static_cast<double>(low)) * (values[high] - values[low]);
}

absl::Status ReadStyleReference(const std::string& path, persona::v1::StyleReference* reference) {
  const std::string extension = absl::AsciiStrToLower(std::filesystem::path(path).extension().string());
  if (extension != ".npz" && extension != ".bvh") {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": a style reference is a BEAT2 .npz or a .bvh file, not '", extension, "'"));
  }
  PERSONA_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path));
  if (extension == ".bvh") {
    reference->set_bvh(std::move(bytes));
  } else {
    reference->set_beat2_npz(std::move(bytes));
  }
  return absl::OkStatus();
}

std::vector<std::string> StyledPartNames(const persona::v1::SessionStarted& started) {
  std::vector<std::string> names;
  for (int part : started.style_parts()) {
    std::string name = absl::AsciiStrToLower(persona::v1::BodyPart_Name(static_cast<persona::v1::BodyPart>(part)));
    names.emplace_back(absl::StripPrefix(name, "body_part_"));
  }
  return names;
}

std::string ResembledSpeakersText(const persona::v1::StreamSummary& summary) {
  std::vector<std::string> entries;
  for (const persona::v1::SpeakerWeight& speaker : summary.style_speakers()) {
    entries.push_back(absl::StrFormat("%s %.2f", speaker.name().empty() ? speaker.speaker_id() : speaker.name(),
                                      speaker.weight()));
  }
  return absl::StrJoin(entries, ", ");
}

absl::Status FillGenerationOptions(persona::v1::GenerationOptions* options) {
  options->set_speaker_id(absl::GetFlag(FLAGS_speaker));
  if (const std::string style = absl::GetFlag(FLAGS_style); !style.empty()) {
    PERSONA_RETURN_IF_ERROR(ReadStyleReference(style, options->mutable_style()));
  }
  const std::pair<persona::v1::BodyPart, std::string> part_styles[] = {
      {persona::v1::BODY_PART_UPPER, absl::GetFlag(FLAGS_style_upper)},
      {persona::v1::BODY_PART_HANDS, absl::GetFlag(FLAGS_style_hands)},
      {persona::v1::BODY_PART_LOWER, absl::GetFlag(FLAGS_style_lower)}};
  for (const auto& [part, path] : part_styles) {
    if (path.empty()) continue;
    persona::v1::PartStyle* part_style = options->add_part_styles();
    part_style->set_part(part);
    PERSONA_RETURN_IF_ERROR(ReadStyleReference(path, part_style->mutable_style()));
  }
  const std::string profile = absl::GetFlag(FLAGS_profile);
  if (profile == "quality") {
    options->set_profile(persona::v1::PROFILE_QUALITY);
  } else if (profile == "low_latency") {
    options->set_profile(persona::v1::PROFILE_LOW_LATENCY);
  } else if (profile == "live") {
    options->set_profile(persona::v1::PROFILE_LIVE);
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("--profile must be quality, low_latency or live, got '", profile, "'"));
  }
  options->set_seed(absl::GetFlag(FLAGS_seed));
  const std::string rotation = absl::GetFlag(FLAGS_rotation);
  if (rotation == "rot6d") {
    options->mutable_output()->set_rotation_format(persona::v1::ROTATION_FORMAT_ROT6D);
  } else if (rotation == "axis_angle") {
    options->mutable_output()->set_rotation_format(persona::v1::ROTATION_FORMAT_AXIS_ANGLE);
  } else {
    return absl::InvalidArgumentError(absl::StrCat("--rotation must be axis_angle or rot6d, got '", rotation, "'"));
  }
  options->mutable_output()->set_omit_face(absl::GetFlag(FLAGS_omit_face));
  return absl::OkStatus();
}

bool JsonOutput() { return absl::GetFlag(FLAGS_json); }

}  // namespace persona::client
