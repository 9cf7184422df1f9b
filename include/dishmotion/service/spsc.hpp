#pragma once
/// @file
/// A bounded single-producer single-consumer queue, lock-free and wait-free: how commands reach the control
/// loop and how events and telemetry leave it (spec service.md §1: nothing in the loop blocks or takes a lock
/// a client can hold). Capacity is fixed at construction (a power of two); push fails when the queue is full
/// rather than growing. T must be trivially copyable (no allocation on either side).
#include <atomic>
#include <cstddef>
#include <memory>
#include <type_traits>

namespace dishmotion::service {

template <class T>
class SpscQueue {
  static_assert(std::is_trivially_copyable_v<T>);

 public:
  explicit SpscQueue(std::size_t capacity_pow2) : mask_(capacity_pow2 - 1), slots_(new T[capacity_pow2]) {}
  std::size_t capacity() const { return mask_ + 1; }
  /// Producer side. False when full (the caller counts the loss; nothing waits).
  bool push(const T& v) {
    const std::size_t h = head_.load(std::memory_order_relaxed);
    if (h - tail_.load(std::memory_order_acquire) > mask_) return false;
    slots_[h & mask_] = v;
    head_.store(h + 1, std::memory_order_release);
    return true;
  }
  /// Consumer side. False when empty.
  bool pop(T& out) {
    const std::size_t t = tail_.load(std::memory_order_relaxed);
    if (t == head_.load(std::memory_order_acquire)) return false;
    out = slots_[t & mask_];
    tail_.store(t + 1, std::memory_order_release);
    return true;
  }
  /// The slot the next push (or pop) will use, for a waiting thread to read into its cache (a byte per
  /// cache line of it; nothing is changed).
  const T* next_push_slot() const { return &slots_[head_.load(std::memory_order_relaxed) & mask_]; }
  const T* next_pop_slot() const { return &slots_[tail_.load(std::memory_order_relaxed) & mask_]; }
  std::size_t size() const {
    return head_.load(std::memory_order_acquire) - tail_.load(std::memory_order_acquire);
  }

 private:
  const std::size_t mask_;
  std::unique_ptr<T[]> slots_;
  alignas(64) std::atomic<std::size_t> head_{0};
  alignas(64) std::atomic<std::size_t> tail_{0};
};

}  // namespace dishmotion::service
