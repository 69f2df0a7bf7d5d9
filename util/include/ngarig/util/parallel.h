#pragma once
// TBB helpers: a parallel loop in an arena of `threads` workers (0 = all cores, 1 = this thread alone),
// for every module (issue #17: no hand-written thread pools). Header-only: a library that includes it links
// TBB::tbb itself (PRIVATE). Each iteration must write only its own outputs, so results do not depend on the
// thread count.
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <cstddef>

namespace ngarig::util {

template <typename F>
void ParallelFor(int threads, int n, F&& f) {
  if (n <= 0) return;
  auto body = [&] { tbb::parallel_for(0, n, [&](int i) { f(i); }); };
  if (threads == 1) {
    for (int i = 0; i < n; ++i) f(i);
  } else if (threads > 1) {
    tbb::task_arena arena(threads);
    arena.execute(body);
  } else {
    body();
  }
}

// f(begin, end) over chunks of [0, n).
template <typename F>
void ParallelRange(int threads, std::size_t n, std::size_t grain, F&& f) {
  if (n == 0) return;
  auto body = [&] {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, grain),
                      [&](const tbb::blocked_range<std::size_t>& r) { f(r.begin(), r.end()); });
  };
  if (threads == 1) {
    f(std::size_t{0}, n);
  } else if (threads > 1) {
    tbb::task_arena arena(threads);
    arena.execute(body);
  } else {
    body();
  }
}

}  // namespace ngarig::util
