// SessionStream: what StreamGestures and Generate share. One object per RPC,
// owned jointly by its gRPC reactor (until OnDone), the engine session (as
// its FrameSink) and the idle reaper. It turns engine output into response
// messages, enforces the idle timeout, and ends the RPC exactly once with a
// precise status. Subclasses handle their request messages.
//
// Thread-safe: reactions, engine callbacks and the reaper may call in
// concurrently. No lock is held while calling the session or gRPC.
#ifndef PERSONA_SERVER_SESSION_STREAM_H_
#define PERSONA_SERVER_SESSION_STREAM_H_

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "core/engine/engine.h"
#include "core/util/log.h"
#include "core/util/status_macros.h"
#include "server/bidi_stream_core.h"
#include "server/byte_budget.h"
#include "server/metrics.h"
#include "server/proto_convert.h"
#include "server/resume_token.h"
#include "server/server_options.h"
#include "server/status_conversion.h"
#include "server/work_queue.h"

namespace persona::server {

// Something the reaper checks for idleness about ten times a second.
class IdleCheckable {
 public:
  virtual ~IdleCheckable() = default;
  virtual void CheckIdle(absl::Time now) = 0;
};

// The live streams, for idle checks. Thread-safe.
class StreamRegistry {
 public:
  void Add(const std::shared_ptr<IdleCheckable>& stream) {
    absl::MutexLock lock(&mu_);
    streams_.insert(stream);
  }
  void Remove(const std::shared_ptr<IdleCheckable>& stream) {
    absl::MutexLock lock(&mu_);
    streams_.erase(stream);
  }
  // Calls CheckIdle on every stream, outside the registry's lock.
  void CheckIdle(absl::Time now) {
    std::vector<std::shared_ptr<IdleCheckable>> live;
    {
      absl::MutexLock lock(&mu_);
      live.assign(streams_.begin(), streams_.end());
    }
    for (auto& stream : live) stream->CheckIdle(now);
  }
  size_t size() const {
    absl::MutexLock lock(&mu_);
    return streams_.size();
  }

 private:
  mutable absl::Mutex mu_;
  std::set<std::shared_ptr<IdleCheckable>> streams_ ABSL_GUARDED_BY(mu_);
};

// A StreamGestures call a resume of its stream can end (ResumableStreams).
class Supersedable {
 public:
  virtual ~Supersedable() = default;
  // The stream continued on another call: end this one (ABORTED).
  virtual void Supersede() = 0;
};

// The open StreamGestures calls of this process by stream id (the id a
// stream keeps across its resumes), so that a resume ends the call it
// replaces: a dropped connection's call otherwise holds its session slot
// until the idle timeout, and a replica at its limit would refuse the
// resume. Thread-safe; holds the calls weakly.
class ResumableStreams {
 public:
  // Registers `stream` as the call of stream `id` and returns the call
  // registered for it before, if that one is still open (null otherwise).
  std::shared_ptr<Supersedable> Register(const std::string& id, const std::shared_ptr<Supersedable>& stream) {
    absl::MutexLock lock(&mu_);
    Entry& entry = calls_[id];
    std::shared_ptr<Supersedable> previous = entry.call.lock();
    entry = Entry{stream.get(), stream};
    return previous;
  }
  // Forgets `stream` if it is still the call of stream `id`.
  void Unregister(const std::string& id, const Supersedable* stream) {
    absl::MutexLock lock(&mu_);
    auto it = calls_.find(id);
    if (it != calls_.end() && it->second.raw == stream) calls_.erase(it);
  }
 private:
  struct Entry {
    const Supersedable* raw = nullptr;
    std::weak_ptr<Supersedable> call;
  };
  mutable absl::Mutex mu_;
  std::map<std::string, Entry> calls_ ABSL_GUARDED_BY(mu_);
};

// Threads for batch jobs (Generate's decoding and feeding), owned by the
// server so that it can join them before the engine goes away. A job must
// end soon after its stream's session is cancelled. Thread-safe.
class JobThreads {
 public:
  ~JobThreads() { JoinAll(); }
  void Start(std::function<void()> job) {
    absl::MutexLock lock(&mu_);
    ReapLocked();
    auto done = std::make_shared<std::atomic<bool>>(false);
    threads_.push_back({std::thread([job = std::move(job), done] {
                          job();
                          done->store(true);
                        }),
                        done});
  }
  // Waits for every job. Call after the gRPC server has stopped.
  void JoinAll() {
    std::vector<Entry> all;
    {
      absl::MutexLock lock(&mu_);
      all.swap(threads_);
    }
    for (Entry& entry : all) entry.thread.join();
  }

 private:
  struct Entry {
    std::thread thread;
    std::shared_ptr<std::atomic<bool>> done;
  };
  // Joins finished jobs so the list stays as long as the running ones.
  void ReapLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    for (auto it = threads_.begin(); it != threads_.end();) {
      if (it->done->load()) {
        it->thread.join();
        it = threads_.erase(it);
      } else {
        ++it;
      }
    }
  }
  absl::Mutex mu_;
  std::vector<Entry> threads_ ABSL_GUARDED_BY(mu_);
};

// What every stream needs from the server. Outlives all streams.
struct ServiceContext {
  engine::Engine* engine = nullptr;
  ServerOptions options;
  ServerMetrics* metrics = nullptr;
  StreamRegistry* registry = nullptr;
  JobThreads* jobs = nullptr;
  ByteBudget* upload_budget = nullptr;  // Generate's buffered uploads, server-wide.
  BoundedWorkQueue* slow_requests = nullptr;  // Messages too slow for a callback thread.
  const ResumeTokens* resume_tokens = nullptr;  // Null: no stream resumes.
  ResumableStreams* resumable_streams = nullptr;  // With resume_tokens.
};

// A random session id ("s-" + 16 hex digits); unguessable, unique in practice.
std::string NewSessionId();

template <typename Request, typename Response>
class SessionStream : public engine::FrameSink,
                      public IdleCheckable,
                      public std::enable_shared_from_this<SessionStream<Request, Response>> {
 public:
  using RequestType = Request;
  using ResponseType = Response;

  SessionStream(grpc::ServerBidiReactor<Request, Response>* reactor, grpc::CallbackServerContext* rpc_context,
                ServiceContext* context, std::string rpc_name)
      : context_(context), rpc_name_(std::move(rpc_name)), core_(reactor, rpc_context) {}

  // Registers for idle checks and starts reading. Call once, right after
  // construction (needs shared_from_this).
  void Begin() {
    context_->registry->Add(this->shared_from_this());
    core_.StartRead(&request_);
  }

  // Reactor hooks.
  void OnReadDone(bool ok) {
    // The read slot stays taken until the message is handled: no other
    // thread can start the next read, so messages are handled one at a time
    // and in order.
    Request request = std::move(request_);
    request_.Clear();
    if (!ok) {
      core_.ReadHandled(/*more=*/false);
      // Reads fail on cancellation too: no half-close then (no final windows,
      // no generation of a partial upload); OnCancel cleans up. gRPC may show
      // the cancellation only after this read fails; then the half-close
      // runs, and OnCancel's cancelled session stops that work.
      if (!core_.EndingWithoutHalfClose()) OnHalfClose();
      return;
    }
    if (!IsSlowToHandle(request)) {
      FinishRead(HandleRequest(request));
      return;
    }
    // Handled on the slow-request queue; the read slot stays taken until it
    // is, so later messages wait behind it.
    auto self = this->shared_from_this();
    auto queued = std::make_shared<Request>(std::move(request));
    const bool submitted = context_->slow_requests->TrySubmit([self, queued] {
      const absl::Status status = self->HandleRequest(*queued);
      // The RPC may have ended meanwhile (OnDone ran): no session may stay open.
      if (self->core_.EndingWithoutHalfClose()) self->CancelSession();
      self->FinishRead(status);
    });
    if (!submitted) {
      FinishRead(absl::ResourceExhaustedError(absl::StrCat(
          "the server is busy importing style references (", context_->slow_requests->max_queued(),
          " waiting, max_queued_style_imports); retry shortly")));
    }
  }

  void OnWriteDone(bool ok) {
    core_.OnWriteDone(ok);
    {
      absl::MutexLock lock(&mu_);
      ++write_completions_;  // Wakes AwaitOutputRoom.
    }
    if (!ok) CancelSession();
    // Output drained below the limit: audio may flow again.
    ResumeReading();
  }

  void OnCancel() {
    CancelSession();
    core_.Finish(grpc::Status(grpc::StatusCode::CANCELLED, "cancelled by the client"), /*drain=*/false);
  }

  void OnDone() {
    CancelSession();
    const grpc::Status status = core_.finish_status();
    std::string id;
    {
      absl::MutexLock lock(&mu_);
      id = session_id_;
    }
    if (context_->metrics != nullptr) {
      context_->metrics->OnRpcFinished(rpc_name_, GrpcCodeName(status.error_code()), /*opened_session=*/!id.empty());
    }
    PERSONA_LOG(Info) << "rpc ended" << LogField("rpc", rpc_name_) << LogField("session", id.empty() ? "-" : id)
                      << LogField("code", GrpcCodeName(status.error_code()))
                      << LogField("message", status.error_message());
    context_->registry->Remove(this->shared_from_this());
  }

  // engine::FrameSink.
  void OnFrames(std::vector<engine::OutputFrame> frames) override {
    constexpr size_t kMaxFramesPerMessage = 128;
    for (size_t begin = 0; begin < frames.size(); begin += kMaxFramesPerMessage) {
      const size_t end = std::min(frames.size(), begin + kMaxFramesPerMessage);
      std::vector<engine::OutputFrame> part(frames.begin() + begin, frames.begin() + end);
      OnFrameBatch(part);
    }
  }
  void OnFinished(const engine::SessionSummary& summary) override {
    OnSessionFinished(summary);
  }
  void OnError(const absl::Status& status) override { Fail(status); }
  void OnAudioCapacity() override {
    {
      absl::MutexLock lock(&mu_);
      engine_paused_ = false;
      ++capacity_signals_;
    }
    ResumeReading();
  }

  // IdleCheckable. Idle: only while the server waits on a read it started;
  // a client the server itself stopped reading (engine or output backlog)
  // is never idle. Stalled: a client that accepts no response for
  // stalled_reader_timeout_seconds is cancelled, whatever else it does.
  void CheckIdle(absl::Time now) override {
    const double stall_seconds = context_->options.stalled_reader_timeout_seconds;
    if (core_.CancelIfWriteStalled(
            now, absl::Seconds(stall_seconds),
            ToGrpcStatus(absl::DeadlineExceededError(absl::StrCat(
                "the client accepted no response for ", stall_seconds, " s (stalled_reader_timeout_seconds)"))))) {
      CancelSession();
      return;
    }
    {
      absl::MutexLock lock(&mu_);
      if (!WaitingForClientLocked()) return;
    }
    const std::optional<absl::Time> since = core_.ReadingSince();
    if (!since) return;
    if (absl::ToDoubleSeconds(now - *since) > context_->options.idle_timeout_seconds) {
      Fail(absl::DeadlineExceededError(absl::StrCat("no message for ", context_->options.idle_timeout_seconds,
                                                    " s (idle_timeout_seconds)")));
    }
  }

 protected:
  // Handles one client message; a non-OK status ends the RPC with it.
  virtual absl::Status HandleRequest(const Request& request) = 0;
  // Whether HandleRequest(request) is too slow for a gRPC callback thread
  // (it parses a style reference); then it runs on context_->slow_requests.
  virtual bool IsSlowToHandle(const Request& request) const = 0;
  // The client half-closed.
  virtual void OnHalfClose() = 0;
  // Output hooks; the defaults stream frames and the summary.
  virtual void OnFrameBatch(const std::vector<engine::OutputFrame>& frames) {
    Response response;
    AppendFrames(frames, output_options(), response.mutable_frames());
    Send(std::move(response));
  }
  virtual void OnSessionFinished(const engine::SessionSummary& summary) {
    Response response;
    *response.mutable_summary() = MakeSummary(summary, context_->engine->model_config());
    Send(std::move(response));
    Finish(absl::OkStatus());
  }
  // True while the stream expects client messages (idle timeout applies).
  virtual bool WaitingForClientLocked() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) = 0;

  // Opens the engine session with this stream as its sink. `first_frame_index`:
  // the first frame it sends (a resumed stream's).
  absl::Status OpenSession(engine::SessionOptions options, const persona::v1::OutputOptions& output,
                           int64_t first_frame_index = 0) {
    auto self = std::static_pointer_cast<engine::FrameSink>(this->shared_from_this());
    const std::string id = NewSessionId();
    persona::v1::SessionStarted started = MakeSessionStarted(id, *context_->engine, options, output);
    started.set_first_frame_index(static_cast<uint64_t>(first_frame_index));
    const bool resumed = options.resume.has_value();
    const std::string profile(options.profile.name());
    const int speaker = options.speaker_index;
    const bool has_style = !options.style_references.empty();
    const int rate = options.audio.sample_rate_hz;
    auto session = context_->engine->OpenSession(std::move(options), self);
    if (!session.ok()) return session.status();
    {
      absl::MutexLock lock(&mu_);
      session_ = *session;
      session_id_ = id;
      output_ = output;
    }
    PERSONA_LOG(Info) << "session started" << LogField("rpc", rpc_name_) << LogField("session", id)
                      << LogField("speaker", context_->engine->model_config().speakers[speaker].id)
                      << LogField("profile", profile) << LogField("style_reference", has_style)
                      << LogField("sample_rate_hz", rate) << LogField("resumed_at_frame", resumed ? first_frame_index : -1);
    Response response;
    *response.mutable_started() = std::move(started);
    Send(std::move(response));
    return absl::OkStatus();
  }

  std::shared_ptr<engine::Session> session() const {
    absl::MutexLock lock(&mu_);
    return session_;
  }
  // A request's transcript words, for the open session.
  absl::Status AddWords(const persona::v1::WordTimings& proto) {
    PERSONA_ASSIGN_OR_RETURN(std::vector<engine::WordTiming> words, WordsFromProto(proto));
    auto live = session();
    if (live == nullptr) return absl::CancelledError("session ended");
    return live->AddWords(words);
  }
  persona::v1::OutputOptions output_options() const {
    absl::MutexLock lock(&mu_);
    return output_;
  }
  bool session_open_locked() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return session_ != nullptr; }
  std::string session_id() const {
    absl::MutexLock lock(&mu_);
    return session_id_;
  }

  void Send(Response response) { core_.Send(std::move(response)); }
  void Finish(const absl::Status& status) { core_.Finish(ToGrpcStatus(status), /*drain=*/status.ok()); }
  void Fail(const absl::Status& status) {
    CancelSession();
    core_.Finish(ToGrpcStatus(status), /*drain=*/false);
  }
  // Capacity signals so far; take it before a push that may pause.
  uint64_t capacity_signals() const {
    absl::MutexLock lock(&mu_);
    return capacity_signals_;
  }
  // The engine asked to pause: stop reading, unless its capacity signal
  // already came after `signals_before` (then pausing would stall for good).
  void PauseReadingUnlessSignalledSince(uint64_t signals_before) {
    absl::MutexLock lock(&mu_);
    if (capacity_signals_ == signals_before) engine_paused_ = true;
  }
  size_t pending_responses() const { return core_.pending(); }
  // For job threads, never a callback: blocks until at most
  // max_pending_responses responses wait to be written, or the session is
  // gone. Woken by each write completion and by the session closing (both
  // pass through mu_), not by polling. True when there is room and the
  // session is open.
  bool AwaitOutputRoom() {
    absl::MutexLock lock(&mu_);
    const size_t limit = static_cast<size_t>(context_->options.max_pending_responses);
    while (session_ != nullptr && core_.pending() > limit) {  // mu_ before the core's leaf lock.
      const uint64_t seen = write_completions_;
      auto changed = [this, seen]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
        return write_completions_ != seen || session_ == nullptr;
      };
      mu_.Await(absl::Condition(&changed));
    }
    return session_ != nullptr;
  }
  // For job threads: blocks until the engine's capacity signal comes after
  // `signals_before` or the session is gone. True when signalled with the
  // session open.
  bool AwaitCapacitySince(uint64_t signals_before) {
    absl::MutexLock lock(&mu_);
    auto signalled = [this, signals_before]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
      return capacity_signals_ != signals_before || session_ == nullptr;
    };
    mu_.Await(absl::Condition(&signalled));
    return session_ != nullptr;
  }
  void CancelSession() {
    std::shared_ptr<engine::Session> session;
    {
      absl::MutexLock lock(&mu_);
      session.swap(session_);
    }
    if (session != nullptr) session->Cancel();
  }

  ServiceContext* const context_;
  const std::string rpc_name_;
  mutable absl::Mutex mu_;

 private:
  // Frees the read slot after a message was handled with `status`, then
  // reads on or fails the RPC.
  void FinishRead(const absl::Status& status) {
    core_.ReadHandled(/*more=*/true);
    if (!status.ok()) {
      Fail(status);
      return;
    }
    ResumeReading();
  }

  // Starts the next read unless the engine or the output asked to pause.
  void ResumeReading() {
    {
      absl::MutexLock lock(&mu_);
      if (engine_paused_) return;
    }
    if (core_.pending() > static_cast<size_t>(context_->options.max_pending_responses)) return;
    core_.StartRead(&request_);
  }

  BidiStreamCore<Request, Response> core_;
  Request request_;  // Only touched by the single outstanding read.
  std::shared_ptr<engine::Session> session_ ABSL_GUARDED_BY(mu_);
  std::string session_id_ ABSL_GUARDED_BY(mu_);
  persona::v1::OutputOptions output_ ABSL_GUARDED_BY(mu_);
  bool engine_paused_ ABSL_GUARDED_BY(mu_) = false;
  uint64_t capacity_signals_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t write_completions_ ABSL_GUARDED_BY(mu_) = 0;
};

// The gRPC reactor: forwards reactions to its SessionStream and deletes
// itself in OnDone, as the callback API requires.
template <typename Stream>
class SessionReactor : public grpc::ServerBidiReactor<typename Stream::RequestType, typename Stream::ResponseType> {
 public:
  SessionReactor(grpc::CallbackServerContext* rpc_context, ServiceContext* context)
      : stream_(std::make_shared<Stream>(this, rpc_context, context)) {
    stream_->Begin();
  }
  void OnReadDone(bool ok) override { stream_->OnReadDone(ok); }
  void OnWriteDone(bool ok) override { stream_->OnWriteDone(ok); }
  void OnCancel() override { stream_->OnCancel(); }
  void OnDone() override {
    stream_->OnDone();
    delete this;
  }

 private:
  std::shared_ptr<Stream> stream_;
};

}  // namespace persona::server

#endif  // PERSONA_SERVER_SESSION_STREAM_H_
