#include "core/data/synthetic_dataset.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/audio/features.h"
#include "core/data/textgrid.h"
#include "core/motion/motion_clip.h"
#include "core/motion/smplx_layout.h"
#include "core/util/file_io.h"
#include "core/util/status_macros.h"

namespace persona::data {
namespace {

constexpr double kTwoPi = 6.283185307179586;
constexpr const char* kSpeakerNames[] = {"wayne", "scott", "solomon", "lawrence", "stewart", "carla",
                                         "sophie", "miranda", "kieks", "nidal", "zhao", "lu"};

// SplitMix64: portable, so a seed gives the same dataset with any standard
// library (std::normal_distribution and friends are implementation-defined).
class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(seed) {}
  double Uniform() {
    uint64_t z = (state_ += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    z ^= z >> 31;
    return static_cast<double>(z >> 11) * (1.0 / 9007199254740992.0);
  }
  double Uniform(double low, double high) { return low + (high - low) * Uniform(); }

 private:
  uint64_t state_;
};

struct LexiconEntry {
  const char* word;
  std::vector<const char*> phones;
};

const std::vector<LexiconEntry>& Lexicon() {
  static const std::vector<LexiconEntry>* const lexicon = new std::vector<LexiconEntry>{
      {"hello", {"HH", "AH0", "L", "OW1"}}, {"world", {"W", "ER1", "L", "D"}},
      {"yes", {"Y", "EH1", "S"}},           {"this", {"DH", "IH1", "S"}},
      {"is", {"IH1", "Z"}},                 {"great", {"G", "R", "EY1", "T"}},
      {"gesture", {"JH", "EH1", "S", "CH", "ER0"}}, {"we", {"W", "IY1"}},
      {"talk", {"T", "AO1", "K"}},          {"now", {"N", "AW1"}},
      {"big", {"B", "IH1", "G"}},           {"small", {"S", "M", "AO1", "L"}},
      {"there", {"DH", "EH1", "R"}},        {"you", {"Y", "UW1"}},
      {"think", {"TH", "IH1", "NG", "K"}},  {"really", {"R", "IY1", "L", "IY0"}},
  };
  return *lexicon;
}

// Speaker-specific style: what a model should learn to tell speakers apart.
struct SpeakerStyle {
  std::string name;
  double stroke_amplitude_rad;  // Elbow stroke size.
  double word_gap_s;            // Mean pause between words (tempo).
  int dominant_hand;            // 0 = left, 1 = right.
  double pitch_hz;
  double sway_hz;
  double sway_rad;
  double rest_elbow_rad;
  float betas[10];
};

SpeakerStyle StyleFor(int speaker, Rng& rng) {
  SpeakerStyle style;
  style.name = kSpeakerNames[(speaker - 1) % (sizeof(kSpeakerNames) / sizeof(kSpeakerNames[0]))];
  style.stroke_amplitude_rad = 0.35 + 0.25 * ((speaker - 1) % 3) + rng.Uniform(0.0, 0.05);
  style.word_gap_s = 0.08 + 0.06 * ((speaker - 1) % 4) + rng.Uniform(0.0, 0.02);
  style.dominant_hand = speaker % 2;
  style.pitch_hz = 100.0 + 35.0 * ((speaker - 1) % 4) + rng.Uniform(0.0, 10.0);
  style.sway_hz = 0.15 + 0.1 * rng.Uniform();
  style.sway_rad = 0.03 + 0.04 * rng.Uniform();
  style.rest_elbow_rad = 0.2 + 0.3 * rng.Uniform();
  for (float& beta : style.betas) beta = static_cast<float>(rng.Uniform(-1.0, 1.0));
  return style;
}

enum class SemKind { kBeat, kDeictic, kIconic, kMetaphoric };

struct Word {
  double start_s;
  double end_s;
  int lexicon_index;
  SemKind kind;
};

std::vector<Word> PlanWords(double clip_seconds, const SpeakerStyle& style, Rng& rng) {
  std::vector<Word> words;
  double t = rng.Uniform(0.2, 0.5);
  int until_pause = 5 + static_cast<int>(rng.Uniform() * 4);
  while (true) {
    const double duration = rng.Uniform(0.18, 0.32);
    if (t + duration > clip_seconds - 0.25) break;
    const double r = rng.Uniform();
    const SemKind kind = r < 0.65 ? SemKind::kBeat : r < 0.8 ? SemKind::kDeictic : r < 0.92 ? SemKind::kIconic
                                                                                          : SemKind::kMetaphoric;
    words.push_back({t, t + duration, static_cast<int>(rng.Uniform() * Lexicon().size()), kind});
    t += duration + style.word_gap_s * rng.Uniform(0.5, 1.5);
    if (--until_pause == 0) {
      t += rng.Uniform(0.4, 0.7);
      until_pause = 5 + static_cast<int>(rng.Uniform() * 4);
    }
  }
  return words;
}

double KindScale(SemKind kind) {
  switch (kind) {
    case SemKind::kBeat:
      return 1.0;
    case SemKind::kDeictic:
      return 1.5;
    case SemKind::kIconic:
      return 2.0;
    case SemKind::kMetaphoric:
      return 2.5;
  }
  return 1.0;
}

// Loudness envelope of the voice at time t: a 10 ms attack at each word's
// onset, then an exponential decay over the word.
double VoiceEnvelope(const std::vector<Word>& words, double t) {
  for (const Word& word : words) {
    if (t < word.start_s || t >= word.end_s) continue;
    const double local = t - word.start_s;
    const double duration = word.end_s - word.start_s;
    const double release = std::min(1.0, (word.end_s - t) / 0.02);
    return std::min(1.0, local / 0.01) * std::exp(-2.5 * local / duration) * release;
  }
  return 0.0;
}

std::vector<float> SynthesizeAudio(const std::vector<Word>& words, const SpeakerStyle& style, double clip_seconds,
                                   Rng& rng) {
  const int64_t n = std::llround(clip_seconds * audio::kSampleRateHz);
  std::vector<float> samples(static_cast<size_t>(n));
  // Room noise 60 dB below the voice.
  for (int64_t i = 0; i < n; ++i) samples[i] = static_cast<float>(0.0005 * rng.Uniform(-1.0, 1.0));
  for (const Word& word : words) {
    const double f0 = style.pitch_hz * rng.Uniform(0.9, 1.15);
    const int64_t first = static_cast<int64_t>(word.start_s * audio::kSampleRateHz);
    const int64_t last = std::min<int64_t>(n, static_cast<int64_t>(word.end_s * audio::kSampleRateHz));
    for (int64_t i = first; i < last; ++i) {
      const double t = static_cast<double>(i) / audio::kSampleRateHz;
      const double local = t - word.start_s;
      // A broadband consonant burst opens the word, then a vowel: harmonics
      // up to ~4 kHz with 1/h roll-off and a gliding pitch.
      const double burst = local < 0.03 ? 0.15 * (1.0 - local / 0.03) * rng.Uniform(-1.0, 1.0) : 0.0;
      const double phase = kTwoPi * f0 * (local + 0.15 * local * local);
      double voice = 0.0;
      for (int h = 1; h * f0 < 4000.0; ++h) voice += std::sin(h * phase) / h;
      samples[i] += static_cast<float>(burst + 0.22 * VoiceEnvelope(words, t) * voice);
    }
  }
  return samples;
}

motion::MotionClip SynthesizeMotion(const std::vector<Word>& words, const SpeakerStyle& style, int num_frames,
                                    Rng& rng) {
  motion::MotionClip clip = motion::ZeroMotionClip(num_frames);
  std::copy(std::begin(style.betas), std::end(style.betas), clip.betas.begin());
  const double phase_a = rng.Uniform(0.0, kTwoPi), phase_b = rng.Uniform(0.0, kTwoPi);
  const double offset_z = rng.Uniform(-0.3, 0.3);
  const int dominant_wrist = style.dominant_hand == 0 ? 20 : 21;
  for (int f = 0; f < num_frames; ++f) {
    const double t = static_cast<double>(f) / motion::kFrameRateHz;
    // Arm strokes peak 80 ms after each word onset, scaled by the word's
    // semantic kind: speed peaks straddle the audio onsets.
    double stroke = 0.0;
    for (const Word& word : words) {
      const double u = (t - (word.start_s + 0.08)) / 0.09;
      if (std::abs(u) < 4.0) stroke += KindScale(word.kind) * std::exp(-u * u);
    }
    float* pose = &clip.poses[static_cast<size_t>(f) * motion::kPoseDims];
    auto set = [pose](int joint, double x, double y, double z) {
      pose[3 * joint] = static_cast<float>(x);
      pose[3 * joint + 1] = static_cast<float>(y);
      pose[3 * joint + 2] = static_cast<float>(z);
    };
    const double sway = style.sway_rad * std::sin(kTwoPi * style.sway_hz * t + phase_a);
    const double slow = std::sin(kTwoPi * 0.11 * t + phase_b);
    set(0, 0.02 * slow, 0.5 * sway, 0.0);                      // Pelvis yaw.
    set(1, -0.05, 0.0, 0.05 + 0.3 * sway);                      // Hips.
    set(2, -0.05, 0.0, -0.05 + 0.3 * sway);
    set(4, 0.08, 0.0, 0.0);                                     // Knees.
    set(5, 0.08, 0.0, 0.0);
    for (int spine : {3, 6, 9}) set(spine, 0.02 + 0.3 * sway * slow, 0.4 * sway, 0.3 * sway);
    set(12, 0.05 * stroke * style.stroke_amplitude_rad, 0.2 * sway, 0.0);  // Neck.
    set(15, 0.1 * stroke * style.stroke_amplitude_rad, 0.3 * sway, 0.0);   // Head nods with strokes.
    // Arms hang down from the T-pose; the dominant one strokes.
    const double left_scale = style.dominant_hand == 0 ? 1.0 : 0.25;
    const double right_scale = style.dominant_hand == 1 ? 1.0 : 0.25;
    const double amplitude = style.stroke_amplitude_rad;
    set(16, 0.0, -0.2 * left_scale * amplitude * stroke, -1.15 + 0.3 * left_scale * amplitude * stroke);
    set(17, 0.0, 0.2 * right_scale * amplitude * stroke, 1.15 - 0.3 * right_scale * amplitude * stroke);
    set(18, 0.0, -(style.rest_elbow_rad + left_scale * amplitude * stroke), 0.0);
    set(19, 0.0, style.rest_elbow_rad + right_scale * amplitude * stroke, 0.0);
    set(dominant_wrist, 0.2 * amplitude * stroke, 0.0, 0.1 * slow);
    // Fingers curl a little, more during strokes on the dominant hand.
    for (int joint = 25; joint < motion::kNumJoints; ++joint) {
      const bool dominant = (joint < 40) == (style.dominant_hand == 0);
      const double curl = 0.15 + 0.05 * slow + (dominant ? 0.1 * stroke : 0.0);
      const bool thumb = (joint - 25) % 15 >= 12;
      set(joint, thumb ? 0.1 : 0.0, thumb ? 0.2 * curl : 0.0, (joint < 40 ? -1.0 : 1.0) * curl);
    }
    // The jaw opens with the voice; eyes stay at rest.
    const double envelope = VoiceEnvelope(words, t);
    set(motion::kJawJoint, 0.25 * envelope, 0.0, 0.0);
    float* expression = &clip.expressions[static_cast<size_t>(f) * motion::kNumExpressions];
    expression[0] = static_cast<float>(1.5 * envelope);
    expression[1] = static_cast<float>(0.4 * slow);
    for (int k = 2; k < 10; ++k) expression[k] = static_cast<float>(0.1 * style.betas[k] + 0.05 * sway);
    double* trans = &clip.trans[static_cast<size_t>(f) * 3];
    trans[0] = 0.03 * std::sin(kTwoPi * 0.05 * t + phase_a);
    trans[1] = 1.29 + 0.004 * std::sin(kTwoPi * 0.3 * t);
    trans[2] = offset_z + 0.02 * std::sin(kTwoPi * 0.07 * t + phase_b);
  }
  return clip;
}

TextGrid MakeTextGrid(const std::vector<Word>& words, double clip_seconds) {
  TextGrid grid;
  grid.xmax = clip_seconds;
  TextGridTier word_tier{"words", true, 0.0, clip_seconds, {}};
  TextGridTier phone_tier{"phones", true, 0.0, clip_seconds, {}};
  double cursor = 0.0;
  for (const Word& word : words) {
    if (word.start_s > cursor) {
      word_tier.intervals.push_back({cursor, word.start_s, ""});
      phone_tier.intervals.push_back({cursor, word.start_s, cursor == 0.0 ? "sil" : "sp"});
    }
    const LexiconEntry& entry = Lexicon()[word.lexicon_index];
    word_tier.intervals.push_back({word.start_s, word.end_s, entry.word});
    const double step = (word.end_s - word.start_s) / entry.phones.size();
    for (size_t p = 0; p < entry.phones.size(); ++p) {
      const double end = p + 1 == entry.phones.size() ? word.end_s : word.start_s + step * (p + 1);
      phone_tier.intervals.push_back({word.start_s + step * p, end, entry.phones[p]});
    }
    cursor = word.end_s;
  }
  if (cursor < clip_seconds) {
    word_tier.intervals.push_back({cursor, clip_seconds, ""});
    phone_tier.intervals.push_back({cursor, clip_seconds, "sil"});
  }
  grid.tiers = {std::move(word_tier), std::move(phone_tier)};
  return grid;
}

std::string MakeSemFile(const std::vector<Word>& words) {
  std::string out;
  for (size_t i = 0; i < words.size(); ++i) {
    const Word& word = words[i];
    const char* name = "01_beat_align";
    double score = 0.1;
    switch (word.kind) {
      case SemKind::kBeat:
        break;
      case SemKind::kDeictic:
        name = "02_deictic_l";
        score = 0.3;
        break;
      case SemKind::kIconic:
        name = "03_iconic_m";
        score = 0.6;
        break;
      case SemKind::kMetaphoric:
        name = "04_metaphoric_h";
        score = 0.9;
        break;
    }
    const double start = std::max(0.0, word.start_s - 0.05);
    const double end = word.end_s + 0.15;
    absl::StrAppendFormat(&out, "%s\t%.3f\t%.3f\t%.3f\t%.1f\t%s\n", name, start, end, end - start, score,
                          Lexicon()[word.lexicon_index].word);
  }
  return out;
}

const char* SplitFor(int clip, int clips_per_speaker) {
  if (clip == 0) return "test";
  if (clip == 1) return "val";
  if (clips_per_speaker >= 5 && clip == clips_per_speaker - 1) return "additional";
  return "train";
}

absl::Status MakeDirectory(const std::string& path) {
  std::error_code error;
  std::filesystem::create_directories(path, error);
  if (error) return absl::InternalError(absl::StrCat(path, ": cannot create directory: ", error.message()));
  return absl::OkStatus();
}

}  // namespace

absl::Status WriteSyntheticBeat2Dataset(const std::string& dir, const SyntheticDatasetOptions& options,
                                        std::vector<SyntheticClipInfo>* clips) {
  if (options.num_speakers < 1 || options.num_speakers > 64 || options.clips_per_speaker < 1 ||
      options.clips_per_speaker > 1000 || !(options.clip_seconds >= 1.0 && options.clip_seconds <= 600.0) ||
      options.omit_textgrid_every < 0 || options.omit_sem_every < 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "synthetic dataset: options out of range (speakers %d, clips %d, seconds %g)", options.num_speakers,
        options.clips_per_speaker, options.clip_seconds));
  }
  for (const char* sub : {"", "/smplxflame_30", "/wave16k", "/textgrid", "/sem"}) {
    PERSONA_RETURN_IF_ERROR(MakeDirectory(dir + sub));
  }
  if (clips != nullptr) clips->clear();
  std::string split = "id,type\n";
  int clip_counter = 0;
  for (int speaker = 1; speaker <= options.num_speakers; ++speaker) {
    Rng style_rng(options.seed * 1000003ULL + speaker);
    const SpeakerStyle style = StyleFor(speaker, style_rng);
    for (int k = 0; k < options.clips_per_speaker; ++k, ++clip_counter) {
      Rng rng(options.seed * 7919ULL + speaker * 104729ULL + k);
      SyntheticClipInfo info;
      info.speaker_id = speaker;
      info.id = absl::StrCat(speaker, "_", style.name, "_0_", k + 1, "_", k + 1);
      info.split = SplitFor(k, options.clips_per_speaker);
      const std::vector<Word> words = PlanWords(options.clip_seconds, style, rng);
      for (const Word& word : words) info.word_onsets_s.push_back(word.start_s);
      const std::vector<float> samples = SynthesizeAudio(words, style, options.clip_seconds, rng);
      const int num_frames = static_cast<int>(audio::NumMotionFrames(static_cast<int64_t>(samples.size())));
      const motion::MotionClip motion = SynthesizeMotion(words, style, num_frames, rng);

      PERSONA_RETURN_IF_ERROR(motion::WriteBeat2Npz(absl::StrCat(dir, "/smplxflame_30/", info.id, ".npz"), motion));
      audio::AudioBuffer buffer{audio::kSampleRateHz, 1, samples};
      PERSONA_RETURN_IF_ERROR(audio::WriteAudioFile(absl::StrCat(dir, "/wave16k/", info.id, ".wav"), buffer,
                                                    options.audio_format));
      info.has_textgrid = options.omit_textgrid_every == 0 || (clip_counter + 1) % options.omit_textgrid_every != 0;
      if (info.has_textgrid) {
        PERSONA_RETURN_IF_ERROR(WriteStringToFile(absl::StrCat(dir, "/textgrid/", info.id, ".TextGrid"),
                                                  SerializeTextGrid(MakeTextGrid(words, options.clip_seconds))));
      }
      info.has_sem = options.omit_sem_every == 0 || (clip_counter + 1) % options.omit_sem_every != 0;
      if (info.has_sem) {
        PERSONA_RETURN_IF_ERROR(WriteStringToFile(absl::StrCat(dir, "/sem/", info.id, ".txt"), MakeSemFile(words)));
      }
      absl::StrAppend(&split, info.id, ",", info.split, "\n");
      if (clips != nullptr) clips->push_back(std::move(info));
    }
  }
  return WriteStringToFile(dir + "/train_test_split.csv", split);
}

}  // namespace persona::data
