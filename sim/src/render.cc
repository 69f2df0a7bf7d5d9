// Scene construction: the object (teapot or mesh file), its normals and material, the boards' tag
// bitmaps and printed labels, the room.
#include <spdlog/spdlog.h>

#include <cmath>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "ngarig/planner/mesh_io.h"
#include "render_impl.h"
#include "ngarig/util/image_read.h"

namespace ngarig::sim {
namespace {

float SrgbToLinear(float c) { return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f); }

// Hashed value noise in [0, 1] with smooth interpolation. The lattice value at (x, y, z) is
// Finish(x A ^ y B ^ z C) & 0xffffff (uint32 arithmetic); a cell's eight corners share the products
// ((x + 1) A = x A + A), and the interpolated result is scaled to [0, 1] once.
constexpr uint32_t kHashA = 0x8da6b343u, kHashB = 0xd8163841u, kHashC = 0xcb1ab31fu;
inline uint32_t Finish(uint32_t h) {
  h ^= h >> 13;
  h *= 0x5bd1e995u;
  h ^= h >> 15;
  return h;
}
constexpr float kLatticeScale = 1.0f / 16777215.0f;
[[maybe_unused]] float ValueNoise(const Eigen::Vector3d& p) {  // (the scalar form of ValueNoise4)
  const double fx = std::floor(p.x()), fy = std::floor(p.y()), fz = std::floor(p.z());
  const int x = static_cast<int>(fx), y = static_cast<int>(fy), z = static_cast<int>(fz);
  auto s = [](double t) { return static_cast<float>(t * t * (3 - 2 * t)); };
  const float u = s(p.x() - fx), v = s(p.y() - fy), w = s(p.z() - fz);
  const uint32_t X0 = static_cast<uint32_t>(x) * kHashA, X1 = X0 + kHashA;
  const uint32_t Y0 = static_cast<uint32_t>(y) * kHashB, Y1 = Y0 + kHashB;
  const uint32_t Z0 = static_cast<uint32_t>(z) * kHashC, Z1 = Z0 + kHashC;
  const uint32_t h[8] = {X0 ^ Y0 ^ Z0, X1 ^ Y0 ^ Z0, X0 ^ Y1 ^ Z0, X1 ^ Y1 ^ Z0,
                         X0 ^ Y0 ^ Z1, X1 ^ Y0 ^ Z1, X0 ^ Y1 ^ Z1, X1 ^ Y1 ^ Z1};
  float L[8];
  for (int k = 0; k < 8; ++k) L[k] = static_cast<float>(Finish(h[k]) & 0xffffffu);
  auto lerp = [](float a, float b, float t) { return a + (b - a) * t; };
  const float c00 = lerp(L[0], L[1], u), c10 = lerp(L[2], L[3], u), c01 = lerp(L[4], L[5], u), c11 = lerp(L[6], L[7], u);
  return lerp(lerp(c00, c10, v), lerp(c01, c11, v), w) * kLatticeScale;
}
float ValueNoise2(double px, double py, int layer) {
  const double fx = std::floor(px), fy = std::floor(py);
  const int x = static_cast<int>(fx), y = static_cast<int>(fy);
  auto s = [](double t) { return static_cast<float>(t * t * (3 - 2 * t)); };
  const float u = s(px - fx), v = s(py - fy);
  const uint32_t X0 = static_cast<uint32_t>(x) * kHashA, X1 = X0 + kHashA;
  const uint32_t Y0 = static_cast<uint32_t>(y) * kHashB, Y1 = Y0 + kHashB;
  const uint32_t Z = static_cast<uint32_t>(layer) * kHashC;
  const float a = static_cast<float>(Finish(X0 ^ Y0 ^ Z) & 0xffffffu), b = static_cast<float>(Finish(X1 ^ Y0 ^ Z) & 0xffffffu),
              c = static_cast<float>(Finish(X0 ^ Y1 ^ Z) & 0xffffffu), d = static_cast<float>(Finish(X1 ^ Y1 ^ Z) & 0xffffffu);
  return ((a + (b - a) * u) + ((c + (d - c) * u) - (a + (b - a) * u)) * v) * kLatticeScale;
}
// Four ValueNoise at once (the glaze's octaves): the same values, the hashing and the interpolation
// four lanes wide where SSE2 is there.
void ValueNoise4(const Eigen::Vector3d (&p)[4], float out[4]) {
#if defined(__SSE2__)
  alignas(16) int32_t ix[4], iy[4], iz[4];
  alignas(16) float u[4], v[4], w[4];
  auto s = [](double t) { return static_cast<float>(t * t * (3 - 2 * t)); };
  for (int k = 0; k < 4; ++k) {
    const double fx = std::floor(p[k].x()), fy = std::floor(p[k].y()), fz = std::floor(p[k].z());
    ix[k] = static_cast<int>(fx), iy[k] = static_cast<int>(fy), iz[k] = static_cast<int>(fz);
    u[k] = s(p[k].x() - fx), v[k] = s(p[k].y() - fy), w[k] = s(p[k].z() - fz);
  }
  // the low 32 bits of the lanes' products
  auto mul = [](__m128i a, __m128i b) {
    const __m128i even = _mm_mul_epu32(a, b);
    const __m128i odd = _mm_mul_epu32(_mm_srli_epi64(a, 32), _mm_srli_epi64(b, 32));
    return _mm_unpacklo_epi32(_mm_shuffle_epi32(even, _MM_SHUFFLE(0, 0, 2, 0)), _mm_shuffle_epi32(odd, _MM_SHUFFLE(0, 0, 2, 0)));
  };
  const __m128i A = _mm_set1_epi32(static_cast<int32_t>(kHashA)), B = _mm_set1_epi32(static_cast<int32_t>(kHashB)),
                C = _mm_set1_epi32(static_cast<int32_t>(kHashC)), M = _mm_set1_epi32(0x5bd1e995);
  const __m128i X0 = mul(_mm_load_si128(reinterpret_cast<const __m128i*>(ix)), A), X1 = _mm_add_epi32(X0, A);
  const __m128i Y0 = mul(_mm_load_si128(reinterpret_cast<const __m128i*>(iy)), B), Y1 = _mm_add_epi32(Y0, B);
  const __m128i Z0 = mul(_mm_load_si128(reinterpret_cast<const __m128i*>(iz)), C), Z1 = _mm_add_epi32(Z0, C);
  const __m128i mask = _mm_set1_epi32(0xffffff);
  auto lattice = [&](__m128i x, __m128i y, __m128i z) {
    __m128i h = _mm_xor_si128(_mm_xor_si128(x, y), z);
    h = _mm_xor_si128(h, _mm_srli_epi32(h, 13));
    h = mul(h, M);
    h = _mm_xor_si128(h, _mm_srli_epi32(h, 15));
    return _mm_cvtepi32_ps(_mm_and_si128(h, mask));
  };
  const __m128 U = _mm_load_ps(u), V = _mm_load_ps(v), W = _mm_load_ps(w);
  auto lerp = [](__m128 a, __m128 b, __m128 t) { return _mm_add_ps(a, _mm_mul_ps(_mm_sub_ps(b, a), t)); };
  const __m128 c00 = lerp(lattice(X0, Y0, Z0), lattice(X1, Y0, Z0), U);
  const __m128 c10 = lerp(lattice(X0, Y1, Z0), lattice(X1, Y1, Z0), U);
  const __m128 c01 = lerp(lattice(X0, Y0, Z1), lattice(X1, Y0, Z1), U);
  const __m128 c11 = lerp(lattice(X0, Y1, Z1), lattice(X1, Y1, Z1), U);
  _mm_storeu_ps(out, _mm_mul_ps(lerp(lerp(c00, c10, V), lerp(c01, c11, V), W), _mm_set1_ps(kLatticeScale)));
#else
  for (int k = 0; k < 4; ++k) out[k] = ValueNoise(p[k]);
#endif
}
float Smoothstep(float a, float b, float x) {
  const float t = std::clamp((x - a) * (1.0f / (b - a)), 0.0f, 1.0f);  // (inlined: the reciprocal folds)
  return t * t * (3 - 2 * t);
}

}  // namespace

Rgb CeramicAlbedo(const Eigen::Vector3d& p) {
  // A glazed stoneware look: cream and terracotta mottling on a ~2 cm scale, finer variation at
  // ~7 mm, dark iron speckles of ~3 mm, and thin painted bands around the body. Colours avoid the
  // backdrop's blue so silhouettes stay separable.
  // (the scales as multiplications: divisions are slow and this runs for every ray that hits the object)
  constexpr double kInvMottle = 1 / 0.018, kInvSpeckle = 1 / 0.0032, kBand = 2 * std::numbers::pi / 0.028;
  const Eigen::Vector3d q = p * kInvMottle;
  const Eigen::Vector3d at[4] = {q, q * 2.7 + Eigen::Vector3d(5.1, 1.3, 7.7), q * 7.3 + Eigen::Vector3d(2.2, 9.4, 3.1),
                                 p * kInvSpeckle + Eigen::Vector3d(11.0, 3.0, 17.0)};
  float noise[4];
  ValueNoise4(at, noise);
  const float n1 = 0.55f * noise[0] + 0.30f * noise[1] + 0.15f * noise[2];
  const Rgb cream(0.80f, 0.60f, 0.34f), terracotta(0.52f, 0.15f, 0.06f), ochre(0.62f, 0.38f, 0.07f),
      iron(0.11f, 0.05f, 0.025f);
  Rgb c = cream + (terracotta - cream) * Smoothstep(0.40f, 0.60f, n1);
  const float band = std::sin(static_cast<float>(p.z() * kBand));
  c = c + (ochre - c) * (0.65f * Smoothstep(0.86f, 0.93f, band));
  const float n2 = noise[3];
  c = c + (iron - c) * Smoothstep(0.74f, 0.80f, n2);
  return c;
}

// Slowly varying colour (issue #16's suite): tan, blue and dark grey blended over ~10 cm, no fine
// texture at all, so a voxel's footprints differ between views by shading far more than by colour.
Rgb SmoothAlbedo(const Eigen::Vector3d& p) {
  const Eigen::Vector3d at[4] = {p * (1 / 0.10), p * (1 / 0.07) + Eigen::Vector3d(3.7, 8.1, 1.9),
                                 p * (1 / 0.13) + Eigen::Vector3d(6.3, 2.9, 4.4), p};
  float n[4];
  ValueNoise4(at, n);
  const Rgb tan(0.58f, 0.42f, 0.26f), blue(0.09f, 0.18f, 0.50f), dark(0.07f, 0.07f, 0.08f), green(0.20f, 0.42f, 0.18f);
  Rgb c = tan + (blue - tan) * Smoothstep(0.30f, 0.70f, n[0]);
  c = c + (green - c) * (0.6f * Smoothstep(0.45f, 0.75f, n[2]));
  c = c + (dark - c) * (0.75f * Smoothstep(0.50f, 0.80f, n[1]));
  return c;
}

// Large uniform patches (issue #16's suite): the Voronoi cells of a jittered 45 mm lattice, each one
// flat colour from a palette that includes a blue near the backdrop's, a dark grey near the plate's
// and a white near the boards' paper. Inside a patch nothing tells two views apart but shading.
Rgb PatchAlbedo(const Eigen::Vector3d& p) {
  constexpr double kCell = 0.045;
  const Eigen::Vector3d q = p * (1 / kCell);
  const int cx = static_cast<int>(std::floor(q.x())), cy = static_cast<int>(std::floor(q.y())),
            cz = static_cast<int>(std::floor(q.z()));
  double best = 1e30;
  uint32_t best_h = 0;
  for (int dz = -1; dz <= 1; ++dz)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const uint32_t h = Finish(static_cast<uint32_t>(cx + dx) * kHashA ^ static_cast<uint32_t>(cy + dy) * kHashB ^
                                  static_cast<uint32_t>(cz + dz) * kHashC);
        const uint32_t h2 = Finish(h ^ 0x9e3779b9u), h3 = Finish(h2 ^ 0x7f4a7c15u);
        const Eigen::Vector3d site(cx + dx + 0.15 + 0.7 * static_cast<double>(h & 0xffffu) / 65535.0,
                                   cy + dy + 0.15 + 0.7 * static_cast<double>(h2 & 0xffffu) / 65535.0,
                                   cz + dz + 0.15 + 0.7 * static_cast<double>(h3 & 0xffffu) / 65535.0);
        const double d = (site - q).squaredNorm();
        if (d < best) best = d, best_h = Finish(h3 ^ 0x632be5abu);
      }
  static const Rgb palette[7] = {Rgb(0.74f, 0.73f, 0.70f), Rgb(0.55f, 0.06f, 0.05f), Rgb(0.05f, 0.12f, 0.36f),
                                 Rgb(0.07f, 0.07f, 0.075f), Rgb(0.70f, 0.52f, 0.08f), Rgb(0.10f, 0.34f, 0.12f),
                                 Rgb(0.32f, 0.20f, 0.45f)};
  return palette[(best_h >> 8) % 7];
}

float FloorPattern(const Eigen::Vector3d& p) {
  // grain along world x, slow blotches
  const float grain = ValueNoise2(p.x() * (1 / 0.08), p.y() * (1 / 0.004), 1);
  const float blotch = ValueNoise2(p.x() * 4.0, p.y() * 4.0, 2);
  return 0.82f + 0.18f * grain + 0.15f * (blotch - 0.5f);
}

Rgb SceneImpl::BoardAlbedo(const BoardPrim& b, const Eigen::Vector2d& p, BoardInk& ink, int& region) const {
  static const Rgb paper(0.82f, 0.82f, 0.80f), black(0.035f, 0.035f, 0.035f), label_ink(0.17f, 0.17f, 0.17f);
  ink = BoardInk::kPaper;
  region = 0;
  const int ti = b.NearestTag(p);
  if (ti < 0) return paper;
  const BoardPrim::FastTag& f = b.fast[ti];
  // tag image coordinates (u right, v down, cells)
  const double dx = p.x() - f.cx, dy = p.y() - f.cy;
  const double lx = f.c * dx + f.s * dy, ly = -f.s * dx + f.c * dy;
  const double u = lx * f.inv_cell + f.half, v = f.half - ly * f.inv_cell;
  if (u >= 0 && v >= 0 && u < f.width && v < f.width) {
    if (b.bitmaps[ti].at(static_cast<int>(u), static_cast<int>(v)) == 0) {
      ink = BoardInk::kInk;
      return black;
    }
    return paper;
  }
  if (f.label < 0) return paper;
  const LabelTexture& L = b.labels[f.label];
  const double ex = p.x() - L.centre.x(), ey = p.y() - L.centre.y();
  const double ax = f.c * ex + f.s * ey, ay = -f.s * ex + f.c * ey;  // labels share their tag's rotation
  if (std::abs(ax) > L.half_w || std::abs(ay) > L.half_h) return paper;
  const int ix = std::clamp(static_cast<int>((ax + L.half_w) * L.px_per_m), 0, L.cover.cols - 1);
  const int iy = std::clamp(static_cast<int>((L.half_h - ay) * L.px_per_m), 0, L.cover.rows - 1);
  const float a = L.cover.at<uint8_t>(iy, ix) / 255.0f;
  ink = BoardInk::kLabel;
  region = f.label + 1;
  return paper + (label_ink - paper) * a;
}

namespace {
// Area of the convex polygon p (n vertices) clipped to the unit cell [x0, x0+1] x [y0, y0+1].
double ClipArea(const double (*p)[2], int n, double x0, double y0) {
  double a[12][2], b[12][2];
  int na = n;
  for (int i = 0; i < n; ++i) a[i][0] = p[i][0], a[i][1] = p[i][1];
  // clip against x >= x0, x <= x0 + 1, y >= y0, y <= y0 + 1
  for (int edge = 0; edge < 4 && na > 0; ++edge) {
    const int axis = edge / 2;
    const double lim = (edge % 2 == 0) ? (axis == 0 ? x0 : y0) : (axis == 0 ? x0 + 1 : y0 + 1);
    const bool keep_ge = edge % 2 == 0;
    int nb = 0;
    for (int i = 0; i < na; ++i) {
      const double* P = a[i];
      const double* Q = a[(i + 1) % na];
      const bool pin = keep_ge ? P[axis] >= lim : P[axis] <= lim;
      const bool qin = keep_ge ? Q[axis] >= lim : Q[axis] <= lim;
      if (pin) b[nb][0] = P[0], b[nb][1] = P[1], ++nb;
      if (pin != qin) {
        const double t = (lim - P[axis]) / (Q[axis] - P[axis]);
        b[nb][0] = P[0] + t * (Q[0] - P[0]);
        b[nb][1] = P[1] + t * (Q[1] - P[1]);
        ++nb;
      }
    }
    na = nb;
    for (int i = 0; i < na; ++i) a[i][0] = b[i][0], a[i][1] = b[i][1];
  }
  double area = 0;
  for (int i = 0; i < na; ++i) area += a[i][0] * a[(i + 1) % na][1] - a[(i + 1) % na][0] * a[i][1];
  return std::abs(area) / 2;
}
}  // namespace

bool SceneImpl::PrintCoverage(const BoardPrim& b, const Eigen::Vector2d q[4], Rgb& mean) const {
  static const Rgb paper(0.82f, 0.82f, 0.80f), black(0.035f, 0.035f, 0.035f);
  const Eigen::Vector2d centre = 0.25 * (q[0] + q[1] + q[2] + q[3]);
  const int ti = b.NearestTag(centre);
  if (ti < 0) return false;
  const BoardPrim::FastTag& f = b.fast[ti];
  double uv[4][2];
  double umin = 1e300, umax = -1e300, vmin = 1e300, vmax = -1e300;
  for (int k = 0; k < 4; ++k) {
    const double dx = q[k].x() - f.cx, dy = q[k].y() - f.cy;
    const double lx = f.c * dx + f.s * dy, ly = -f.s * dx + f.c * dy;
    uv[k][0] = lx * f.inv_cell + f.half;
    uv[k][1] = f.half - ly * f.inv_cell;
    umin = std::min(umin, uv[k][0]), umax = std::max(umax, uv[k][0]);
    vmin = std::min(vmin, uv[k][1]), vmax = std::max(vmax, uv[k][1]);
  }
  const double lim = 0.9 * b.free_cells;
  if (umin < -lim || vmin < -lim || umax > f.width + lim || vmax > f.width + lim) return false;
  if (f.label >= 0 && umax >= f.lu0 && umin <= f.lu1 && vmax >= f.lv0 && vmin <= f.lv1) return false;
  double total = 0;
  for (int k = 0; k < 4; ++k) total += uv[k][0] * uv[(k + 1) % 4][1] - uv[(k + 1) % 4][0] * uv[k][1];
  total = std::abs(total) / 2;
  if (!(total > 0)) return false;
  double ink = 0;
  const int i0 = std::max(0, static_cast<int>(std::floor(umin))), i1 = std::min(f.width - 1, static_cast<int>(std::floor(umax)));
  const int j0 = std::max(0, static_cast<int>(std::floor(vmin))), j1 = std::min(f.width - 1, static_cast<int>(std::floor(vmax)));
  const calib::TagBitmap& bm = b.bitmaps[ti];
  for (int j = j0; j <= j1; ++j)
    for (int i = i0; i <= i1; ++i)
      if (bm.at(i, j) == 0) ink += ClipArea(uv, 4, i, j);
  const float w = static_cast<float>(std::clamp(ink / total, 0.0, 1.0));
  mean = paper + (black - paper) * w;
  return true;
}

Eigen::Vector3d SceneImpl::ObjectNormal(const SurfaceHit& h) const {
  const auto& n = corner_normals[h.index];
  const Eigen::Vector3d v = (n[0] * (1 - h.u - h.v) + n[1] * h.u + n[2] * h.v).cast<double>();
  const double n2 = v.squaredNorm();
  return n2 > 0 ? Eigen::Vector3d(v * (1 / std::sqrt(n2))) : v;  // one division (this is hot)
}

Rgb SceneImpl::ObjectAlbedo(const SurfaceHit& h, const Eigen::Vector3d& p) const {
  const Eigen::Vector3i& f = mesh.faces[h.index];
  const float w0 = 1 - h.u - h.v, w1 = h.u, w2 = h.v;
  switch (material) {
    case Material::kVertex: {
      const Eigen::Vector3f c = vertex_albedo[f[0]] * w0 + vertex_albedo[f[1]] * w1 + vertex_albedo[f[2]] * w2;
      return {c.x(), c.y(), c.z()};
    }
    case Material::kTexture: {
      const Eigen::Vector3i& t = mesh.face_uvs[h.index];
      const Eigen::Vector2d uv = mesh.uvs[t[0]] * w0 + mesh.uvs[t[1]] * w1 + mesh.uvs[t[2]] * w2;
      // bilinear, wrapping; v = 0 is the bottom row
      const double x = (uv.x() - std::floor(uv.x())) * texture.cols - 0.5;
      const double y = (1.0 - (uv.y() - std::floor(uv.y()))) * texture.rows - 0.5;
      const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
      const float ax = static_cast<float>(x - x0), ay = static_cast<float>(y - y0);
      auto px = [&](int xx, int yy) {
        xx = ((xx % texture.cols) + texture.cols) % texture.cols;
        yy = std::clamp(yy, 0, texture.rows - 1);
        const cv::Vec3f& c = texture.at<cv::Vec3f>(yy, xx);
        return Rgb(c[0], c[1], c[2]);
      };
      return (px(x0, y0) * (1 - ax) + px(x0 + 1, y0) * ax) * (1 - ay) +
             (px(x0, y0 + 1) * (1 - ax) + px(x0 + 1, y0 + 1) * ax) * ay;
    }
    case Material::kUniform:
      return rig.object.color.cast<float>().array();
    case Material::kSmooth:
      return SmoothAlbedo(p);
    case Material::kPatches:
      return PatchAlbedo(p);
    case Material::kCeramic:
      break;
  }
  return CeramicAlbedo(p);
}

void SceneImpl::Build(const RigConfig& r, planner::TriangleMesh object) {
  rig = r;
  mesh = std::move(object);
  mesh.Validate();
  {
    const planner::MeshTopology t = planner::AnalyzeTopology(mesh);
    mesh_closed = t.closed && t.manifold && t.oriented && planner::SignedVolume(mesh) > 0;
  }
  // material
  const std::string& m = rig.object.material;
  const bool has_tex = mesh.HasUvs() && !mesh.texture_path.empty();
  if (m == "texture" || (m == "auto" && has_tex)) {
    if (!has_tex) throw calib::InputError("rig: object.material is \"texture\" but the mesh has no texture coordinates or texture file");
    cv::Mat img = util::ReadImage(mesh.texture_path, cv::IMREAD_COLOR);
    if (img.empty()) throw calib::InputError("rig: cannot read the object's texture '" + mesh.texture_path + "'");
    cv::cvtColor(img, img, cv::COLOR_BGR2RGB);
    img.convertTo(texture, CV_32FC3, 1.0 / 255);
    for (int y = 0; y < texture.rows; ++y)
      for (int x = 0; x < texture.cols; ++x) {
        cv::Vec3f& c = texture.at<cv::Vec3f>(y, x);
        for (int k = 0; k < 3; ++k) c[k] = SrgbToLinear(c[k]);
      }
    material = Material::kTexture;
  } else if (m == "vertex" || (m == "auto" && mesh.HasColors())) {
    if (!mesh.HasColors()) throw calib::InputError("rig: object.material is \"vertex\" but the mesh has no vertex colours");
    material = Material::kVertex;  // PLY/OBJ colours are taken as sRGB and linearised
    vertex_albedo = mesh.colors;
    for (auto& c : vertex_albedo)
      for (int k = 0; k < 3; ++k) c[k] = SrgbToLinear(std::clamp(c[k], 0.0f, 1.0f));
  } else if (m == "uniform") {
    material = Material::kUniform;
  } else if (m == "smooth") {
    material = Material::kSmooth;
  } else if (m == "patches") {
    material = Material::kPatches;
  } else {
    material = Material::kCeramic;
  }

  // BVH and crease-aware normals (smooth within 40 deg, sharp across creases such as the rim)
  std::vector<detail::V3f> pos(mesh.vertices.size());
  for (std::size_t i = 0; i < pos.size(); ++i)
    pos[i] = detail::V3f(static_cast<float>(mesh.vertices[i].x()), static_cast<float>(mesh.vertices[i].y()),
                         static_cast<float>(mesh.vertices[i].z()));
  std::vector<int> idx;
  idx.reserve(mesh.faces.size() * 3);
  for (const auto& f : mesh.faces) idx.insert(idx.end(), {f[0], f[1], f[2]});
  bvh.Build(pos, idx);
  const auto fn = planner::FaceNormals(mesh);
  std::vector<std::vector<int>> vf(mesh.vertices.size());
  for (int i = 0; i < static_cast<int>(mesh.faces.size()); ++i)
    for (int k = 0; k < 3; ++k) vf[mesh.faces[i][k]].push_back(i);
  const double cos_crease = std::cos(40.0 * std::numbers::pi / 180);
  corner_normals.resize(mesh.faces.size());
  auto corner_angle = [&](int f, int v) {
    const auto& F = mesh.faces[f];
    const int k = F[0] == v ? 0 : F[1] == v ? 1 : 2;
    const Eigen::Vector3d a = mesh.vertices[F[(k + 1) % 3]] - mesh.vertices[F[k]];
    const Eigen::Vector3d b = mesh.vertices[F[(k + 2) % 3]] - mesh.vertices[F[k]];
    const double la = a.norm(), lb = b.norm();
    return la > 0 && lb > 0 ? std::acos(std::clamp(a.dot(b) / (la * lb), -1.0, 1.0)) : 0.0;
  };
  for (int i = 0; i < static_cast<int>(mesh.faces.size()); ++i)
    for (int k = 0; k < 3; ++k) {
      const int v = mesh.faces[i][k];
      Eigen::Vector3d n = Eigen::Vector3d::Zero();
      for (int g : vf[v])
        if (fn[g].dot(fn[i]) >= cos_crease) n += corner_angle(g, v) * fn[g];
      if (n.norm() < 1e-12) n = fn[i];
      corner_normals[i][k] = n.normalized().cast<float>();
    }

  // boards
  const calib::TagFamilyInfo& fam = rig.boards.Family();
  boards.clear();
  for (std::size_t b = 0; b < rig.boards.boards.size(); ++b) {
    BoardPrim bp;
    bp.board = rig.boards.boards[b];
    bp.index = static_cast<int>(b);
    bp.R_tb = bp.board.table_from_board.linear();
    bp.t_tb = bp.board.table_from_board.translation();
    bp.normal = bp.R_tb.col(2);
    bp.ex = bp.R_tb.col(0);
    bp.ey = bp.R_tb.col(1);
    bp.plane_d = bp.normal.dot(bp.t_tb);
    bp.tags = bp.board.Tags(fam);
    for (const auto& t : bp.tags)
      bp.fast.push_back({t.centre_m.x(), t.centre_m.y(), std::cos(t.rotation_rad), std::sin(t.rotation_rad), 1.0 / t.cell_m,
                         t.total_width / 2.0, t.total_width, -1, 0, 0, 0, 0});
    for (const auto& t : bp.tags) bp.bitmaps.push_back(calib::MakeTagBitmap(rig.boards.family, t.id));
    bp.ring = bp.board.kind == calib::BoardKind::kRing;
    if (bp.ring) bp.ring_radii = bp.board.RingSheetRadii();
    else bp.sheet = bp.board.GridSheet();
    if (bp.ring) {
      bp.sphere_c = bp.t_tb;
      bp.sphere_r2 = bp.ring_radii.y() * bp.ring_radii.y() * 1.0001;
    } else {
      const Eigen::Vector2d c = bp.sheet.center();
      bp.sphere_c = bp.t_tb + bp.R_tb * Eigen::Vector3d(c.x(), c.y(), 0);
      bp.sphere_r2 = 0.25 * bp.sheet.sizes().squaredNorm() * 1.0001;
    }
    bp.pitch = bp.board.tag_size_m + bp.board.spacing_m;
    bp.inv_pitch = 1 / bp.pitch;
    {
      // white beyond a tag image before a neighbour's print: the gap between tag squares minus both
      // tags' rings outside their squares, plus the neighbour's own white ring (classic families)
      const double cell = bp.board.tag_size_m / fam.width_at_border;
      double gap = bp.board.spacing_m;
      if (bp.ring && bp.tags.size() > 1) {
        gap = 1e9;
        for (int k = 0; k < 4; ++k)
          for (int l = 0; l < 4; ++l)
            gap = std::min(gap, (bp.tags[0].corners[k] - bp.tags[1].corners[l]).norm());
      } else if (bp.ring) {
        gap = 1e9;
      }
      const double ring_cells = fam.total_width - fam.width_at_border;  // both sides' rings
      bp.free_cells = std::max(0.0, gap / cell - ring_cells + (fam.reversed_border ? 0.0 : 1.0));
      bp.free_cells = std::min(bp.free_cells, bp.board.margin_m / cell);
    }
    bp.grid_w = bp.board.cols * bp.board.tag_size_m + (bp.board.cols - 1) * bp.board.spacing_m;
    bp.grid_h = bp.board.rows * bp.board.tag_size_m + (bp.board.rows - 1) * bp.board.spacing_m;
    // the printed id labels, rasterised as the PNG drawing does (Hershey simplex)
    const auto labels = bp.board.Labels(fam);
    for (const calib::BoardLabel& l : labels) {
      // the label's tag: the one whose id it prints, nearest to it
      const int ti = bp.NearestTag(l.centre_m);
      if (ti < 0 || std::to_string(bp.tags[ti].id) != l.text) continue;
      bp.fast[ti].label = static_cast<int>(bp.labels.size());
      LabelTexture L;
      auto& ft = bp.fast[ti];
      L.centre = l.centre_m;
      L.rotation_rad = l.rotation_rad;
      L.px_per_m = 12000;  // 12 px per mm
      const double cap_px = l.height_m * L.px_per_m;
      const double scale = cap_px / 22.0;
      const int thick = std::max(1, static_cast<int>(std::lround(cap_px / 8)));
      int base = 0;
      const cv::Size sz = cv::getTextSize(l.text, cv::FONT_HERSHEY_SIMPLEX, scale, thick, &base);
      const int pad = thick + 2;
      L.cover = cv::Mat(sz.height + 2 * pad, sz.width + 2 * pad, CV_8UC1, cv::Scalar(0));
      cv::putText(L.cover, l.text, cv::Point(pad, pad + sz.height), cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(255),
                  thick, cv::LINE_AA);
      L.half_w = L.cover.cols / 2.0 / L.px_per_m;
      L.half_h = L.cover.rows / 2.0 / L.px_per_m;
      {  // the label's box in the tag's image cells (labels share their tag's rotation)
        const double dx = l.centre_m.x() - ft.cx, dy = l.centre_m.y() - ft.cy;
        const double lx = ft.c * dx + ft.s * dy, ly = -ft.s * dx + ft.c * dy;
        const double uc = lx * ft.inv_cell + ft.half, vc = ft.half - ly * ft.inv_cell;
        ft.lu0 = uc - L.half_w * ft.inv_cell;
        ft.lu1 = uc + L.half_w * ft.inv_cell;
        ft.lv0 = vc - L.half_h * ft.inv_cell;
        ft.lv1 = vc + L.half_h * ft.inv_cell;
      }
      bp.labels.push_back(std::move(L));
    }
    boards.push_back(std::move(bp));
  }

  spec_cutoff = std::pow(1e-4, 1.0 / rig.object.shininess);
  // the room
  floor_z = -rig.plate.thickness_m - rig.plate.base_height_m;
  const double a = rig.placement.azimuth_deg * std::numbers::pi / 180;
  backdrop_n = Eigen::Vector3d(std::cos(a), std::sin(a), 0);  // towards the camera
  backdrop_d = rig.background.backdrop_distance_m;            // n . x + d = 0 at distance d behind the axis
}

Scene::Scene(const RigConfig& rig) : impl_(std::make_unique<SceneImpl>()) {
  rig.Check();
  planner::TriangleMesh m;
  if (rig.object.mesh == "teapot") {
    m = MakeTeapot(rig.object.teapot);
  } else {
    planner::MeshLoadOptions lo;
    lo.scale = rig.object.scale;
    m = planner::LoadMesh(rig.object.mesh, lo);
    const auto topo = planner::AnalyzeTopology(m);
    if (!topo.closed)
      spdlog::warn("object mesh {} is not closed ({} boundary edges): its silhouettes are still exact, but it is no solid",
                   rig.object.mesh, topo.boundary_edges);
  }
  planner::Transform(m, Eigen::Affine3d(rig.object.table_from_object.matrix()));
  impl_->Build(rig, std::move(m));
}

Scene::Scene(const RigConfig& rig, planner::TriangleMesh object_in_table) : impl_(std::make_unique<SceneImpl>()) {
  rig.Check();
  impl_->Build(rig, std::move(object_in_table));
}

Scene::~Scene() = default;
const RigConfig& Scene::rig() const { return impl_->rig; }
const planner::TriangleMesh& Scene::object() const { return impl_->mesh; }

}  // namespace ngarig::sim
