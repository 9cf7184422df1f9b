#pragma once
/// @file
/// The service's background readers: a fixed number of threads that run the bulk reads of the record (a page
/// of telemetry, of events) and their encoding, so that however many clients read, at most that many
/// threads' worth of CPU and pages of memory go to reads, and the loop, the recorder and the commands keep
/// the rest (docs/service.md, "Queries"). The caller waits for its work; the others queue.
///
/// At the normal priority, not SCHED_IDLE or nice 19: a starved reader that holds a lock the command path
/// also takes (SQLite's allocator, malloc's arenas) is a priority inversion. Measured with four clients
/// reading the whole record: a command's p99 93 ms with SCHED_IDLE readers, 20 ms at the normal priority.
#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace dishmotion::service {

class Background {
 public:
  /// `threads` ≥ 1, started at once.
  explicit Background(int threads);
  /// Waits for the queued work, then joins.
  ~Background();
  Background(const Background&) = delete;
  Background& operator=(const Background&) = delete;
  /// Runs `work` on a background thread and waits for it; rethrows what it throws. The work is bounded
  /// (a page): the wait has no deadline of its own. The queue holds one entry per waiting caller, so it is
  /// bounded by the callers (the API's connections are capped).
  void run(const std::function<void()>& work);

 private:
  void serve();
  std::mutex m_;
  std::condition_variable work_;
  std::deque<std::function<void()>> queue_;
  bool stop_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace dishmotion::service
