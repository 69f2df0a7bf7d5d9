#pragma once
// Image files read and written in parallel on TBB (at most 8 at a time): the stages decode 20-40 JPEG/PNG
// frames and encode as many pictures, which is a fifth of a recorded session's compute when done one at a
// time. Each f(k) must touch only its own outputs; an exception stops the rest and is rethrown (TBB's
// parallel_for; issue #17: no hand-written thread pool beside TBB here).
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <thread>

namespace ngarig::app {

template <class F>
void ForEachParallel(int n, F&& f) {
  if (n <= 0) return;
  tbb::task_arena arena(std::clamp(static_cast<int>(std::thread::hardware_concurrency()), 1, std::min(8, n)));
  arena.execute([&] { tbb::parallel_for(0, n, [&](int k) { f(k); }); });
}

}  // namespace ngarig::app
