// bboxpred — one helper thread that runs a task handed over without allocating.
#pragma once

#include <condition_variable>
#include <mutex>
#include <thread>

namespace bboxpred {
namespace detail {

/// A thread that waits for run(fn, arg), executes fn(arg) and signals wait(). The
/// task is a plain function pointer and context, so handing it over never allocates.
class Worker {
 public:
  Worker() : thread_([this] { loop(); }) {}
  Worker(const Worker&) = delete;
  Worker& operator=(const Worker&) = delete;
  ~Worker() {
    {
      std::lock_guard<std::mutex> lock(m_);
      stop_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }

  void run(void (*fn)(void*), void* arg) {
    {
      std::lock_guard<std::mutex> lock(m_);
      fn_ = fn;
      arg_ = arg;
      busy_ = true;
    }
    cv_.notify_all();
  }

  void wait() {
    std::unique_lock<std::mutex> lock(m_);
    done_.wait(lock, [this] { return !busy_; });
  }

 private:
  void loop() {
    std::unique_lock<std::mutex> lock(m_);
    for (;;) {
      cv_.wait(lock, [this] { return stop_ || fn_ != nullptr; });
      if (stop_) return;
      auto fn = fn_;
      fn_ = nullptr;
      lock.unlock();
      fn(arg_);
      lock.lock();
      busy_ = false;
      done_.notify_all();
    }
  }

  std::mutex m_;
  std::condition_variable cv_, done_;
  void (*fn_)(void*) = nullptr;
  void* arg_ = nullptr;
  bool busy_ = false, stop_ = false;
  std::thread thread_;
};

/// Runs onWorker() on `w` while the calling thread runs here(); returns when both
/// are done.
template <typename F, typename G>
void parallelInvoke(Worker& w, F& onWorker, G&& here) {
  w.run([](void* p) { (*static_cast<F*>(p))(); }, &onWorker);
  try {
    here();
  } catch (...) {
    w.wait();
    throw;
  }
  w.wait();
}

}  // namespace detail
}  // namespace bboxpred
