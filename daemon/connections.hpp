#pragma once
// The HTTP front's connections (docs/service.md, "Security"): at most `max` at once, each step of each one
// under a deadline that a reaper thread enforces by shutting the socket down (a blocking read or write of
// its session then returns at once: SO_RCVTIMEO does not, under Asio's blocking calls, which poll again).
// When every place is taken, a new connection takes the place of the one that has waited longest for its
// next request (an idle keep-alive, a client that dribbles its headers): a client that means to send STOP or
// read the status always gets in, whatever other clients hold open. Only when every place is busy answering
// a request (or streaming) is a new one answered 503.
//
// The sessions are blocking, a thread each (dishmotiond.cpp); this table is the one thing they share.
#include <sys/socket.h>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <mutex>
#include <thread>

namespace dishmotiond {

class Connections {
 public:
  using Clock = std::chrono::steady_clock;
  /// What a connection is doing: waiting for its next request (it may be taken for a newcomer), answering
  /// one, or streaming (WebSocket).
  enum class Phase { kWaiting, kBusy, kStream };

  Connections(int max, int max_streams) : max_(max), max_streams_(max_streams), reaper_([this] { reap(); }) {}
  ~Connections() {
    {
      std::lock_guard<std::mutex> lock(m_);
      stop_ = true;
    }
    cv_.notify_all();
    reaper_.join();
  }
  Connections(const Connections&) = delete;
  Connections& operator=(const Connections&) = delete;

  /// A place for the connected socket `fd`, waiting for its first request; its id, or 0 when every place
  /// is busy (then answer 503 and close).
  std::uint64_t admit(int fd) {
    std::lock_guard<std::mutex> lock(m_);
    if (static_cast<int>(e_.size()) >= max_) {
      auto oldest = e_.end();
      for (auto it = e_.begin(); it != e_.end(); ++it)
        if (it->second.phase == Phase::kWaiting && (oldest == e_.end() || it->second.since < oldest->second.since))
          oldest = it;
      if (oldest == e_.end()) return 0;
      ::shutdown(oldest->second.fd, SHUT_RDWR);  // its session ends; its place is the newcomer's
      e_.erase(oldest);
    }
    const auto now = Clock::now();
    e_[next_] = Entry{fd, Phase::kWaiting, now, now + std::chrono::seconds(10)};
    return next_++;
  }

  /// Connection `id` enters `phase`, which may take `seconds` (then its socket is shut down). False when it
  /// has lost its place (taken for a newcomer), or for a stream when `max_streams` stream already.
  bool arm(std::uint64_t id, Phase phase, double seconds) {
    std::lock_guard<std::mutex> lock(m_);
    const auto it = e_.find(id);
    if (it == e_.end()) return false;
    if (phase == Phase::kStream && it->second.phase != Phase::kStream) {
      int streams = 0;
      for (const auto& [k, v] : e_) streams += v.phase == Phase::kStream;
      if (streams >= max_streams_) return false;
    }
    const auto now = Clock::now();
    if (phase != it->second.phase) it->second.since = now;
    it->second.phase = phase;
    it->second.deadline = now + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
    return true;
  }

  /// Connection `id` is done: called before its socket is closed (so that no shutdown reaches a reused fd).
  void leave(std::uint64_t id) {
    std::lock_guard<std::mutex> lock(m_);
    e_.erase(id);
  }

  int size() const {
    std::lock_guard<std::mutex> lock(m_);
    return static_cast<int>(e_.size());
  }
  int max() const { return max_; }
  int max_streams() const { return max_streams_; }

 private:
  struct Entry {
    int fd;
    Phase phase;
    Clock::time_point since, deadline;
  };

  void reap() {
    std::unique_lock<std::mutex> lock(m_);
    while (!stop_) {
      cv_.wait_for(lock, std::chrono::milliseconds(50));
      const auto now = Clock::now();
      for (auto& [id, c] : e_)
        if (c.deadline < now) {
          ::shutdown(c.fd, SHUT_RDWR);
          c.deadline = Clock::time_point::max();  // once
        }
    }
  }

  mutable std::mutex m_;
  std::condition_variable cv_;
  std::map<std::uint64_t, Entry> e_;
  std::uint64_t next_ = 1;
  const int max_, max_streams_;
  bool stop_ = false;
  std::thread reaper_;  // last: started once the rest is built
};

}  // namespace dishmotiond
