#pragma once
// A bounding volume hierarchy over triangles, private to ngarig_sim: a binned-SAH binary build collapsed
// into a 4-wide tree whose leaves hold packs of up to 4 triangles, traversed one ray at a time with
// 4-wide box and triangle tests (SSE where available, plain code otherwise). Float precision.
#include <cstdint>
#include <vector>

namespace ngarig::sim::detail {

struct V3f {
  float x = 0, y = 0, z = 0;
  V3f() = default;
  V3f(float a, float b, float c) : x(a), y(b), z(c) {}
  V3f operator+(const V3f& o) const { return {x + o.x, y + o.y, z + o.z}; }
  V3f operator-(const V3f& o) const { return {x - o.x, y - o.y, z - o.z}; }
  V3f operator*(float s) const { return {x * s, y * s, z * s}; }
  float operator[](int i) const { return i == 0 ? x : i == 1 ? y : z; }
  float& operator[](int i) { return i == 0 ? x : i == 1 ? y : z; }
};
inline float Dot(const V3f& a, const V3f& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline V3f Cross(const V3f& a, const V3f& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}

struct BvhHit {
  float t = 0;
  int prim = -1;       // original triangle index
  float u = 0, v = 0;  // barycentrics of vertices 1 and 2
};

class Bvh {
 public:
  // Triangles given by corner indices into `positions` (3 per triangle).
  void Build(const std::vector<V3f>& positions, const std::vector<int>& indices);
  bool Empty() const { return nodes_.empty(); }
  // Closest hit with t in (tmin, tmax).
  bool Intersect(const V3f& o, const V3f& d, float tmin, float tmax, BvhHit& hit) const;
  // Any hit with t in (tmin, tmax).
  bool Occluded(const V3f& o, const V3f& d, float tmin, float tmax) const;
  // One triangle (original index) alone: a cheap first guess that tightens tmax for Intersect.
  bool HitOne(int prim, const V3f& o, const V3f& d, float tmin, float tmax, BvhHit& hit) const;

  struct alignas(16) Node4 {
    float lo[3][4];   // per axis, per child
    float hi[3][4];
    int32_t child[4];  // >= 0: inner node index; < 0: ~pack index; kEmpty: unused slot
  };
  struct alignas(16) Pack4 {  // up to 4 triangles, structure of arrays
    float v0[3][4], e1[3][4], e2[3][4];
    int32_t prim[4];  // -1: padding
  };
  static constexpr int32_t kEmpty = INT32_MIN;

 private:
  std::vector<Node4> nodes_;
  std::vector<Pack4> packs_;
  struct TriF {
    V3f v0, e1, e2;
  };
  std::vector<TriF> by_prim_;
  bool root_is_pack_ = false;
};

}  // namespace ngarig::sim::detail
