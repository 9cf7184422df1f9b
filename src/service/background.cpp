#include "dishmotion/service/background.hpp"

#include <algorithm>
#include <future>

namespace dishmotion::service {

Background::Background(int threads) {
  for (int k = 0; k < std::max(1, threads); ++k) threads_.emplace_back([this] { serve(); });
}

Background::~Background() {
  {
    std::lock_guard<std::mutex> lock(m_);
    stop_ = true;
  }
  work_.notify_all();
  for (auto& t : threads_) t.join();
}

void Background::serve() {
  for (;;) {
    std::function<void()> w;
    {
      std::unique_lock<std::mutex> lock(m_);
      work_.wait(lock, [this] { return stop_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping, nothing left
      w = std::move(queue_.front());
      queue_.pop_front();
    }
    w();
  }
}

void Background::run(const std::function<void()>& work) {
  std::packaged_task<void()> task(work);
  std::future<void> done = task.get_future();
  {
    std::lock_guard<std::mutex> lock(m_);
    queue_.emplace_back([&task] { task(); });
  }
  work_.notify_one();
  done.get();  // rethrows
}

}  // namespace dishmotion::service
