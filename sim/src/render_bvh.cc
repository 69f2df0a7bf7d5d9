#include "render_bvh.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace ngarig::sim::detail {
namespace {

// ------------------------------------------------------------------ 4-wide floats

#if defined(__SSE2__)
struct F4 {
  __m128 v;
  F4() = default;
  explicit F4(__m128 x) : v(x) {}
  static F4 Load(const float* p) { return F4(_mm_load_ps(p)); }
  static F4 Set(float x) { return F4(_mm_set1_ps(x)); }
  friend F4 operator+(F4 a, F4 b) { return F4(_mm_add_ps(a.v, b.v)); }
  friend F4 operator-(F4 a, F4 b) { return F4(_mm_sub_ps(a.v, b.v)); }
  friend F4 operator*(F4 a, F4 b) { return F4(_mm_mul_ps(a.v, b.v)); }
  friend F4 operator/(F4 a, F4 b) { return F4(_mm_div_ps(a.v, b.v)); }
  friend F4 Min(F4 a, F4 b) { return F4(_mm_min_ps(a.v, b.v)); }
  friend F4 Max(F4 a, F4 b) { return F4(_mm_max_ps(a.v, b.v)); }
  friend F4 Abs(F4 a) { return F4(_mm_andnot_ps(_mm_set1_ps(-0.0f), a.v)); }
  friend int Le(F4 a, F4 b) { return _mm_movemask_ps(_mm_cmple_ps(a.v, b.v)); }
  friend int Lt(F4 a, F4 b) { return _mm_movemask_ps(_mm_cmplt_ps(a.v, b.v)); }
  friend int Gt(F4 a, F4 b) { return _mm_movemask_ps(_mm_cmpgt_ps(a.v, b.v)); }
  friend int Ge(F4 a, F4 b) { return _mm_movemask_ps(_mm_cmpge_ps(a.v, b.v)); }
  void Store(float* p) const { _mm_storeu_ps(p, v); }
};
#else
struct F4 {
  float v[4];
  static F4 Load(const float* p) { F4 r; for (int i = 0; i < 4; ++i) r.v[i] = p[i]; return r; }
  static F4 Set(float x) { F4 r; for (float& e : r.v) e = x; return r; }
#define NGARIG_F4_OP(op) \
  friend F4 operator op(F4 a, F4 b) { F4 r; for (int i = 0; i < 4; ++i) r.v[i] = a.v[i] op b.v[i]; return r; }
  NGARIG_F4_OP(+) NGARIG_F4_OP(-) NGARIG_F4_OP(*) NGARIG_F4_OP(/)
#undef NGARIG_F4_OP
  friend F4 Min(F4 a, F4 b) { F4 r; for (int i = 0; i < 4; ++i) r.v[i] = a.v[i] < b.v[i] ? a.v[i] : b.v[i]; return r; }
  friend F4 Max(F4 a, F4 b) { F4 r; for (int i = 0; i < 4; ++i) r.v[i] = a.v[i] > b.v[i] ? a.v[i] : b.v[i]; return r; }
  friend F4 Abs(F4 a) { F4 r; for (int i = 0; i < 4; ++i) r.v[i] = std::fabs(a.v[i]); return r; }
#define NGARIG_F4_CMP(name, op) \
  friend int name(F4 a, F4 b) { int m = 0; for (int i = 0; i < 4; ++i) m |= (a.v[i] op b.v[i]) << i; return m; }
  NGARIG_F4_CMP(Le, <=) NGARIG_F4_CMP(Lt, <) NGARIG_F4_CMP(Gt, >) NGARIG_F4_CMP(Ge, >=)
#undef NGARIG_F4_CMP
  void Store(float* p) const { for (int i = 0; i < 4; ++i) p[i] = v[i]; }
};
#endif

// ------------------------------------------------------------------ build

struct Box {
  float lo[3] = {std::numeric_limits<float>::max(), std::numeric_limits<float>::max(), std::numeric_limits<float>::max()};
  float hi[3] = {-std::numeric_limits<float>::max(), -std::numeric_limits<float>::max(), -std::numeric_limits<float>::max()};
  void Grow(const V3f& p) {
    for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], p[k]), hi[k] = std::max(hi[k], p[k]);
  }
  void Grow(const Box& b) {
    for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], b.lo[k]), hi[k] = std::max(hi[k], b.hi[k]);
  }
  float Area() const {
    const float dx = hi[0] - lo[0], dy = hi[1] - lo[1], dz = hi[2] - lo[2];
    if (dx < 0) return 0;
    return 2 * (dx * dy + dy * dz + dz * dx);
  }
};

struct BNode {
  Box box;
  int left = -1, right = -1;  // inner
  int first = 0, count = 0;   // leaf (count > 0)
};

// Binned-SAH binary BVH with leaves of at most 4 triangles (`order` gets the leaf order).
std::vector<BNode> BuildBinary(const std::vector<Box>& tb, const std::vector<V3f>& cen, std::vector<int>& order) {
  const int n = static_cast<int>(tb.size());
  order.resize(n);
  std::iota(order.begin(), order.end(), 0);
  std::vector<BNode> nodes;
  nodes.reserve(2 * n);
  struct Task {
    int node, begin, end;
  };
  std::vector<Task> stack;
  nodes.emplace_back();
  stack.push_back({0, 0, n});
  constexpr int kBins = 16;
  while (!stack.empty()) {
    const Task t = stack.back();
    stack.pop_back();
    Box b, cb;
    for (int i = t.begin; i < t.end; ++i) {
      b.Grow(tb[order[i]]);
      cb.Grow(cen[order[i]]);
    }
    nodes[t.node].box = b;
    const int count = t.end - t.begin;
    int best_axis = -1, best_split = -1;
    float best_cost = std::numeric_limits<float>::max();
    if (count > 4) {
      for (int axis = 0; axis < 3; ++axis) {
        const float lo = cb.lo[axis], hi = cb.hi[axis];
        if (hi - lo < 1e-12f) continue;
        Box bins[kBins];
        int cnt[kBins] = {};
        const float scale = kBins / (hi - lo);
        for (int i = t.begin; i < t.end; ++i) {
          const int id = order[i];
          const int bi = std::min(kBins - 1, static_cast<int>((cen[id][axis] - lo) * scale));
          bins[bi].Grow(tb[id]);
          ++cnt[bi];
        }
        float left_area[kBins], right_area[kBins];
        int left_cnt[kBins], right_cnt[kBins];
        Box acc;
        int c = 0;
        for (int i = 0; i < kBins; ++i) {
          acc.Grow(bins[i]);
          c += cnt[i];
          left_area[i] = acc.Area();
          left_cnt[i] = c;
        }
        acc = Box();
        c = 0;
        for (int i = kBins - 1; i >= 0; --i) {
          acc.Grow(bins[i]);
          c += cnt[i];
          right_area[i] = acc.Area();
          right_cnt[i] = c;
        }
        for (int s = 0; s < kBins - 1; ++s) {
          if (left_cnt[s] == 0 || right_cnt[s + 1] == 0) continue;
          // leaves hold packs of 4: cost by packs
          const float cost = left_area[s] * ((left_cnt[s] + 3) / 4) + right_area[s + 1] * ((right_cnt[s + 1] + 3) / 4);
          if (cost < best_cost) best_cost = cost, best_axis = axis, best_split = s;
        }
      }
    }
    if (count <= 4) {
      nodes[t.node].first = t.begin;
      nodes[t.node].count = count;
      continue;
    }
    int m = (t.begin + t.end) / 2;  // no usable split (all centroids equal): halve the list
    if (best_axis >= 0) {
      const float lo = cb.lo[best_axis], scale = kBins / (cb.hi[best_axis] - lo);
      int* mid = std::partition(order.data() + t.begin, order.data() + t.end, [&](int id) {
        return std::min(kBins - 1, static_cast<int>((cen[id][best_axis] - lo) * scale)) <= best_split;
      });
      m = static_cast<int>(mid - order.data());
      if (m == t.begin || m == t.end) m = (t.begin + t.end) / 2;
    }
    const int left = static_cast<int>(nodes.size());
    nodes.emplace_back();
    const int right = static_cast<int>(nodes.size());
    nodes.emplace_back();
    nodes[t.node].left = left;
    nodes[t.node].right = right;
    stack.push_back({right, m, t.end});
    stack.push_back({left, t.begin, m});
  }
  return nodes;
}

}  // namespace

void Bvh::Build(const std::vector<V3f>& P, const std::vector<int>& I) {
  nodes_.clear();
  packs_.clear();
  const int n = static_cast<int>(I.size() / 3);
  if (n == 0) return;
  std::vector<Box> tb(n);
  std::vector<V3f> cen(n);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) tb[i].Grow(P[I[3 * i + k]]);
    cen[i] = (P[I[3 * i]] + P[I[3 * i + 1]] + P[I[3 * i + 2]]) * (1.0f / 3);
  }
  std::vector<int> order;
  const std::vector<BNode> bn = BuildBinary(tb, cen, order);
  by_prim_.resize(n);
  for (int i = 0; i < n; ++i) {
    const V3f a = P[I[3 * i]], b = P[I[3 * i + 1]], c = P[I[3 * i + 2]];
    by_prim_[i] = {a, b - a, c - a};
  }

  auto make_pack = [&](const BNode& leaf) {
    Pack4 p{};
    for (int j = 0; j < 4; ++j) {
      p.prim[j] = -1;
      for (int k = 0; k < 3; ++k) p.v0[k][j] = p.e1[k][j] = p.e2[k][j] = 0;
    }
    for (int j = 0; j < leaf.count; ++j) {
      const int id = order[leaf.first + j];
      const V3f a = P[I[3 * id]], b = P[I[3 * id + 1]], c = P[I[3 * id + 2]];
      const V3f e1 = b - a, e2 = c - a;
      for (int k = 0; k < 3; ++k) {
        p.v0[k][j] = a[k];
        p.e1[k][j] = e1[k];
        p.e2[k][j] = e2[k];
      }
      p.prim[j] = id;
    }
    packs_.push_back(p);
    return ~static_cast<int32_t>(packs_.size() - 1);
  };
  // Collapse: a 4-wide node takes its binary node's children, opening the largest inner child until
  // it has four.
  struct Job {
    int bnode, node4;
  };
  std::vector<Job> jobs;
  nodes_.emplace_back();
  if (bn[0].count > 0) {  // a single leaf
    Node4& r = nodes_[0];
    for (int c = 0; c < 4; ++c) {
      r.child[c] = kEmpty;
      for (int k = 0; k < 3; ++k) r.lo[k][c] = std::numeric_limits<float>::infinity(), r.hi[k][c] = -std::numeric_limits<float>::infinity();
    }
    const int32_t pk = make_pack(bn[0]);
    nodes_[0].child[0] = pk;
    for (int k = 0; k < 3; ++k) nodes_[0].lo[k][0] = bn[0].box.lo[k], nodes_[0].hi[k][0] = bn[0].box.hi[k];
    return;
  }
  jobs.push_back({0, 0});
  while (!jobs.empty()) {
    const Job j = jobs.back();
    jobs.pop_back();
    std::vector<int> kids = {bn[j.bnode].left, bn[j.bnode].right};
    while (kids.size() < 4) {
      int best = -1;
      float area = -1;
      for (int k = 0; k < static_cast<int>(kids.size()); ++k)
        if (bn[kids[k]].count == 0 && bn[kids[k]].box.Area() > area) area = bn[kids[k]].box.Area(), best = k;
      if (best < 0) break;
      const int open = kids[best];
      kids[best] = bn[open].left;
      kids.push_back(bn[open].right);
    }
    Node4 node{};
    for (int c = 0; c < 4; ++c) {
      node.child[c] = kEmpty;
      for (int k = 0; k < 3; ++k) node.lo[k][c] = std::numeric_limits<float>::infinity(), node.hi[k][c] = -std::numeric_limits<float>::infinity();
    }
    for (int c = 0; c < static_cast<int>(kids.size()); ++c) {
      const BNode& b = bn[kids[c]];
      for (int k = 0; k < 3; ++k) node.lo[k][c] = b.box.lo[k], node.hi[k][c] = b.box.hi[k];
      if (b.count > 0) {
        node.child[c] = make_pack(b);
      } else {
        node.child[c] = static_cast<int32_t>(nodes_.size());
        nodes_.emplace_back();
        jobs.push_back({kids[c], node.child[c]});
      }
    }
    nodes_[j.node4] = node;
  }
}

namespace {

struct RayPre {
  F4 ox, oy, oz, ix, iy, iz;
  int sx, sy, sz;  // 1 when the direction is negative: near planes are the boxes' hi
  RayPre(const V3f& o, const V3f& d)
      : ox(F4::Set(o.x)), oy(F4::Set(o.y)), oz(F4::Set(o.z)), ix(F4::Set(1.0f / d.x)), iy(F4::Set(1.0f / d.y)),
        iz(F4::Set(1.0f / d.z)), sx(d.x < 0), sy(d.y < 0), sz(d.z < 0) {}
};

// Hit mask of the four child boxes with entry distances in tn (inverted boxes of empty slots miss).
inline int Boxes(const Bvh::Node4& n, const RayPre& r, float tmin, float tmax, float tn[4]) {
  const float* lx = r.sx ? n.hi[0] : n.lo[0];
  const float* fx = r.sx ? n.lo[0] : n.hi[0];
  const float* ly = r.sy ? n.hi[1] : n.lo[1];
  const float* fy = r.sy ? n.lo[1] : n.hi[1];
  const float* lz = r.sz ? n.hi[2] : n.lo[2];
  const float* fz = r.sz ? n.lo[2] : n.hi[2];
  const F4 t0 = Max(Max((F4::Load(lx) - r.ox) * r.ix, (F4::Load(ly) - r.oy) * r.iy),
                    Max((F4::Load(lz) - r.oz) * r.iz, F4::Set(tmin)));
  const F4 t1 = Min(Min((F4::Load(fx) - r.ox) * r.ix, (F4::Load(fy) - r.oy) * r.iy),
                    Min((F4::Load(fz) - r.oz) * r.iz, F4::Set(tmax)));
  t0.Store(tn);
  return Le(t0, t1);
}

// Moller-Trumbore on a pack: mask of hits with t in (tmin, tmax), their t/u/v.
inline int Tris(const Bvh::Pack4& p, const V3f& o, const V3f& d, float tmin, float tmax, float t[4], float u[4],
                float v[4]) {
  const F4 dx = F4::Set(d.x), dy = F4::Set(d.y), dz = F4::Set(d.z);
  const F4 e1x = F4::Load(p.e1[0]), e1y = F4::Load(p.e1[1]), e1z = F4::Load(p.e1[2]);
  const F4 e2x = F4::Load(p.e2[0]), e2y = F4::Load(p.e2[1]), e2z = F4::Load(p.e2[2]);
  // p = d x e2
  const F4 px = dy * e2z - dz * e2y, py = dz * e2x - dx * e2z, pz = dx * e2y - dy * e2x;
  const F4 det = e1x * px + e1y * py + e1z * pz;
  int mask = Gt(Abs(det), F4::Set(1e-20f));
  if (!mask) return 0;
  const F4 inv = F4::Set(1.0f) / det;
  const F4 sx = F4::Set(o.x) - F4::Load(p.v0[0]), sy = F4::Set(o.y) - F4::Load(p.v0[1]), sz = F4::Set(o.z) - F4::Load(p.v0[2]);
  const F4 uu = (sx * px + sy * py + sz * pz) * inv;
  // q = s x e1
  const F4 qx = sy * e1z - sz * e1y, qy = sz * e1x - sx * e1z, qz = sx * e1y - sy * e1x;
  const F4 vv = (dx * qx + dy * qy + dz * qz) * inv;
  const F4 tt = (e2x * qx + e2y * qy + e2z * qz) * inv;
  const F4 zero = F4::Set(0.0f), one = F4::Set(1.0f);
  mask &= Ge(uu, zero) & Ge(vv, zero) & Le(uu + vv, one) & Gt(tt, F4::Set(tmin)) & Lt(tt, F4::Set(tmax));
  tt.Store(t);
  uu.Store(u);
  vv.Store(v);
  return mask;
}

}  // namespace

bool Bvh::Intersect(const V3f& o, const V3f& d, float tmin, float tmax, BvhHit& hit) const {
  if (nodes_.empty()) return false;
  const RayPre r(o, d);
  struct Entry {
    int32_t id;
    float t;
  };
  Entry stack[256];
  int sp = 0;
  stack[sp++] = {0, tmin};
  float best = tmax;
  int best_prim = -1;
  float bu = 0, bv = 0;
  while (sp > 0) {
    const Entry e = stack[--sp];
    if (e.t > best) continue;
    if (e.id < 0) {
      const Pack4& p = packs_[~e.id];
      float t[4], u[4], v[4];
      int m = Tris(p, o, d, tmin, best, t, u, v);
      while (m) {
        const int j = __builtin_ctz(static_cast<unsigned>(m));
        m &= m - 1;
        if (t[j] < best) {
          best = t[j];
          best_prim = p.prim[j];
          bu = u[j];
          bv = v[j];
        }
      }
      continue;
    }
    const Node4& n = nodes_[e.id];
    float tn[4];
    int m = Boxes(n, r, tmin, best, tn);
    // push the hit children far to near, so the nearest is popped first
    Entry hits[4];
    int k = 0;
    while (m) {
      const int j = __builtin_ctz(static_cast<unsigned>(m));
      m &= m - 1;
      Entry h{n.child[j], tn[j]};
      int q = k++;
      while (q > 0 && hits[q - 1].t < h.t) {
        hits[q] = hits[q - 1];
        --q;
      }
      hits[q] = h;
    }
    for (int q = 0; q < k; ++q) stack[sp++] = hits[q];
  }
  if (best_prim < 0) return false;
  hit.t = best;
  hit.prim = best_prim;
  hit.u = bu;
  hit.v = bv;
  return true;
}

bool Bvh::HitOne(int prim, const V3f& o, const V3f& d, float tmin, float tmax, BvhHit& hit) const {
  if (prim < 0 || prim >= static_cast<int>(by_prim_.size())) return false;
  const TriF& tr = by_prim_[prim];
  const V3f p = Cross(d, tr.e2);
  const float det = Dot(tr.e1, p);
  if (std::fabs(det) < 1e-20f) return false;
  const float inv = 1.0f / det;
  const V3f sv = o - tr.v0;
  const float u = Dot(sv, p) * inv;
  if (u < 0.0f || u > 1.0f) return false;
  const V3f q = Cross(sv, tr.e1);
  const float v = Dot(d, q) * inv;
  if (v < 0.0f || u + v > 1.0f) return false;
  const float t = Dot(tr.e2, q) * inv;
  if (!(t > tmin && t < tmax)) return false;
  hit = {t, prim, u, v};
  return true;
}

bool Bvh::Occluded(const V3f& o, const V3f& d, float tmin, float tmax) const {
  if (nodes_.empty()) return false;
  const RayPre r(o, d);
  int32_t stack[256];
  int sp = 0;
  stack[sp++] = 0;
  while (sp > 0) {
    const int32_t id = stack[--sp];
    if (id < 0) {
      float t[4], u[4], v[4];
      if (Tris(packs_[~id], o, d, tmin, tmax, t, u, v)) return true;
      continue;
    }
    const Node4& n = nodes_[id];
    float tn[4];
    int m = Boxes(n, r, tmin, tmax, tn);
    while (m) {
      const int j = __builtin_ctz(static_cast<unsigned>(m));
      m &= m - 1;
      stack[sp++] = n.child[j];
    }
  }
  return false;
}

}  // namespace ngarig::sim::detail
