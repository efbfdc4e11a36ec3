#include "core/engine/engine.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"

namespace persona::engine {

absl::Status ValidateSessionOptions(const SessionOptions& options, const model::ModelConfig& config) {
  PERSONA_RETURN_IF_ERROR(ValidateAudioFormat(options.audio.sample_rate_hz, options.audio.num_channels));
  if (options.speaker_index < 0 || options.speaker_index >= config.num_speakers()) {
    return absl::InvalidArgumentError(absl::StrCat("speaker index ", options.speaker_index, " out of range"));
  }
  PERSONA_RETURN_IF_ERROR(options.profile.plan.Validate());
  if (options.profile.plan.window_frames != config.window_frames) {
    return absl::InvalidArgumentError("profile window does not match the model's window");
  }
  for (const model::StyleReference& reference : options.style_references) {
    PERSONA_RETURN_IF_ERROR(model::ValidateStyleClip(reference.clip, "style reference"));
  }
  if (options.resume) {
    PERSONA_RETURN_IF_ERROR(ValidateCheckpoint(*options.resume, options.profile.plan, config));
    if (options.resume->seed != options.seed) return absl::InvalidArgumentError("the checkpoint's seed is not the session's");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<Engine>> Engine::Create(std::unique_ptr<model::GestureModel> model,
                                                       const EngineOptions& options, EngineObserver* observer) {
  if (model == nullptr) return absl::InvalidArgumentError("no model");
  if (options.max_sessions < 1 || options.worker.max_batch_size < 1) {
    return absl::InvalidArgumentError("max_sessions and max_batch_size must be >= 1");
  }
  // Each session has at most one job waiting (its style, then one window at
  // a time), so admission at max_sessions keeps the queue within its bound:
  // a full queue never fails a running session.
  if (options.worker.max_queued_jobs < options.max_sessions) {
    return absl::InvalidArgumentError(absl::StrCat("max_queued_jobs (", options.worker.max_queued_jobs,
                                                   ") must be at least max_sessions (", options.max_sessions, ")"));
  }
  for (const StreamProfile& profile : BuiltInProfiles(model->config())) {
    PERSONA_RETURN_IF_ERROR(Annotate(profile.plan.Validate(), absl::StrCat("profile ", profile.name())));
  }
  std::shared_ptr<const WindowCostModel> costs;
  if (options.admission.max_live_busy_share > 0) {
    // Here, while no worker owns the model yet.
    PERSONA_ASSIGN_OR_RETURN(WindowCostModel measured,
                             WindowCostModel::Measure(*model, BuiltInProfiles(model->config()),
                                                      options.worker.max_batch_size,
                                                      options.admission.calibration_budget_per_profile));
    costs = std::make_shared<const WindowCostModel>(std::move(measured));
  }
  auto worker = std::make_shared<InferenceWorker>(std::move(model), options.worker, observer, costs);
  return std::unique_ptr<Engine>(new Engine(std::move(worker), std::move(costs), options, observer));
}

Engine::Engine(std::shared_ptr<InferenceWorker> worker, std::shared_ptr<const WindowCostModel> costs,
               const EngineOptions& options, EngineObserver* observer)
    : options_(options),
      observer_(observer),
      worker_(std::move(worker)),
      costs_(std::move(costs)),
      profiles_(BuiltInProfiles(worker_->model_config())),
      registry_(std::make_shared<Registry>(options.admission)) {
  for (size_t i = 0; i < profiles_.size(); ++i) {
    const double share = LiveStreamShare(profiles_[i]);
    cheapest_live_share_ = i == 0 ? share : std::min(cheapest_live_share_, share);
  }
}

Engine::~Engine() {
  std::vector<std::shared_ptr<Session>> open;
  {
    absl::MutexLock lock(&registry_->mu);
    registry_->accepting = false;
    for (auto& [id, weak] : registry_->open) {
      if (auto session = weak.lock()) open.push_back(std::move(session));
    }
  }
  // Outside the registry lock: cancelling calls back into it.
  for (auto& session : open) session->Cancel();
  // Joined here, while the Engine still owns the worker: the last owner
  // (perhaps a session) then never destroys it from its own thread.
  worker_->Stop();
}

StreamProfile Engine::Profile(ProfileKind kind) const { return BuiltInProfile(worker_->model_config(), kind); }

absl::StatusOr<StreamProfile> Engine::Profile(absl::string_view name) const {
  PERSONA_ASSIGN_OR_RETURN(ProfileKind kind, ParseProfileKind(name));
  return Profile(kind);
}

absl::StatusOr<std::shared_ptr<Session>> Engine::OpenSession(SessionOptions options,
                                                              std::shared_ptr<FrameSink> sink) {
  PERSONA_RETURN_IF_ERROR(ValidateSessionOptions(options, model_config()));
  const bool live = options.traffic == TrafficClass::kLive;
  const double share = live ? LiveStreamShare(options.profile) : 0.0;
  uint64_t id = 0;
  {
    absl::MutexLock lock(&registry_->mu);
    if (!registry_->accepting) return absl::UnavailableError("server is draining; no new sessions");
    if (registry_->active >= options_.max_sessions) {
      return absl::ResourceExhaustedError(
          absl::StrCat("session limit reached (", options_.max_sessions, " active)"));
    }
    if (live) {
      PERSONA_RETURN_IF_ERROR(registry_->admission.Admit(share, worker_->CostRatio(TrafficClass::kLive)));
      registry_->admission.OnOpened(share);
      if (observer_ != nullptr) observer_->OnLiveStreamsShare(registry_->admission.open_share());
    }
    id = registry_->next_id++;
    const int active = ++registry_->active;
    // Under the lock, so the gauge never shows an older count.
    if (observer_ != nullptr) observer_->OnActiveSessions(active);
  }
  std::weak_ptr<Registry> registry = registry_;
  EngineObserver* observer = observer_;
  auto on_closed = [registry, observer, live, share](uint64_t closed_id) {
    auto shared = registry.lock();
    if (shared == nullptr) return;
    absl::MutexLock lock(&shared->mu);
    if (live) {
      shared->admission.OnClosed(share);
      if (observer != nullptr) observer->OnLiveStreamsShare(shared->admission.open_share());
    }
    const int remaining = --shared->active;
    shared->open.erase(closed_id);
    if (observer != nullptr) observer->OnActiveSessions(remaining);
  };
  auto session = std::make_shared<Session>(id, std::move(options), options_.session, worker_,
                                           std::move(sink), observer_, on_closed);
  {
    absl::MutexLock lock(&registry_->mu);
    registry_->open[id] = session;
  }
  if (absl::Status started = session->Start(session); !started.ok()) {
    session->Cancel();
    return started;
  }
  return session;
}

void Engine::StopAcceptingSessions() {
  absl::MutexLock lock(&registry_->mu);
  registry_->accepting = false;
}

bool Engine::accepting_sessions() const {
  absl::MutexLock lock(&registry_->mu);
  return registry_->accepting;
}

double Engine::LiveStreamShare(const StreamProfile& profile) const {
  return costs_ == nullptr ? 0.0 : costs_->StreamShare(profile);
}

absl::Status Engine::LiveCapacity() const {
  absl::MutexLock lock(&registry_->mu);
  return registry_->admission.Admit(cheapest_live_share_, worker_->CostRatio(TrafficClass::kLive));
}

int Engine::active_sessions() const {
  absl::MutexLock lock(&registry_->mu);
  return registry_->active;
}

}  // namespace persona::engine
