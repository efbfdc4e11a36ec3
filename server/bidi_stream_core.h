// BidiStreamCore: issues a ServerBidiReactor's operations on behalf of many
// threads (gRPC reactions, the inference worker, the idle reaper) under the
// callback API's rules: one write in flight, Finish exactly once, never while
// a write is outstanding or an operation is being started, and nothing after
// Finish. Decisions are made under the core's lock; the gRPC calls happen
// after releasing it, because gRPC may run reactions inline.
//
// The reactor and RPC context pointers are used only until Finish has been
// called, so the core (shared with other threads) may outlive the reactor.
// Thread-safe.
#ifndef PERSONA_SERVER_BIDI_STREAM_CORE_H_
#define PERSONA_SERVER_BIDI_STREAM_CORE_H_

#include <grpc/grpc.h>
#include <grpcpp/server_context.h>
#include <grpcpp/support/server_callback.h>
#include <grpcpp/support/status.h>

#include <deque>
#include <optional>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace persona::server {

template <typename Request, typename Response>
class BidiStreamCore {
 public:
  // `rpc_context` may be null (then stalled writes cannot be cancelled).
  BidiStreamCore(grpc::ServerBidiReactor<Request, Response>* reactor, grpc::ServerContextBase* rpc_context)
      : reactor_(reactor), rpc_context_(rpc_context) {}

  // Queues a response and writes it as soon as the previous one is done.
  // Returns false (and drops it) once Finish has been requested.
  bool Send(Response response) {
    Response* to_write = nullptr;
    {
      absl::MutexLock lock(&mu_);
      if (finish_requested_) return false;
      queue_.push_back(std::move(response));
      to_write = NextWriteLocked();
    }
    if (to_write != nullptr) StartWrite(to_write);
    return true;
  }

  // Ends the stream with `status`: after every queued response when `drain`,
  // else at once (queued responses are dropped). Later calls are ignored.
  void Finish(const grpc::Status& status, bool drain) {
    std::optional<grpc::Status> finish;
    {
      absl::MutexLock lock(&mu_);
      if (finish_requested_) return;
      finish_requested_ = true;
      finish_status_ = status;
      drain_ = drain;
      if (!drain) queue_.clear();
      finish = FinishNowLocked();
    }
    if (finish) reactor_->Finish(*finish);
  }

  // Starts a read into `*request` unless one is in flight (or its message
  // is still being handled), the client has closed its side, or the stream
  // is finishing. Returns whether it started.
  bool StartRead(Request* request) {
    {
      absl::MutexLock lock(&mu_);
      if (finish_requested_ || read_in_flight_ || reads_closed_) return false;
      read_in_flight_ = true;
      read_started_ = absl::Now();
      ++starting_;
    }
    reactor_->StartRead(request);
    EndStarting();
    return true;
  }

  // Called once the message of the completed read has been handled, so that
  // no other thread starts the next read meanwhile (messages stay in order).
  // `more` false: the client half-closed; no read starts again.
  void ReadHandled(bool more) {
    absl::MutexLock lock(&mu_);
    read_in_flight_ = false;
    if (!more) reads_closed_ = true;
  }

  // Whether the stream is ending without the client's half-close: Finish
  // was requested or the RPC was cancelled. A read that fails then is not
  // the end of the client's input.
  bool EndingWithoutHalfClose() const {
    absl::MutexLock lock(&mu_);
    // The context is valid until Finish, which follows finish_requested_.
    return finish_requested_ || (rpc_context_ != nullptr && rpc_context_->IsCancelled());
  }

  // When the read in flight started; nullopt when none is (the server is not
  // waiting for the client).
  std::optional<absl::Time> ReadingSince() const {
    absl::MutexLock lock(&mu_);
    if (!read_in_flight_ || finish_requested_) return std::nullopt;
    return read_started_;
  }

  // Cancels the RPC when a write has been in flight for longer than
  // `stall_limit`: the client stopped reading (HTTP/2 flow control holds the
  // write), and nothing but a cancellation would ever free the stream. The
  // stream finishes with `status`. Returns whether it cancelled.
  bool CancelIfWriteStalled(absl::Time now, absl::Duration stall_limit, const grpc::Status& status) {
    {
      absl::MutexLock lock(&mu_);
      if (rpc_context_ == nullptr || !write_in_flight_ || finish_called_) return false;
      if (now - write_started_ <= stall_limit) return false;
      finish_requested_ = true;
      finish_status_ = status;
      drain_ = false;
      queue_.clear();
      // Holds Finish (and so OnDone, which ends the context's life) back
      // until TryCancel has returned.
      ++starting_;
    }
    // gRPC may run OnWriteDone(false) inline; no lock is held here. Not
    // TryCancel, whose status is always CANCELLED: cancelling with `status`
    // sends it in the trailers, which HTTP/2 flow control does not hold
    // back, so even a client whose window stays closed reads why
    // (server_integration_test's raw HTTP/2 client checks it).
    grpc_call_cancel_with_status(rpc_context_->c_call(), static_cast<grpc_status_code>(status.error_code()),
                                 status.error_message().c_str(), nullptr);
    EndStarting();
    return true;
  }

  // Forwarded from the reactor's OnWriteDone. `ok` false: the client is gone.
  void OnWriteDone(bool ok) {
    Response* to_write = nullptr;
    std::optional<grpc::Status> finish;
    {
      absl::MutexLock lock(&mu_);
      write_in_flight_ = false;
      if (!ok) {
        queue_.clear();
        // Also when an OK finish was waiting to drain: the client never got
        // what remained, so the RPC did not succeed. A failure already
        // decided (e.g. a stalled reader) keeps its own status.
        const bool failure_decided = finish_requested_ && !drain_;
        if (!finish_called_ && !failure_decided) {
          finish_requested_ = true;
          finish_status_ = grpc::Status(grpc::StatusCode::CANCELLED, "client stopped reading");
          drain_ = false;
        }
      }
      to_write = NextWriteLocked();
      if (to_write == nullptr) finish = FinishNowLocked();
    }
    if (to_write != nullptr) StartWrite(to_write);
    if (finish) reactor_->Finish(*finish);
  }

  // Responses queued or being written.
  size_t pending() const {
    absl::MutexLock lock(&mu_);
    return queue_.size() + (write_in_flight_ ? 1 : 0);
  }
  // The status the stream finished (or will finish) with.
  grpc::Status finish_status() const {
    absl::MutexLock lock(&mu_);
    return finish_status_;
  }

 private:
  Response* NextWriteLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (write_in_flight_ || queue_.empty() || (finish_requested_ && !drain_)) return nullptr;
    in_flight_ = std::move(queue_.front());
    queue_.pop_front();
    write_in_flight_ = true;
    write_started_ = absl::Now();
    ++starting_;
    return &in_flight_;
  }

  std::optional<grpc::Status> FinishNowLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (!finish_requested_ || finish_called_ || write_in_flight_ || starting_ > 0) return std::nullopt;
    if (drain_ && !queue_.empty()) return std::nullopt;
    finish_called_ = true;
    return finish_status_;
  }

  void StartWrite(Response* response) {
    reactor_->StartWrite(response);
    EndStarting();
  }

  // An operation started outside the lock has been issued; a Finish that
  // waited for it may go now.
  void EndStarting() {
    std::optional<grpc::Status> finish;
    {
      absl::MutexLock lock(&mu_);
      --starting_;
      finish = FinishNowLocked();
    }
    if (finish) reactor_->Finish(*finish);
  }

  grpc::ServerBidiReactor<Request, Response>* const reactor_;
  grpc::ServerContextBase* const rpc_context_;
  mutable absl::Mutex mu_;
  std::deque<Response> queue_ ABSL_GUARDED_BY(mu_);
  Response in_flight_ ABSL_GUARDED_BY(mu_);  // Alive until its OnWriteDone.
  bool write_in_flight_ ABSL_GUARDED_BY(mu_) = false;
  bool read_in_flight_ ABSL_GUARDED_BY(mu_) = false;
  bool reads_closed_ ABSL_GUARDED_BY(mu_) = false;
  absl::Time read_started_ ABSL_GUARDED_BY(mu_);
  absl::Time write_started_ ABSL_GUARDED_BY(mu_);
  int starting_ ABSL_GUARDED_BY(mu_) = 0;
  bool finish_requested_ ABSL_GUARDED_BY(mu_) = false;
  bool finish_called_ ABSL_GUARDED_BY(mu_) = false;
  bool drain_ ABSL_GUARDED_BY(mu_) = true;
  grpc::Status finish_status_ ABSL_GUARDED_BY(mu_);
};

}  // namespace persona::server

#endif  // PERSONA_SERVER_BIDI_STREAM_CORE_H_
