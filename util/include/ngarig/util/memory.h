#pragma once
// The process's malloc policy for large transient buffers. glibc hands a block of 128 KiB or more
// (the threshold rises with use, at most to 32 MiB) back to the kernel on every free() and trims the
// heap's top above 128 KiB, so memory freed by one step is faulted in, page by page, by the next. The
// reconstruction makes and drops such buffers at every step (a 1 mm grid of 16.7 M voxels: 67 MB of
// colours, 67 MB of distance field; each 1280 x 960 view: 3.7 MB images and masks): measured on the
// large workload (36 views at 1 mm, docs/reconstruction.md), 17.6 s with glibc's defaults and
// 14.3 s with freed memory kept for reuse, peak resident memory unchanged (1.36 GiB).
//
// KeepFreedMemory(): freed memory stays in the process for the next allocation (mmap and trim
// thresholds 1 GiB); ngarig's main and the benchmarks call it first. ReturnFreedMemory(): what is
// free goes back to the kernel now (malloc_trim), after a large job (Reconstruct does, at its end).
// Both do nothing outside glibc.
#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace ngarig::util {

inline void KeepFreedMemory() {
#if defined(__GLIBC__)
  constexpr int kKeep = 1 << 30;
  mallopt(M_MMAP_THRESHOLD, kKeep);
  mallopt(M_TRIM_THRESHOLD, kKeep);
#endif
}

inline void ReturnFreedMemory() {
#if defined(__GLIBC__)
  malloc_trim(0);
#endif
}

}  // namespace ngarig::util
