#include "core/model/model_config.h"

#include <nlohmann/json.hpp>

#include <type_traits>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "core/util/status_macros.h"

namespace persona::model {
namespace {

using nlohmann::json;

// One table of (json key, member) per struct keeps both directions in step.
template <typename Struct, typename Fn>
void VisitRvq(Struct& c, Fn&& fn) {
  fn("width", c.width);
  fn("depth", c.depth);
  fn("dilation_growth", c.dilation_growth);
  fn("down_t", c.down_t);
  fn("code_dim", c.code_dim);
  fn("num_codes", c.num_codes);
  fn("num_quantizers", c.num_quantizers);
  fn("num_semantic_regions", c.num_semantic_regions);
  fn("active_regions", c.active_regions);
  fn("ema_decay", c.ema_decay);
  fn("quantize_dropout_prob", c.quantize_dropout_prob);
  fn("gumbel_tau0", c.gumbel_tau0);
  fn("kappa", c.kappa);
  fn("msaf_heads", c.msaf_heads);
  fn("cpa_layers", c.cpa_layers);
  fn("cpa_heads", c.cpa_heads);
  fn("phoneme_hidden", c.phoneme_hidden);
  fn("num_phonemes", c.num_phonemes);
  fn("num_semantic_classes", c.num_semantic_classes);
  fn("dropout", c.dropout);
  fn("upsample", c.upsample);
}

template <typename Struct, typename Fn>
void VisitTransformer(Struct& c, Fn&& fn) {
  fn("latent_dim", c.latent_dim);
  fn("num_layers", c.num_layers);
  fn("num_heads", c.num_heads);
  fn("ff_dim", c.ff_dim);
  fn("dropout", c.dropout);
}

template <typename Struct, typename Fn>
void VisitSpeech(Struct& c, Fn&& fn) {
  fn("kind", c.kind);
  fn("hidden", c.hidden);
  fn("whisper_state", c.whisper_state);
  fn("whisper_heads", c.whisper_heads);
  fn("whisper_layers", c.whisper_layers);
  fn("whisper_max_positions", c.whisper_max_positions);
}

template <typename Struct, typename Fn>
void VisitGeneration(Struct& c, Fn&& fn) {
  fn("steps", c.steps);
  fn("cmt_cfg_scale", c.cmt_cfg_scale);
  fn("srt_cfg_scale", c.srt_cfg_scale);
  fn("topk_filter", c.topk_filter);
  fn("temperature", c.temperature);
  fn("remask_alpha", c.remask_alpha);
  fn("remask_beta", c.remask_beta);
  fn("remask_random", c.remask_random);
  fn("smoc_sampling", c.smoc_sampling);
  fn("smoothing_frames", c.smoothing_frames);
}

template <typename Struct, typename Fn>
void VisitTop(Struct& c, Fn&& fn) {
  fn("name", c.name);
  fn("preset", c.preset);
  fn("window_frames", c.window_frames);
  fn("text_buckets", c.text_buckets);
  fn("default_speaker_id", c.default_speaker_id);
  fn("cmt_cond_drop_prob", c.cmt_cond_drop_prob);
  fn("srt_cond_drop_prob", c.srt_cond_drop_prob);
  fn("cmt_speech", c.cmt_speech);
  fn("cmt_speech_dropout", c.cmt_speech_dropout);
  fn("cmt_speech_hidden", c.cmt_speech_hidden);
  fn("face_path", c.face_path);
  fn("face_path_hidden", c.face_path_hidden);
  fn("face_path_dropout", c.face_path_dropout);
}

struct Writer {
  json* out;
  template <typename T>
  void operator()(const char* key, const T& value) {
    (*out)[key] = value;
  }
};

// Reads keys that are present; missing keys keep the preset's value, so
// configs written by older versions still load. Wrong types are errors.
struct Reader {
  const json* in;
  std::string section;
  absl::Status* status;
  template <typename T>
  void operator()(const char* key, T& value) {
    if (!status->ok() || !in->contains(key)) return;
    try {
      value = in->at(key).get<T>();
    } catch (const json::exception& e) {
      *status = absl::InvalidArgumentError(
          absl::StrCat("config.json: ", section, key, ": ", e.what()));
    }
  }
};

}  // namespace

bool DecodingOptions::operator==(const DecodingOptions& o) const {
  return steps == o.steps && cmt_cfg_scale == o.cmt_cfg_scale && srt_cfg_scale == o.srt_cfg_scale &&
         topk_filter == o.topk_filter && temperature == o.temperature && remask_alpha == o.remask_alpha &&
         remask_beta == o.remask_beta && remask_random == o.remask_random && smoc_sampling == o.smoc_sampling &&
         smoothing_frames == o.smoothing_frames;
}

int ModelConfig::SpeakerIndex(const std::string& speaker_id) const {
  for (size_t i = 0; i < speakers.size(); ++i) {
    if (speakers[i].id == speaker_id) return static_cast<int>(i);
  }
  return -1;
}

ModelConfig PaperConfig() {
  ModelConfig config;
  config.name = "persona-paper";
  config.preset = "paper";
  config.cmt = TransformerConfig{384, 8, 6, 1024, 0.2f};
  config.srt = TransformerConfig{384, 8, 6, 1024, 0.2f};
  config.speakers = {{"1", "speaker1", false}};
  config.default_speaker_id = "1";
  return config;
}

ModelConfig SmallConfig() {
  ModelConfig config;
  config.name = "persona-small";
  config.preset = "small";
  config.rvq.width = 64;
  config.rvq.code_dim = 48;
  config.rvq.num_codes = 256;
  config.rvq.msaf_heads = 4;
  config.rvq.cpa_heads = 4;
  config.rvq.phoneme_hidden = 48;
  config.cmt = TransformerConfig{96, 2, 4, 192, 0.1f};
  config.srt = TransformerConfig{96, 2, 4, 192, 0.1f};
  // 48 channels (64 before the face path): with the CMTs' own encoder the
  // RVQ-VAE's speech features feed only psi and MSAF, and the checkpoint
  // stays under 16 MB with the face path.
  config.speech.hidden = 48;
  config.rvq.upsample = "linear";
  config.cmt_speech = kCmtSpeechOwnEncoder;
  config.face_path = kFacePathSpeech;
  // A smaller hashed vocabulary keeps the checkpoint under 16 MB.
  config.text_buckets = 512;
  config.speakers = {{"1", "speaker1", false}};
  config.default_speaker_id = "1";
  return config;
}

absl::StatusOr<ModelConfig> PresetConfig(const std::string& preset) {
  if (preset == "small") return SmallConfig();
  if (preset == "paper") return PaperConfig();
  return absl::InvalidArgumentError(
      absl::StrCat("unknown model preset '", preset, "' (small or paper)"));
}

absl::Status ValidateConfig(const ModelConfig& c) {
  auto fail = [](absl::string_view field, absl::string_view why) {
    return absl::InvalidArgumentError(absl::StrCat("model config: ", field, " ", why));
  };
  if (c.rvq.width <= 0 || c.rvq.code_dim <= 0) return fail("rvq.width/code_dim", "must be > 0");
  if (c.rvq.num_quantizers < 1) return fail("rvq.num_quantizers", "must be >= 1");
  if (c.rvq.num_semantic_regions < c.rvq.active_regions || c.rvq.active_regions < 1) {
    return fail("rvq.active_regions", "must be in [1, num_semantic_regions]");
  }
  if (c.rvq.region_size() < 1) return fail("rvq.num_codes", "smaller than the region count");
  if (c.rvq.upsample != "nearest" && c.rvq.upsample != "linear") return fail("rvq.upsample", "must be nearest or linear");
  if (c.rvq.code_dim % c.rvq.msaf_heads != 0) return fail("rvq.msaf_heads", "must divide code_dim");
  if (c.rvq.code_dim % c.rvq.cpa_heads != 0) return fail("rvq.cpa_heads", "must divide code_dim");
  for (const auto* t : {&c.cmt, &c.srt}) {
    if (t->latent_dim % t->num_heads != 0) return fail("cmt/srt.num_heads", "must divide latent_dim");
    if (t->num_layers < 1) return fail("cmt/srt.num_layers", "must be >= 1");
  }
  if (c.window_frames % c.downsample_factor() != 0) {
    return fail("window_frames", "must be a multiple of the temporal downsampling");
  }
  if (c.speech.kind != "default" && c.speech.kind != "whisper_base") {
    return fail("speech.kind", "must be 'default' or 'whisper_base'");
  }
  if (c.cmt_speech != kCmtSpeechRvqEncoder && c.cmt_speech != kCmtSpeechOwnEncoder) {
    return fail("cmt_speech", absl::StrCat("must be '", kCmtSpeechRvqEncoder, "' or '", kCmtSpeechOwnEncoder, "'"));
  }
  if (!(c.cmt_speech_dropout >= 0 && c.cmt_speech_dropout < 1)) {
    return fail("cmt_speech_dropout", "must be in [0, 1)");
  }
  if (c.cmt_speech_hidden < 1) return fail("cmt_speech_hidden", "must be >= 1");
  if (c.face_path != kFacePathTokens && c.face_path != kFacePathSpeech) {
    return fail("face_path", absl::StrCat("must be '", kFacePathTokens, "' or '", kFacePathSpeech, "'"));
  }
  if (c.face_path_hidden < 1) return fail("face_path_hidden", "must be >= 1");
  if (!(c.face_path_dropout >= 0 && c.face_path_dropout < 1)) return fail("face_path_dropout", "must be in [0, 1)");
  if (c.speakers.empty()) return fail("speakers", "must list at least one speaker");
  if (c.SpeakerIndex(c.default_speaker_id) < 0) {
    return fail("default_speaker_id", "is not in speakers");
  }
  return ValidateDecoding(c.generation);
}

absl::Status ValidateDecoding(const DecodingOptions& d) {
  auto fail = [](absl::string_view field, absl::string_view why) {
    return absl::InvalidArgumentError(absl::StrCat("decoding: ", field, " ", why));
  };
  if (d.steps < 1 || d.steps > kMaxDecodingSteps) {
    return fail("steps", absl::StrCat("must be in [1, ", kMaxDecodingSteps, "]"));
  }
  if (!(d.cmt_cfg_scale >= 0) || !(d.srt_cfg_scale >= 0)) return fail("cmt/srt_cfg_scale", "must be >= 0");
  if (!(d.topk_filter >= 0 && d.topk_filter < 1)) return fail("topk_filter", "must be in [0, 1)");
  if (!(d.temperature > 0)) return fail("temperature", "must be > 0");
  if (!(d.remask_alpha >= 0) || !(d.remask_beta >= 0)) return fail("remask_alpha/beta", "must be >= 0");
  if (!(d.remask_random >= 0 && d.remask_random <= 1)) return fail("remask_random", "must be in [0, 1]");
  if (d.smoc_sampling != 0 && d.smoc_sampling != 1) return fail("smoc_sampling", "must be 0 or 1");
  if (!(d.smoothing_frames >= 0 && d.smoothing_frames <= 8)) return fail("smoothing_frames", "must be in [0, 8]");
  return absl::OkStatus();
}

std::string DecodingToString(const DecodingOptions& decoding) {
  std::vector<std::string> items;
  VisitGeneration(decoding, [&](const char* name, const auto& value) { items.push_back(absl::StrCat(name, "=", value)); });
  return absl::StrJoin(items, ",");
}

absl::Status ApplyDecodingOverrides(absl::string_view spec, DecodingOptions* decoding) {
  DecodingOptions updated = *decoding;
  for (absl::string_view item : absl::StrSplit(spec, ',', absl::SkipWhitespace())) {
    const std::pair<absl::string_view, absl::string_view> kv = absl::StrSplit(item, absl::MaxSplits('=', 1));
    const absl::string_view key = absl::StripAsciiWhitespace(kv.first);
    const absl::string_view text = absl::StripAsciiWhitespace(kv.second);
    bool known = false, parsed = false;
    VisitGeneration(updated, [&](const char* name, auto& value) {
      if (key != name) return;
      known = true;
      if constexpr (std::is_same_v<std::decay_t<decltype(value)>, int>) {
        parsed = absl::SimpleAtoi(text, &value);
      } else {
        parsed = absl::SimpleAtof(text, &value);
      }
    });
    if (!known) {
      std::vector<std::string> names;
      VisitGeneration(updated, [&](const char* name, auto&) { names.push_back(name); });
      return absl::InvalidArgumentError(absl::StrCat("decoding: unknown setting '", key, "' (known: ",
                                                     absl::StrJoin(names, ", "), ")"));
    }
    if (!parsed) return absl::InvalidArgumentError(absl::StrCat("decoding: ", key, "='", text, "' is not a number"));
  }
  PERSONA_RETURN_IF_ERROR(ValidateDecoding(updated));
  *decoding = updated;
  return absl::OkStatus();
}

std::string ConfigToJson(const ModelConfig& config) {
  json out;
  VisitTop(config, Writer{&out});
  json rvq, cmt, srt, speech, generation;
  VisitRvq(config.rvq, Writer{&rvq});
  VisitTransformer(config.cmt, Writer{&cmt});
  VisitTransformer(config.srt, Writer{&srt});
  VisitSpeech(config.speech, Writer{&speech});
  VisitGeneration(config.generation, Writer{&generation});
  out["rvq"] = rvq;
  out["cmt"] = cmt;
  out["srt"] = srt;
  out["speech"] = speech;
  out["generation"] = generation;
  json speakers = json::array();
  for (const SpeakerEntry& s : config.speakers) {
    speakers.push_back({{"id", s.id}, {"name", s.name}, {"has_default_style", s.has_default_style}});
  }
  out["speakers"] = speakers;
  return out.dump(2);
}

absl::StatusOr<ModelConfig> ConfigFromJson(const std::string& json_text) {
  json in;
  try {
    in = json::parse(json_text);
  } catch (const json::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("config.json: not JSON: ", e.what()));
  }
  if (!in.is_object()) return absl::InvalidArgumentError("config.json: not a JSON object");
  std::string preset = in.value("preset", std::string("small"));
  auto base = PresetConfig(preset);
  if (!base.ok()) return base.status();
  ModelConfig config = *base;
  // Configs written before cmt_speech / face_path existed were all trained
  // this way.
  config.cmt_speech = kCmtSpeechRvqEncoder;
  config.face_path = kFacePathTokens;
  config.rvq.upsample = "nearest";
  absl::Status status;
  VisitTop(config, Reader{&in, "", &status});
  auto section = [&](const char* key, auto visit, auto& target) {
    if (!status.ok() || !in.contains(key)) return;
    if (!in[key].is_object()) {
      status = absl::InvalidArgumentError(absl::StrCat("config.json: ", key, " is not an object"));
      return;
    }
    visit(target, Reader{&in[key], absl::StrCat(key, "."), &status});
  };
  section("rvq", [](auto& c, auto&& r) { VisitRvq(c, r); }, config.rvq);
  section("cmt", [](auto& c, auto&& r) { VisitTransformer(c, r); }, config.cmt);
  section("srt", [](auto& c, auto&& r) { VisitTransformer(c, r); }, config.srt);
  section("speech", [](auto& c, auto&& r) { VisitSpeech(c, r); }, config.speech);
  section("generation", [](auto& c, auto&& r) { VisitGeneration(c, r); }, config.generation);
  if (!status.ok()) return status;
  if (in.contains("speakers")) {
    config.speakers.clear();
    try {
      for (const json& s : in.at("speakers")) {
        config.speakers.push_back({s.at("id").get<std::string>(), s.value("name", std::string()),
                                   s.value("has_default_style", false)});
      }
    } catch (const json::exception& e) {
      return absl::InvalidArgumentError(absl::StrCat("config.json: speakers: ", e.what()));
    }
  }
  if (auto valid = ValidateConfig(config); !valid.ok()) return valid;
  return config;
}

}  // namespace persona::model
