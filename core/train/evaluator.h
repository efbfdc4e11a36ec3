// persona-eval's engine: the paper's objective metrics (Appendix D) for a
// model directory on held-out BEAT2 data, next to the ground truth and two
// trivial baselines measured the same way:
//   * RVQ-VAE reconstruction: JRMSE per part and weighted, NBC;
//   * generation through the serving engine (a Session per run, as a
//     client's stream: the quality profile's W 128, S 96, 8-token locked
//     prefix and Hann overlap-add, then post-processing; and the
//     low_latency and live profiles), several seeded runs: FGD on the RVQ-VAE
//     encoder's concatenated part latents, BC, L1 diversity, JRMSE against
//     the truth;
//   * for every row the listening measures (lip sync, beat alignment gain,
//     jitter, join visibility, rest in silence) per sequence and overall;
//   * baselines: the training data's mean pose held still, and the first
//     training clip replayed from its start;
//   * the disentanglement probe: linear classifiers predicting the speaker
//     from content latents and from style latents (not applicable with
//     fewer than two speakers).
// Results go to a table (markdown, CSV, JSON) and PNG plots.
//
// Torch-free header; RunEvaluation blocks the calling thread, libtorch
// errors become absl::Status.
#ifndef PERSONA_CORE_TRAIN_EVALUATOR_H_
#define PERSONA_CORE_TRAIN_EVALUATOR_H_

#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/train/metrics.h"
#include "core/train/training_set.h"

namespace persona::train {

struct EvalOptions {
  std::string model_dir;
  // FGD features from this model's RVQ-VAE encoder instead of the evaluated
  // model's: each model's encoder has its own latent scale, so FGDs of two
  // models compare only through one fixed encoder. Empty = the evaluated one.
  std::string fgd_model_dir;
  DataSource data;             // Training range (probe, baselines) and held-out range.
  std::string mean_velocity;   // BEAT2 mean_vel_smplxflame_30.npy; empty = from the held-out truth.
  std::string out_dir;         // eval.md, eval.csv, eval.json, part_errors.png (and training_curves.png).
  std::string train_log;       // persona-train's train_log.csv to plot; empty = no curves.
  std::string device = "cpu";
  uint64_t seed = 1;
  int generation_runs = 5;     // The paper reports mean and std over five runs.
  // "key=value,..." over the model's decoding settings (model::ApplyDecodingOverrides).
  std::string decoding_overrides;
  BeatConsistencyOptions bc;
  bool update_model_card = false;  // Replace the card's evaluation section.
};

// One number with its spread; `available` false = not computed (the note says why).
struct MetricValue {
  bool available = false;
  double mean = 0;
  double std = 0;
  std::string note;
};

// The metric columns, in table order: jrmse_upper, jrmse_hands,
// jrmse_lower, jrmse_face, jrmse, fgd, bc, nbc, l1div.
const std::vector<std::string>& EvalMetricNames();
// FGD of each part's latents alone: fgd_upper, fgd_hands, fgd_lower,
// fgd_face (in the rows' metrics, CSV and JSON; a diagnostic table).
const std::vector<std::string>& PartFgdNames();
// Whether a larger value of the metric is better.
bool HigherIsBetter(const std::string& metric);

// The listening measures (listening_metrics.h; docs/training.md), in table
// order: jaw_rms_r, mouth_r, beat_gain, jitter_upper, jitter_hands,
// jitter_lower, wrist_3_8hz, join_quality, join_low_latency, join_live,
// silence_speed_ratio (long silences inside the clips, where there are
// any), silence10_speed_ratio and silence10_jaw_ratio (generation only: the
// clip's audio with 10 s of digital silence inserted at its middle).
const std::vector<std::string>& ListeningMetricNames();

struct EvalRow {
  std::string name;  // "ground truth", "RVQ-VAE reconstruction", ...
  std::map<std::string, MetricValue> metrics;
  // Listening measures overall and per held-out sequence (EvalReport's
  // sequence order).
  std::map<std::string, MetricValue> listening;
  std::vector<std::map<std::string, MetricValue>> listening_by_sequence;
};

// Speaker accuracy of a linear probe per latent kind and part.
struct ProbeResult {
  bool applicable = false;
  std::string reason;  // Why not, when not applicable.
  int num_speakers = 0;
  double chance = 0;
  // "content" / "style" -> part ("upper", "hands", "lower", "all") -> accuracy.
  std::map<std::string, std::map<std::string, double>> accuracy;
};

// Whose style a generation took: a speaker classifier trained on real
// training motion of every training speaker labels motion generated for one
// fixed audio and the model's default speaker, conditioned on each
// speaker's held-out reference clip in turn; and how that motion's
// statistics move from the unconditioned generation toward the reference
// speaker's real ones.
struct StyleProbeResult {
  bool applicable = false;
  std::string reason;  // Why not, when not applicable.
  double chance = 0;
  double real_accuracy = 0;       // The classifier on real held-out windows (a sanity check).
  double generated_accuracy = 0;  // Mean over reference speakers.
  double id_accuracy = 0;         // Mean over speakers of Speaker::id_accuracy.
  std::string audio_clip;         // The held-out clip whose audio every run speaks.
  int window_frames = 0;
  // Real / generated-with-reference / generated-without statistics.
  struct MotionStats {
    double wrist_speed = 0;   // Mean wrist speed, m/s.
    double hand_height = 0;   // Mean wrist height over the pelvis, m.
    double amplitude = 0;     // Std of the wrists' positions about the pelvis, m.
  };
  struct Speaker {
    std::string name;
    std::string reference_clip;  // Held-out clip used as the reference.
    std::string parts;           // The styled parts it drives, e.g. "upper, lower".
    // Whom the model judged the reference to resemble (the speakers the
    // driven parts' CMTs follow), e.g. "oliver 0.98, chemistry 0.01".
    std::string resembles;
    int windows = 0;             // Generated windows classified.
    double accuracy = 0;         // Share labelled as this speaker.
    // The same audio generated as this speaker (its speaker_id, no
    // reference): the share labelled as it. What the CMT's speaker
    // embedding alone gives, beside what the reference gives.
    double id_accuracy = 0;
    MotionStats real, referenced, unreferenced;
    int stats_closer = 0;        // Of the 3 statistics, how many the reference moved toward the real ones.
  };
  std::vector<Speaker> speakers;
};

struct EvalReport {
  std::string model_dir;
  int sequences = 0;
  int frames = 0;
  std::vector<std::string> sequence_names;  // Held-out clip ids.
  std::vector<EvalRow> rows;
  ProbeResult probe;
  StyleProbeResult style_probe;
  // Per metric, which baselines the generation (and reconstruction) beat.
  std::vector<std::string> comparisons;
  std::vector<std::string> notes;

  const EvalRow* Row(const std::string& name) const;
  std::string Markdown() const;
  std::string Csv() const;
  std::string Json() const;
};

// Row names.
inline constexpr char kGroundTruthRow[] = "ground truth";
inline constexpr char kReconstructionRow[] = "RVQ-VAE reconstruction";
inline constexpr char kGenerationRow[] = "generation";  // The quality profile.
inline constexpr char kLowLatencyRow[] = "generation, low_latency profile";
inline constexpr char kLiveRow[] = "generation, live profile";
inline constexpr char kMeanPoseRow[] = "baseline: mean pose";
inline constexpr char kReplayRow[] = "baseline: training clip replay";
// Not a baseline: the replay from kReplayOffsets evenly spaced start frames
// of the training clip (the first is kReplayRow's), mean and std over them.
// It shows how much the replay baseline owes to where the clip starts.
inline constexpr char kReplayOffsetsRow[] = "diagnostic: replay from 5 offsets";
inline constexpr int kReplayOffsets = 5;

absl::StatusOr<EvalReport> RunEvaluation(const EvalOptions& options);

// Frechet distance between the Gaussians fitted to two feature sets
// (rows x dims, row-major): |mu_a - mu_b|^2 + tr(Sa) + tr(Sb)
// - 2 tr((Sa^1/2 Sb Sa^1/2)^1/2), in double through symmetric
// eigendecompositions (so the matrix root is real). INVALID_ARGUMENT for
// fewer than two rows or mismatched dims.
absl::StatusOr<double> FrechetDistance(const std::vector<float>& a, const std::vector<float>& b, int dims);

}  // namespace persona::train

#endif  // PERSONA_CORE_TRAIN_EVALUATOR_H_
