#pragma once
// Image files read and written one worker per core (at most 8): the stages decode 20-40 JPEG/PNG
// frames and encode as many pictures, which is a fifth of a recorded session's compute when done one
// at a time. Each f(k) must touch only its own outputs; the first exception is rethrown after all
// workers finish.
#include <algorithm>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace ngarig::app {

template <class F>
void ForEachParallel(int n, F&& f) {
  if (n <= 0) return;
  const int workers = std::clamp(static_cast<int>(std::thread::hardware_concurrency()), 1, std::min(8, n));
  std::exception_ptr error;
  std::mutex m;
  auto run = [&](int w) {
    for (int k = w; k < n; k += workers) {
      try {
        f(k);
      } catch (...) {
        std::lock_guard<std::mutex> lock(m);
        if (!error) error = std::current_exception();
      }
    }
  };
  std::vector<std::thread> threads;
  for (int w = 1; w < workers; ++w) threads.emplace_back(run, w);
  run(0);
  for (auto& t : threads) t.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace ngarig::app
