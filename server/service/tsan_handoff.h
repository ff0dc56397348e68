// A gRPC callback reactor whose hand-offs between its reactions ThreadSanitizer can see.
//
// gRPC runs a reactor's reactions (OnReadDone, OnWriteDone, OnDone) on its own threads: what the
// reactor writes before it starts an operation (StartRead, StartWrite, Finish) is read by the
// reaction that operation completes into, and OnDone runs once every reaction has returned. That
// order is kept inside libgrpc, which is not built with ThreadSanitizer, so TSan would report
// the reactor's members as raced. TsanHandOff<Base> wraps a reactor's gRPC base class: its
// StartRead, StartWrite and Finish release the operation's channel (read, write, done) before
// they call gRPC's, and each reaction opens with Reaction, which acquires the channel of the
// operation it completes and, when it returns, releases the done channel that OnDone acquires
// (JoinReactions).
// The channels are separate because a bidirectional stream's read and write reactions may run at
// the same time: one does not order the other. Without ThreadSanitizer every annotation compiles
// to nothing. Thread safety: that of the gRPC base class.
#ifndef DYNAMEM_SERVER_SERVICE_TSAN_HANDOFF_H_
#define DYNAMEM_SERVER_SERVICE_TSAN_HANDOFF_H_

#include <utility>

#include "grpcpp/support/status.h"

#if defined(__SANITIZE_THREAD__)
#define DYNAMEM_TSAN_HANDOFF 1
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define DYNAMEM_TSAN_HANDOFF 1
#endif
#endif

#ifdef DYNAMEM_TSAN_HANDOFF
#include <sanitizer/tsan_interface.h>
#endif

namespace dynamem::server {

template <typename Base>
class TsanHandOff : public Base {
 public:
  // The operations a reaction completes; each is a synchronization address of its own.
  enum class Channel { kRead = 0, kWrite = 1, kDone = 2 };

  // Held for the whole of a reaction (the first statement of OnReadDone and OnWriteDone).
  class Reaction {
   public:
    Reaction(TsanHandOff* reactor, Channel completed) : reactor_(reactor) {
      reactor_->Acquire(completed);
    }
    ~Reaction() { reactor_->Release(Channel::kDone); }
    Reaction(const Reaction&) = delete;
    Reaction& operator=(const Reaction&) = delete;

   private:
    TsanHandOff* const reactor_;
  };

  // The first statement of OnDone: what every reaction and Finish did is visible from there.
  void JoinReactions() { Acquire(Channel::kDone); }

  template <typename Message>
  void StartRead(Message* message) {
    Release(Channel::kRead);
    Base::StartRead(message);
  }
  template <typename Message>
  void StartWrite(const Message* message) {
    Release(Channel::kWrite);
    Base::StartWrite(message);
  }
  void Finish(grpc::Status status) {
    Release(Channel::kDone);
    Base::Finish(std::move(status));
  }

 private:
#ifdef DYNAMEM_TSAN_HANDOFF
  // An address inside the reactor per channel: TSan forgets it when the reactor is freed.
  void* Address(Channel channel) {
    return reinterpret_cast<char*>(this) + static_cast<int>(channel);
  }
  void Acquire(Channel channel) { __tsan_acquire(Address(channel)); }
  void Release(Channel channel) { __tsan_release(Address(channel)); }
#else
  void Acquire(Channel) {}
  void Release(Channel) {}
#endif
};

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SERVICE_TSAN_HANDOFF_H_
