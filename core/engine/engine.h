// Engine: the streaming service core below the RPC edge. It owns the
// inference worker (and through it the model), opens sessions, enforces the
// session limit and refuses new sessions while draining.
//
// Thread-safe. Sessions may outlive the Engine (their RPCs still running):
// destroying the Engine cancels every open session and stops the worker,
// after which the sessions' calls return FAILED_PRECONDITION. Each session
// shares ownership of the (stopped) worker, so none ever calls into a freed
// one, however its destruction races the Engine's.
#ifndef PERSONA_CORE_ENGINE_ENGINE_H_
#define PERSONA_CORE_ENGINE_ENGINE_H_

#include <cstdint>
#include <map>
#include <memory>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "core/engine/admission.h"
#include "core/engine/engine_observer.h"
#include "core/engine/inference_worker.h"
#include "core/engine/profile.h"
#include "core/engine/session.h"
#include "core/engine/window_cost.h"

namespace persona::engine {

struct EngineOptions {
  int max_sessions = 64;
  WorkerOptions worker;
  SessionLimits session;
  // Live sessions are admitted by measured capacity (admission.h); when on,
  // Create first measures the model's window costs (window_cost.h).
  AdmissionOptions admission;
};

class Engine {
 public:
  // `observer` may be null; otherwise it must outlive the Engine and every
  // session it opens.
  static absl::StatusOr<std::unique_ptr<Engine>> Create(std::unique_ptr<model::GestureModel> model,
                                                        const EngineOptions& options,
                                                        EngineObserver* observer);
  Engine(const Engine&) = delete;
  Engine& operator=(const Engine&) = delete;
  ~Engine();

  // Opens a session delivering to `sink`. RESOURCE_EXHAUSTED at the session
  // limit or, for a live session, when the device has no capacity left for
  // one (LiveAdmission); UNAVAILABLE while draining, INVALID_ARGUMENT for bad
  // options.
  absl::StatusOr<std::shared_ptr<Session>> OpenSession(SessionOptions options, std::shared_ptr<FrameSink> sink);

  // New sessions are refused from now on; open ones continue.
  void StopAcceptingSessions();
  bool accepting_sessions() const;
  int active_sessions() const;
  // OK when a live session of the cheapest built-in profile would be
  // admitted now (readiness: the server can take some live stream); the
  // refusal OpenSession would give otherwise.
  absl::Status LiveCapacity() const;
  // The window costs admission prices streams from; null when admission is
  // off.
  const WindowCostModel* window_costs() const { return costs_.get(); }
  // The share of the device a live stream of `profile` needs (0 when
  // admission is off).
  double LiveStreamShare(const StreamProfile& profile) const;
  int queue_depth() const { return worker_->queue_depth(); }

  const model::ModelConfig& model_config() const { return worker_->model_config(); }
  std::string device() const { return worker_->device(); }
  std::string precision() const { return worker_->precision(); }
  // GestureModel::fingerprint(): the weights and precision.
  std::string model_fingerprint() const { return worker_->model_fingerprint(); }
  const std::vector<float>& speaker_betas(int index) const { return worker_->speaker_betas(index); }
  const std::vector<StreamProfile>& profiles() const { return profiles_; }
  StreamProfile Profile(ProfileKind kind) const;
  // By name ("quality", "low_latency"), for flags; INVALID_ARGUMENT otherwise.
  absl::StatusOr<StreamProfile> Profile(absl::string_view name) const;
  const EngineOptions& options() const { return options_; }

 private:
  Engine(std::shared_ptr<InferenceWorker> worker, std::shared_ptr<const WindowCostModel> costs,
         const EngineOptions& options, EngineObserver* observer);

  const EngineOptions options_;
  EngineObserver* const observer_;
  const std::shared_ptr<InferenceWorker> worker_;
  const std::shared_ptr<const WindowCostModel> costs_;  // Null: admission off.
  const std::vector<StreamProfile> profiles_;
  double cheapest_live_share_ = 0;  // Of profiles_ (readiness); set once.
  // Shared with the sessions' close callbacks, which may run after ~Engine.
  struct Registry {
    explicit Registry(const AdmissionOptions& options) : admission(options) {}
    absl::Mutex mu;
    int active ABSL_GUARDED_BY(mu) = 0;
    LiveAdmission admission;  // Its own lock; updated under mu.
    bool accepting ABSL_GUARDED_BY(mu) = true;
    uint64_t next_id ABSL_GUARDED_BY(mu) = 1;
    std::map<uint64_t, std::weak_ptr<Session>> open ABSL_GUARDED_BY(mu);
  };
  const std::shared_ptr<Registry> registry_;
};

// Validates the client-controlled parts of SessionOptions against the model.
absl::Status ValidateSessionOptions(const SessionOptions& options, const model::ModelConfig& config);

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_ENGINE_H_
