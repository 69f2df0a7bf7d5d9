// The Utah teapot as a closed genus-1 solid, from Newell's Bezier patches (docs/sim-rig.md).
//
// Construction (all in Newell's units, z up, scaled at the end):
//  * body: the rim, body, lid, knob (and bottom) patches are surfaces of revolution; their profile
//    curves (the patches' y = 0 column) are chained from the bottom centre to the knob's top, the lid/
//    rim gap bridged by a straight segment (a flat annulus), and revolved. Newell's quarter-circle
//    Beziers deviate from a circle by < 0.03 %; revolving the profile exactly makes the body round.
//  * handle and spout: tubes made of 2 x 2 patches each, tessellated from the patches directly.
//    Each tube line (fixed v) is trimmed where it enters the body (root of the signed distance to the
//    revolved profile); the trimmed ends are rings lying on the body.
//  * the body cells under each ring are removed and the gap between the cells' boundary and the ring
//    is triangulated (a zipper in the body's (angle x radius, arc length) chart), sharing the ring's
//    vertices, so the result is one closed, oriented 2-manifold: a sphere with a handle (genus 1).
//  * the spout's open tip is capped with a fan (the spout is solid).
#include "ngarig/sim/teapot.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <cstdlib>
#include "ngarig/planner/mesh_io.h"

namespace ngarig::sim {

extern const char* const kNewellTeapotPatchText;  // teapot_data.cc (generated from sim/data)

namespace {

constexpr double kPi = std::numbers::pi;

double Bern(int i, double t) {
  const double s = 1 - t;
  switch (i) {
    case 0: return s * s * s;
    case 1: return 3 * s * s * t;
    case 2: return 3 * s * t * t;
    default: return t * t * t;
  }
}

// A cubic Bezier in the (r, z) half plane.
struct Cubic {
  std::array<Eigen::Vector2d, 4> p;
  Eigen::Vector2d At(double t) const {
    Eigen::Vector2d q = Eigen::Vector2d::Zero();
    for (int i = 0; i < 4; ++i) q += Bern(i, t) * p[i];
    return q;
  }
  Cubic Reversed() const { return {{p[3], p[2], p[1], p[0]}}; }
  static Cubic Line(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return {{a, a + (b - a) / 3, a + 2 * (b - a) / 3, b}};
  }
};

// The body's profile: chained cubics, a dense polyline for distances and arc length.
struct Profile {
  std::vector<Cubic> pieces;
  std::vector<Eigen::Vector2d> poly;   // dense samples along the whole profile
  std::vector<double> arc;             // arc length at each poly sample
  std::vector<int> poly_piece;         // piece of each sample
  std::vector<double> poly_t;          // parameter of each sample within its piece
  double length = 0;

  void Densify(int per_piece) {
    poly.clear();
    arc.clear();
    poly_piece.clear();
    poly_t.clear();
    for (int k = 0; k < static_cast<int>(pieces.size()); ++k)
      for (int i = (k == 0 ? 0 : 1); i <= per_piece; ++i) {
        const double t = static_cast<double>(i) / per_piece;
        poly.push_back(pieces[k].At(t));
        poly_piece.push_back(k);
        poly_t.push_back(t);
      }
    arc.assign(poly.size(), 0.0);
    for (std::size_t i = 1; i < poly.size(); ++i) arc[i] = arc[i - 1] + (poly[i] - poly[i - 1]).norm();
    length = arc.back();
  }

  // True when (r, z) lies inside the solid of revolution's cross-section (the profile closed by the
  // axis). Crossing count over the segments that span z, found through z bins.
  bool Inside(const Eigen::Vector2d& q) const {
    if (q.y() < zmin || q.y() >= zmax) return false;
    const int b = std::clamp(static_cast<int>((q.y() - zmin) / bin_h), 0, static_cast<int>(bins.size()) - 1);
    bool inside = false;
    for (int i : bins[b]) {
      const Eigen::Vector2d& a = poly[i];
      const Eigen::Vector2d& c = poly[i + 1];
      if ((a.y() > q.y()) != (c.y() > q.y()) && q.x() < a.x() + (q.y() - a.y()) * (c.x() - a.x()) / (c.y() - a.y()))
        inside = !inside;
    }
    return inside;  // the closing segment lies on the axis (r = 0): q.x() >= 0 never crosses it
  }
  void BuildBins(int n) {
    zmin = 1e300;
    zmax = -1e300;
    for (const auto& p : poly) zmin = std::min(zmin, p.y()), zmax = std::max(zmax, p.y());
    bin_h = (zmax - zmin) / n;
    bins.assign(n, {});
    for (int i = 0; i + 1 < static_cast<int>(poly.size()); ++i) {
      const double lo = std::min(poly[i].y(), poly[i + 1].y()), hi = std::max(poly[i].y(), poly[i + 1].y());
      const int b0 = std::clamp(static_cast<int>((lo - zmin) / bin_h), 0, n - 1);
      const int b1 = std::clamp(static_cast<int>((hi - zmin) / bin_h), 0, n - 1);
      for (int b = b0; b <= b1; ++b) bins[b].push_back(i);
    }
  }
  double zmin = 0, zmax = 0, bin_h = 1;
  std::vector<std::vector<int>> bins;

  // Arc length of the profile point closest to q.
  double ArcOf(const Eigen::Vector2d& q) const {
    double best = std::numeric_limits<double>::infinity(), s = 0;
    for (std::size_t i = 0; i + 1 < poly.size(); ++i) {
      const Eigen::Vector2d d = poly[i + 1] - poly[i];
      const double len2 = d.squaredNorm();
      const double t = len2 > 0 ? std::clamp((q - poly[i]).dot(d) / len2, 0.0, 1.0) : 0.0;
      const double e = (poly[i] + t * d - q).squaredNorm();
      if (e < best) {
        best = e;
        s = arc[i] + t * (arc[i + 1] - arc[i]);
      }
    }
    return s;
  }

  // The exact profile point at arc length s (via the dense samples' parameters).
  Eigen::Vector2d AtArc(double s) const {
    const auto it = std::upper_bound(arc.begin(), arc.end(), s);
    std::size_t i = std::clamp<std::size_t>(static_cast<std::size_t>(it - arc.begin()), 1, arc.size() - 1) - 1;
    const double w = arc[i + 1] > arc[i] ? (s - arc[i]) / (arc[i + 1] - arc[i]) : 0.0;
    if (poly_piece[i] == poly_piece[i + 1]) {
      const double t = poly_t[i] + w * (poly_t[i + 1] - poly_t[i]);
      return pieces[poly_piece[i]].At(t);
    }
    return poly[i] + w * (poly[i + 1] - poly[i]);
  }
};

Eigen::Vector2d RZ(const Eigen::Vector3d& p) { return {std::hypot(p.x(), p.y()), p.z()}; }

// A tube of 2 x 2 patches: `patches[a][s]` is the patch for along-segment a (u in [a, a+1]) and side s
// (v in [s, s+1]).
struct Tube {
  const BezierPatches* set;
  int patches[2][2];
  Eigen::Vector3d At(double u, double v) const {
    const int a = u < 1 ? 0 : 1;
    v = std::fmod(std::fmod(v, 2.0) + 2.0, 2.0);
    const int s = v < 1 ? 0 : 1;
    return EvalPatch(*set, patches[a][s], u - a, v - s);
  }
};

struct Chart {
  double theta_c;  // centre angle of the hole
  double Unwrap(double theta) const {
    double d = std::fmod(theta - theta_c, 2 * kPi);
    if (d > kPi) d -= 2 * kPi;
    if (d <= -kPi) d += 2 * kPi;
    return d;
  }
};

double Cross2(const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return (a - o).x() * (b - o).y() - (a - o).y() * (b - o).x();
}

double SignedArea(const std::vector<Eigen::Vector2d>& p) {
  double a = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const auto& q = p[i];
    const auto& r = p[(i + 1) % p.size()];
    a += q.x() * r.y() - q.y() * r.x();
  }
  return a / 2;
}

bool InPolygon(const std::vector<Eigen::Vector2d>& poly, const Eigen::Vector2d& q) {
  bool in = false;
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    const auto& a = poly[i];
    const auto& b = poly[j];
    if ((a.y() > q.y()) != (b.y() > q.y()) && q.x() < a.x() + (q.y() - a.y()) * (b.x() - a.x()) / (b.y() - a.y()))
      in = !in;
  }
  return in;
}

double DistToPolygon(const std::vector<Eigen::Vector2d>& poly, const Eigen::Vector2d& q) {
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < poly.size(); ++i) {
    const Eigen::Vector2d& a = poly[i];
    const Eigen::Vector2d d = poly[(i + 1) % poly.size()] - a;
    const double t = std::clamp((q - a).dot(d) / d.squaredNorm(), 0.0, 1.0);
    best = std::min(best, (a + t * d - q).norm());
  }
  return best;
}

[[noreturn]] void Broken(const std::string& what) {
  throw std::runtime_error("teapot construction failed: " + what +
                           " (a bug in sim/src/teapot.cc or a changed sim/data/newell_teapot.bpt)");
}

}  // namespace

// ------------------------------------------------------------------------------------ patches

BezierPatches ParseBezierPatches(const std::string& text, const std::string& name) {
  BezierPatches b;
  std::istringstream in(text);
  std::string line;
  int ln = 0;
  auto next = [&]() -> std::string {
    while (std::getline(in, line)) {
      ++ln;
      if (line.find_first_not_of(" \t\r") != std::string::npos) return line;
    }
    throw std::invalid_argument(name + ": file ends early (line " + std::to_string(ln) + ")");
  };
  auto numbers = [&](const std::string& l) {
    std::vector<double> v;
    std::string tok;
    std::istringstream s(l);
    while (std::getline(s, tok, ',')) {
      try {
        std::size_t used = 0;
        v.push_back(std::stod(tok, &used));
      } catch (...) {
        throw std::invalid_argument(name + ":" + std::to_string(ln) + ": expected comma-separated numbers, got '" + l + "'");
      }
    }
    return v;
  };
  const auto np = numbers(next());
  if (np.size() != 1 || np[0] < 1) throw std::invalid_argument(name + ":" + std::to_string(ln) + ": expected the patch count");
  for (int i = 0; i < static_cast<int>(np[0]); ++i) {
    const auto v = numbers(next());
    if (v.size() != 16) throw std::invalid_argument(name + ":" + std::to_string(ln) + ": a patch needs 16 indices");
    std::array<int, 16> p{};
    for (int k = 0; k < 16; ++k) p[k] = static_cast<int>(v[k]) - 1;
    b.patches.push_back(p);
  }
  const auto nv = numbers(next());
  if (nv.size() != 1 || nv[0] < 1) throw std::invalid_argument(name + ":" + std::to_string(ln) + ": expected the point count");
  for (int i = 0; i < static_cast<int>(nv[0]); ++i) {
    const auto v = numbers(next());
    if (v.size() != 3) throw std::invalid_argument(name + ":" + std::to_string(ln) + ": a point needs x, y, z");
    b.points.emplace_back(v[0], v[1], v[2]);
  }
  for (std::size_t i = 0; i < b.patches.size(); ++i)
    for (int k : b.patches[i])
      if (k < 0 || k >= static_cast<int>(b.points.size()))
        throw std::invalid_argument(name + ": patch " + std::to_string(i) + " uses point " + std::to_string(k + 1) +
                                    " of " + std::to_string(b.points.size()));
  return b;
}

const BezierPatches& NewellTeapotPatches() {
  static const BezierPatches b = ParseBezierPatches(kNewellTeapotPatchText, "sim/data/newell_teapot.bpt");
  return b;
}

Eigen::Vector3d EvalPatch(const BezierPatches& set, int patch, double u, double v) {
  Eigen::Vector3d q = Eigen::Vector3d::Zero();
  const auto& idx = set.patches.at(patch);
  for (int r = 0; r < 4; ++r) {
    const double bu = Bern(r, u);
    for (int c = 0; c < 4; ++c) q += bu * Bern(c, v) * set.points[idx[r * 4 + c]];
  }
  return q;
}

void TeapotOptions::Check() const {
  auto bad = [](const std::string& f, const std::string& why) { throw std::invalid_argument("teapot options: " + f + " " + why); };
  if (!(body_radius_m > 0.001 && body_radius_m < 10)) bad("body_radius_m", "must be in 0.001..10 m");
  if (around < 16 || around > 1024) bad("around", "must be in 16..1024");
  if (profile < 16 || profile > 1024) bad("profile", "must be in 16..1024");
  if (tube_around < 8 || tube_around > 256 || tube_around % 2) bad("tube_around", "must be even, 8..256");
  if (handle_along < 4 || handle_along > 1024) bad("handle_along", "must be in 4..1024");
  if (spout_along < 4 || spout_along > 1024) bad("spout_along", "must be in 4..1024");
}

// ------------------------------------------------------------------------------------ teapot

planner::TriangleMesh MakeTeapot(const TeapotOptions& o) {
  o.Check();
  const BezierPatches& P = NewellTeapotPatches();
  if (P.patches.size() != 32) Broken("expected Newell's 32 patches");

  // --- the body's profile
  // Revolved parts (their y = 0, x > 0 column): rim 0, upper body 4, lower body 8, knob 20, lid 24,
  // bottom 28.
  std::vector<Cubic> parts;
  for (int pi : {0, 4, 8, 20, 24, 28}) {
    if (pi == 28 && o.flat_base) continue;
    Cubic c;
    for (int r = 0; r < 4; ++r) {
      const Eigen::Vector3d& q = P.points[P.patches[pi][r * 4]];
      if (std::abs(q.y()) > 1e-9 || q.x() < -1e-9) Broken("patch " + std::to_string(pi) + "'s first column is not in the x-z half plane");
      c.p[r] = {q.x(), q.z()};
    }
    parts.push_back(c);
  }
  Profile prof;
  {
    // Start at the bottom centre (r = 0, lowest z), chain by nearest endpoint, bridge gaps by lines.
    Eigen::Vector2d cur(0, 0);
    if (o.flat_base) {
      // the lower body's bottom end: the flat base goes from the axis to it
      Eigen::Vector2d foot(1e9, 1e9);
      for (const auto& c : parts)
        for (const auto& e : {c.p[0], c.p[3]})
          if (e.y() < foot.y()) foot = e;
      prof.pieces.push_back(Cubic::Line({0, 0}, {foot.x(), 0}));
      prof.pieces.push_back(Cubic::Line({foot.x(), 0}, foot));
      cur = foot;
    }
    std::vector<bool> used(parts.size(), false);
    for (std::size_t n = 0; n < parts.size(); ++n) {
      int best = -1;
      bool rev = false;
      double bd = 1e300;
      for (std::size_t k = 0; k < parts.size(); ++k) {
        if (used[k]) continue;
        const double d0 = (parts[k].p[0] - cur).norm(), d3 = (parts[k].p[3] - cur).norm();
        if (d0 < bd) bd = d0, best = static_cast<int>(k), rev = false;
        if (d3 < bd) bd = d3, best = static_cast<int>(k), rev = true;
      }
      Cubic c = rev ? parts[best].Reversed() : parts[best];
      used[best] = true;
      if (bd > 1e-9) prof.pieces.push_back(Cubic::Line(cur, c.p[0]));  // the lid/rim gap
      prof.pieces.push_back(c);
      cur = c.p[3];
    }
    if (std::abs(cur.x()) > 1e-9) Broken("the profile does not end on the axis");
  }
  prof.Densify(600);
  prof.BuildBins(512);

  // --- body samples along the profile (by arc length, piece ends kept: they are creases)
  std::vector<double> s_samples = {0.0};
  {
    std::vector<double> piece_len(prof.pieces.size(), 0.0), piece_start(prof.pieces.size(), 0.0);
    for (std::size_t i = 1; i < prof.poly.size(); ++i) piece_len[prof.poly_piece[i]] += prof.arc[i] - prof.arc[i - 1];
    for (std::size_t k = 1; k < prof.pieces.size(); ++k) piece_start[k] = piece_start[k - 1] + piece_len[k - 1];
    for (std::size_t k = 0; k < prof.pieces.size(); ++k) {
      const int n = std::max(1, static_cast<int>(std::lround(o.profile * piece_len[k] / prof.length)));
      for (int i = 1; i <= n; ++i) s_samples.push_back(piece_start[k] + piece_len[k] * i / n);
    }
    s_samples.back() = prof.length;
  }
  const int J = static_cast<int>(s_samples.size()) - 1;  // segments; samples 0..J, 0 and J on the axis
  const int N = o.around;
  std::vector<Eigen::Vector2d> rz(J + 1);
  for (int j = 0; j <= J; ++j) rz[j] = prof.AtArc(s_samples[j]);
  rz[0] = {0, rz[0].y()};
  rz[J] = {0, rz[J].y()};

  planner::TriangleMesh m;
  auto add = [&m](const Eigen::Vector3d& p) {
    m.vertices.push_back(p);
    return static_cast<int>(m.vertices.size()) - 1;
  };
  // body vertex ids: pole bottom, rings j = 1..J-1, pole top
  const int pole_b = add({0, 0, rz[0].y()});
  std::vector<std::vector<int>> ring(J + 1);
  for (int j = 1; j < J; ++j)
    for (int i = 0; i < N; ++i) {
      const double th = 2 * kPi * i / N;
      ring[j].push_back(add({rz[j].x() * std::cos(th), rz[j].x() * std::sin(th), rz[j].y()}));
    }
  const int pole_t = add({0, 0, rz[J].y()});
  auto gv = [&](int i, int j) {
    if (j == 0) return pole_b;
    if (j == J) return pole_t;
    return ring[j][((i % N) + N) % N];
  };
  // cells (i, j): between rings j and j+1, angles i and i+1; removed[] marks the holes
  std::vector<std::vector<int>> removed(N, std::vector<int>(J, 0));

  // --- tubes
  const Tube handle{&P, {{12, 13}, {14, 15}}};
  const Tube spout{&P, {{16, 17}, {18, 19}}};
  for (const Tube* t : {&handle, &spout})  // continuity of the 2 x 2 assembly
    for (double u : {0.0, 0.5, 1.0, 1.5, 2.0})
      for (double v : {1.0, 2.0}) {
        const double e = (t->At(u, v - 1e-12) - t->At(u, v + 1e-12)).norm();
        if (e > 1e-6) Broken("tube patches do not join at v = " + std::to_string(v));
      }
  const int M = o.tube_around;
  auto inside = [&](const Eigen::Vector3d& p) { return prof.Inside(RZ(p)); };
  // Where a tube line between u_in (inside the body) and u_out (outside) crosses the body's surface.
  auto trim = [&](const Tube& t, double v, double u_in, double u_out) {
    if (!inside(t.At(u_in, v))) Broken("a tube end is not inside the body");
    const int steps = 128;
    double a = u_in, b = u_in;
    for (int i = 1; i <= steps; ++i) {
      b = u_in + (u_out - u_in) * i / steps;
      if (!inside(t.At(b, v))) break;
      a = b;
    }
    if (inside(t.At(b, v))) Broken("a tube line never leaves the body");
    for (int it = 0; it < 60; ++it) {
      const double c = 0.5 * (a + b);
      (inside(t.At(c, v)) ? a : b) = c;
    }
    return b;  // just outside (or on) the surface
  };

  struct TubeMesh {
    std::vector<std::vector<int>> ids;  // [k][l]
  };
  auto build_tube = [&](const Tube& t, int K, const std::vector<double>& u0, const std::vector<double>& u1) {
    TubeMesh tm;
    tm.ids.assign(M, std::vector<int>(K + 1));
    // samples evenly spaced in arc length along each tube line (the patches' u is far from uniform:
    // the spout's short lip takes half of it)
    for (int k = 0; k < M; ++k) {
      const double v = 2.0 * k / M;
      constexpr int kDense = 512;
      std::vector<double> len(kDense + 1, 0.0);
      for (int i = 1; i <= kDense; ++i)
        len[i] = len[i - 1] + (t.At(u0[k] + (u1[k] - u0[k]) * i / kDense, v) -
                               t.At(u0[k] + (u1[k] - u0[k]) * (i - 1) / kDense, v)).norm();
      for (int l = 0; l <= K; ++l) {
        const double target = len[kDense] * l / K;
        const auto it = std::lower_bound(len.begin(), len.end(), target);
        const int i = std::clamp(static_cast<int>(it - len.begin()), 1, kDense);
        const double w = len[i] > len[i - 1] ? (target - len[i - 1]) / (len[i] - len[i - 1]) : 0.0;
        const double u = l == 0 ? u0[k] : l == K ? u1[k] : u0[k] + (u1[k] - u0[k]) * (i - 1 + w) / kDense;
        tm.ids[k][l] = add(t.At(u, v));
      }
    }
    // orientation: outward = away from the cross-section's centroid
    const int lm = K / 2;
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (int k = 0; k < M; ++k) c += m.vertices[tm.ids[k][lm]];
    c /= M;
    const Eigen::Vector3d& a = m.vertices[tm.ids[0][lm]];
    const Eigen::Vector3d& b = m.vertices[tm.ids[1][lm]];
    const Eigen::Vector3d& d = m.vertices[tm.ids[1][lm + 1]];
    const bool flip = (b - a).cross(d - a).dot(a - c) < 0;
    for (int k = 0; k < M; ++k)
      for (int l = 0; l < K; ++l) {
        const int p00 = tm.ids[k][l], p10 = tm.ids[(k + 1) % M][l], p11 = tm.ids[(k + 1) % M][l + 1], p01 = tm.ids[k][l + 1];
        if (!flip) {
          m.faces.emplace_back(p00, p10, p11);
          m.faces.emplace_back(p00, p11, p01);
        } else {
          m.faces.emplace_back(p00, p11, p10);
          m.faces.emplace_back(p00, p01, p11);
        }
      }
    return tm;
  };

  std::vector<double> hu0(M), hu1(M), su0(M), su1(M, 2.0);
  for (int k = 0; k < M; ++k) {
    const double v = 2.0 * k / M;
    hu0[k] = trim(handle, v, -0.1, 1.0);
    hu1[k] = trim(handle, v, 2.1, 1.0);
    su0[k] = trim(spout, v, -0.1, 1.0);
  }
  const TubeMesh hm = build_tube(handle, o.handle_along, hu0, hu1);
  const TubeMesh sm = build_tube(spout, o.spout_along, su0, su1);

  // spout tip cap: a fan, facing along the spout
  {
    const int K = o.spout_along;
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (int k = 0; k < M; ++k) c += m.vertices[sm.ids[k][K]];
    c /= M;
    // outwards: from the spout's base towards the tip (the lip curls down at the very end, so the
    // last segment's direction would mislead)
    Eigen::Vector3d base = Eigen::Vector3d::Zero();
    for (int k = 0; k < M; ++k) base += m.vertices[sm.ids[k][0]];
    const Eigen::Vector3d along = c - base / M;
    const int ci = add(c);
    const bool flip = (m.vertices[sm.ids[0][K]] - c).cross(m.vertices[sm.ids[1][K]] - c).dot(along) < 0;
    for (int k = 0; k < M; ++k) {
      const int a = sm.ids[k][K], b = sm.ids[(k + 1) % M][K];
      if (!flip) m.faces.emplace_back(ci, a, b);
      else m.faces.emplace_back(ci, b, a);
    }
  }

  // --- holes in the body and the zippers
  auto chart_grid = [&](const Chart& ch, int i, int j) {
    const double th = ch.Unwrap(2 * kPi * (((i % N) + N) % N) / N);
    return Eigen::Vector2d(th * rz[j].x(), s_samples[j]);
  };
  auto stitch = [&](const std::vector<int>& tube_ring, double theta_c, const char* what) {
    const Chart ch{theta_c};
    std::vector<Eigen::Vector2d> B;
    for (int id : tube_ring) {
      const Eigen::Vector3d& p = m.vertices[id];
      const Eigen::Vector2d q = RZ(p);
      B.emplace_back(ch.Unwrap(std::atan2(p.y(), p.x())) * q.x(), prof.ArcOf(q));
    }
    std::vector<int> Bid = tube_ring;
    if (SignedArea(B) < 0) {
      std::reverse(B.begin(), B.end());
      std::reverse(Bid.begin(), Bid.end());
    }
    // remove cells touching the ring's inside (with a margin against slivers)
    double cell = 1e9;
    for (int j = 1; j + 1 < J; ++j) cell = std::min(cell, s_samples[j + 1] - s_samples[j]);
    const int ic = static_cast<int>(std::lround(theta_c / (2 * kPi) * N));
    double smin = 1e9, smax = -1e9;
    for (const auto& b : B) smin = std::min(smin, b.y()), smax = std::max(smax, b.y());
    std::vector<std::pair<int, int>> cells;
    for (int di = -N / 4; di <= N / 4; ++di) {
      const int i = ((ic + di) % N + N) % N;
      for (int j = 1; j + 1 < J; ++j) {
        if (s_samples[j + 1] < smin - 4 * cell || s_samples[j] > smax + 4 * cell) continue;
        const Eigen::Vector2d c[4] = {chart_grid(ch, i, j), chart_grid(ch, i + 1, j), chart_grid(ch, i + 1, j + 1),
                                      chart_grid(ch, i, j + 1)};
        if (c[1].x() < c[0].x()) continue;  // the cell straddling the chart's cut (far side)
        const double margin = 0.35 * std::min((c[1] - c[0]).norm(), (c[3] - c[0]).norm());
        bool hit = false;
        for (const auto& q : c) hit |= InPolygon(B, q) || DistToPolygon(B, q) < margin;
        const std::vector<Eigen::Vector2d> quad(c, c + 4);
        for (const auto& b : B) hit |= InPolygon(quad, b);
        if (hit && !removed[i][j]) {
          removed[i][j] = 1;
          cells.emplace_back(i, j);
        }
      }
    }
    if (cells.empty()) Broken(std::string(what) + ": no body cells under the ring");
    // The boundary of the removed cells, counter-clockwise in the chart (i ~ angle, j ~ arc length);
    // fix pinches (two removed cells touching at a corner only) by removing more cells.
    std::vector<int> A;
    for (int attempt = 0; attempt < 20; ++attempt) {
      std::map<std::pair<int, int>, int> edges;  // directed (from, to) vertex pair -> count
      auto edge = [&](int a, int b) {
        auto it = edges.find({b, a});
        if (it != edges.end()) edges.erase(it);
        else edges[{a, b}] = 1;
      };
      std::map<int, std::pair<int, int>> cell_of_vertex;
      for (auto [i, j] : cells) {
        const int v00 = gv(i, j), v10 = gv(i + 1, j), v11 = gv(i + 1, j + 1), v01 = gv(i, j + 1);
        edge(v00, v10);
        edge(v10, v11);
        edge(v11, v01);
        edge(v01, v00);
      }
      std::map<int, std::vector<int>> next;
      for (const auto& [e, c] : edges) next[e.first].push_back(e.second);
      int pinch = -1;
      for (const auto& [v, outs] : next)
        if (outs.size() > 1) pinch = v;
      if (pinch >= 0) {
        // remove the (non-removed) cells around the pinch vertex
        for (int i = 0; i < N; ++i)
          for (int j = 1; j + 1 < J; ++j)
            if (!removed[i][j] && (gv(i, j) == pinch || gv(i + 1, j) == pinch || gv(i + 1, j + 1) == pinch || gv(i, j + 1) == pinch)) {
              removed[i][j] = 1;
              cells.emplace_back(i, j);
            }
        continue;
      }
      const int start = next.begin()->first;
      A.clear();
      int v = start;
      do {
        A.push_back(v);
        v = next.at(v).front();
      } while (v != start && A.size() <= edges.size());
      if (A.size() != edges.size()) Broken(std::string(what) + ": the removed cells have more than one boundary");
      break;
    }
    if (A.empty()) Broken(std::string(what) + ": could not make a simple hole");
    // chart coordinates of A (grid vertices)
    std::map<int, Eigen::Vector2d> gchart;
    for (auto [i, j] : cells) {
      gchart[gv(i, j)] = chart_grid(ch, i, j);
      gchart[gv(i + 1, j)] = chart_grid(ch, i + 1, j);
      gchart[gv(i + 1, j + 1)] = chart_grid(ch, i + 1, j + 1);
      gchart[gv(i, j + 1)] = chart_grid(ch, i, j + 1);
    }
    std::vector<Eigen::Vector2d> Ac;
    for (int id : A) Ac.push_back(gchart.at(id));
    if (SignedArea(Ac) <= 0) Broken(std::string(what) + ": the hole's boundary is not counter-clockwise");
    // zipper: start at the closest pair
    const int na = static_cast<int>(A.size()), nb = static_cast<int>(B.size());
    int a0 = 0, b0 = 0;
    double bd = 1e300;
    for (int i = 0; i < na; ++i)
      for (int j = 0; j < nb; ++j)
        if ((Ac[i] - B[j]).squaredNorm() < bd) bd = (Ac[i] - B[j]).squaredNorm(), a0 = i, b0 = j;
    int ia = 0, jb = 0;
    while (ia < na || jb < nb) {
      const int i = (a0 + ia) % na, i1 = (a0 + ia + 1) % na, j = (b0 + jb) % nb, j1 = (b0 + jb + 1) % nb;
      const bool can_a = ia < na && Cross2(Ac[i], Ac[i1], B[j]) > 0;
      const bool can_b = jb < nb && Cross2(Ac[i], B[j1], B[j]) > 0;
      bool take_a;
      if (can_a && can_b) take_a = (Ac[i1] - B[j]).squaredNorm() < (Ac[i] - B[j1]).squaredNorm();
      else if (can_a) take_a = true;
      else if (can_b) take_a = false;
      else Broken(std::string(what) + ": the zipper found no valid triangle");
      if (take_a) {
        m.faces.emplace_back(A[i], A[i1], Bid[j]);
        ++ia;
      } else {
        m.faces.emplace_back(A[i], Bid[j1], Bid[j]);
        ++jb;
      }
    }
  };
  std::vector<int> h_top(M), h_bot(M), s_base(M);
  for (int k = 0; k < M; ++k) {
    h_top[k] = hm.ids[k][0];
    h_bot[k] = hm.ids[k][o.handle_along];
    s_base[k] = sm.ids[k][0];
  }
  stitch(h_top, kPi, "handle (upper end)");
  stitch(h_bot, kPi, "handle (lower end)");
  stitch(s_base, 0.0, "spout");

  // --- the body's remaining cells
  for (int i = 0; i < N; ++i) {
    m.faces.emplace_back(pole_b, gv(i + 1, 1), gv(i, 1));  // bottom fan (outward = down)
    for (int j = 1; j + 1 < J; ++j) {
      if (removed[i][j]) continue;
      const int p00 = gv(i, j), p10 = gv(i + 1, j), p11 = gv(i + 1, j + 1), p01 = gv(i, j + 1);
      m.faces.emplace_back(p00, p10, p11);
      m.faces.emplace_back(p00, p11, p01);
    }
    m.faces.emplace_back(gv(i, J - 1), gv(i + 1, J - 1), pole_t);
  }

  planner::RemoveUnreferencedVertices(m);
  const double scale = o.body_radius_m / 2.0;  // Newell's body radius is 2.0 units
  for (auto& v : m.vertices) v *= scale;

  const planner::MeshTopology t = planner::AnalyzeTopology(m);
  if (std::getenv("NGARIG_TEAPOT_DEBUG")) planner::SaveMesh(m, "/tmp/scratch/teapot_dbg.ply", {.binary = false});
  if (!t.closed || !t.manifold || !t.oriented || t.genus != 1 || t.components != 1)
    Broken("the result is not a closed oriented genus-1 manifold (boundary edges " + std::to_string(t.boundary_edges) +
           ", non-manifold edges " + std::to_string(t.nonmanifold_edges) + ", misoriented edges " +
           std::to_string(t.misoriented_edges) + ", non-manifold vertices " + std::to_string(t.nonmanifold_vertices) +
           ", components " + std::to_string(t.components) + ", genus " + std::to_string(t.genus) + ")");
  if (!(planner::SignedVolume(m) > 0)) Broken("the surface is oriented inwards");
  return m;
}

}  // namespace ngarig::sim
