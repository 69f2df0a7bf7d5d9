#pragma once
// Disjoint sets over 0..n-1 with path halving; Unite makes the smaller root the root, so an element
// with index 0 stays a root whatever it is united with. Header-only.
#include <numeric>
#include <utility>
#include <vector>

namespace ngarig::util {

class UnionFind {
 public:
  UnionFind() = default;
  explicit UnionFind(std::size_t n) { Reset(n); }
  // n singletons again (the storage is kept: one object serves many small problems).
  void Reset(std::size_t n) {
    parent_.resize(n);
    std::iota(parent_.begin(), parent_.end(), 0);
  }
  int Find(int x) {
    while (parent_[static_cast<std::size_t>(x)] != x)
      x = parent_[static_cast<std::size_t>(x)] = parent_[static_cast<std::size_t>(parent_[static_cast<std::size_t>(x)])];
    return x;
  }
  void Unite(int a, int b) {
    a = Find(a);
    b = Find(b);
    if (a != b) parent_[static_cast<std::size_t>(std::max(a, b))] = std::min(a, b);
  }

 private:
  std::vector<int> parent_;
};

}  // namespace ngarig::util
