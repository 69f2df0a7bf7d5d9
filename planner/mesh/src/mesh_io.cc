#include "ngarig/planner/mesh_io.h"
#include "ngarig/util/atomic_write.h"
#include "ngarig/util/read_file.h"

#include <algorithm>
#include <array>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <limits>
#include <map>
#include <numeric>
#include <optional>
#include <sstream>

namespace ngarig::planner {
namespace {

namespace fs = std::filesystem;

template <typename T>
T ByteSwap(T v) {
  std::array<unsigned char, sizeof(T)> b;
  std::memcpy(b.data(), &v, sizeof(T));
  std::reverse(b.begin(), b.end());
  std::memcpy(&v, b.data(), sizeof(T));
  return v;
}

[[noreturn]] void Fail(const std::string& name, std::size_t line, const std::string& what) {
  throw MeshFormatError(name + (line ? ":" + std::to_string(line) : std::string()) + ": " + what);
}

std::string ReadFile(const fs::path& path) {
  util::FileText f = util::ReadWholeFile(path);
  if (!f.ok()) throw MeshFormatError(path.string() + ": the mesh file " + f.error);
  return std::move(f.text);
}

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

std::vector<std::string_view> Split(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    std::size_t j = i;
    while (j < line.size() && !std::isspace(static_cast<unsigned char>(line[j]))) ++j;
    if (j > i) out.push_back(line.substr(i, j - i));
    i = j;
  }
  return out;
}

// Splits text into lines (LF or CRLF), keeping 1-based line numbers.
std::vector<std::string_view> Lines(const std::string& text) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i <= text.size()) {
    std::size_t j = text.find('\n', i);
    if (j == std::string::npos) j = text.size();
    std::string_view l(text.data() + i, j - i);
    if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
    out.push_back(l);
    if (j == text.size()) break;
    i = j + 1;
  }
  return out;
}

std::optional<double> ToDouble(std::string_view s) {
  double v = 0;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}
std::optional<long long> ToInt(std::string_view s) {
  long long v = 0;
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size()) return std::nullopt;
  return v;
}

double NeedDouble(std::string_view s, const std::string& name, std::size_t line, const char* what) {
  auto v = ToDouble(s);
  if (!v) Fail(name, line, std::string("expected a number for ") + what + ", got '" + std::string(s) + "'");
  return *v;
}
long long NeedInt(std::string_view s, const std::string& name, std::size_t line, const char* what) {
  auto v = ToInt(s);
  if (!v) Fail(name, line, std::string("expected an integer for ") + what + ", got '" + std::string(s) + "'");
  return *v;
}

void AddPolygon(TriangleMesh& m, const std::vector<int>& poly, const std::vector<int>* uv_poly) {
  if (poly.size() == 3) {
    m.faces.emplace_back(poly[0], poly[1], poly[2]);
    if (uv_poly) m.face_uvs.emplace_back((*uv_poly)[0], (*uv_poly)[1], (*uv_poly)[2]);
    return;
  }
  // Triangulate on positions, then map corners back to the polygon's own uv indices.
  const auto tris = TriangulatePolygon(m.vertices, poly);
  for (const auto& t : tris) {
    m.faces.push_back(t);
    if (uv_poly) {
      Eigen::Vector3i uvt;
      for (int k = 0; k < 3; ++k) {
        // t[k] is a vertex index; find its first position in the polygon (repeats are degenerate).
        const auto it = std::find(poly.begin(), poly.end(), t[k]);
        uvt[k] = (*uv_poly)[static_cast<std::size_t>(it - poly.begin())];
      }
      m.face_uvs.push_back(uvt);
    }
  }
}

// ---------------------------------------------------------------- OBJ

std::string MtlTexture(const fs::path& mtl_path, const std::string& material) {
  std::ifstream in(mtl_path);
  if (!in) return {};
  std::string line, current, first_texture;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    auto tok = Split(line);
    if (tok.empty()) continue;
    if (tok[0] == "newmtl" && tok.size() >= 2) current = std::string(tok[1]);
    if (tok[0] == "map_Kd" && tok.size() >= 2) {
      const std::string file(tok.back());  // options (-s ...) precede the file name
      const std::string full = (mtl_path.parent_path() / file).string();
      if (material.empty() || current == material) return full;
      if (first_texture.empty()) first_texture = full;
    }
  }
  return first_texture;
}

TriangleMesh ParseObjImpl(const std::string& text, const std::string& name, const fs::path& dir) {
  TriangleMesh m;
  std::vector<Eigen::Vector3f> colors;
  bool any_color = false, any_uv_face = false, any_plain_face = false;
  std::string mtllib, material;
  const auto lines = Lines(text);
  std::vector<int> poly, uv_poly;
  std::vector<std::pair<std::size_t, std::size_t>> face_lines;  // for error messages
  for (std::size_t li = 0; li < lines.size(); ++li) {
    const std::size_t ln = li + 1;
    std::string_view line = lines[li];
    if (auto hash = line.find('#'); hash != std::string_view::npos) line = line.substr(0, hash);
    const auto tok = Split(line);
    if (tok.empty()) continue;
    const std::string_view kw = tok[0];
    if (kw == "v") {
      if (tok.size() != 4 && tok.size() != 5 && tok.size() != 7)
        Fail(name, ln, "a vertex needs 'v x y z', 'v x y z w' or 'v x y z r g b', got " +
                           std::to_string(tok.size() - 1) + " values");
      Eigen::Vector3d p(NeedDouble(tok[1], name, ln, "x"), NeedDouble(tok[2], name, ln, "y"),
                        NeedDouble(tok[3], name, ln, "z"));
      if (tok.size() == 5) p /= NeedDouble(tok[4], name, ln, "w");
      m.vertices.push_back(p);
      if (tok.size() == 7) {
        any_color = true;
        colors.emplace_back(static_cast<float>(NeedDouble(tok[4], name, ln, "r")),
                            static_cast<float>(NeedDouble(tok[5], name, ln, "g")),
                            static_cast<float>(NeedDouble(tok[6], name, ln, "b")));
      } else {
        colors.emplace_back(1.f, 1.f, 1.f);
      }
    } else if (kw == "vt") {
      if (tok.size() < 3) Fail(name, ln, "a texture coordinate needs 'vt u v'");
      m.uvs.emplace_back(NeedDouble(tok[1], name, ln, "u"), NeedDouble(tok[2], name, ln, "v"));
    } else if (kw == "f") {
      if (tok.size() < 4) Fail(name, ln, "a face needs at least 3 vertices, got " + std::to_string(tok.size() - 1));
      poly.clear();
      uv_poly.clear();
      for (std::size_t k = 1; k < tok.size(); ++k) {
        const std::string_view t = tok[k];
        const std::size_t s1 = t.find('/');
        const std::string_view vs = t.substr(0, s1);
        long long vi = NeedInt(vs, name, ln, "a face's vertex index");
        const long long nv = static_cast<long long>(m.vertices.size());
        if (vi < 0) vi = nv + vi + 1;
        if (vi < 1 || vi > nv)
          Fail(name, ln, "face vertex index " + std::string(vs) + " is out of range (" + std::to_string(nv) +
                             " vertices defined so far; OBJ indices start at 1)");
        poly.push_back(static_cast<int>(vi - 1));
        if (s1 != std::string_view::npos) {
          const std::size_t s2 = t.find('/', s1 + 1);
          const std::string_view ts = t.substr(s1 + 1, s2 == std::string_view::npos ? t.npos : s2 - s1 - 1);
          if (!ts.empty()) {
            long long ti = NeedInt(ts, name, ln, "a face's texture index");
            const long long nt = static_cast<long long>(m.uvs.size());
            if (ti < 0) ti = nt + ti + 1;
            if (ti < 1 || ti > nt)
              Fail(name, ln, "face texture index " + std::string(ts) + " is out of range (" + std::to_string(nt) +
                                 " vt defined so far)");
            uv_poly.push_back(static_cast<int>(ti - 1));
          }
        }
      }
      if (!uv_poly.empty() && uv_poly.size() != poly.size())
        Fail(name, ln, "some corners of this face have a texture index and some do not");
      if (poly.size() > static_cast<std::size_t>(kMaxPolygonVertices))
        Fail(name, ln, "a face with " + std::to_string(poly.size()) + " vertices; at most " +
                           std::to_string(kMaxPolygonVertices) + " are read (triangulate the mesh first)");
      const std::size_t before = m.faces.size();
      if (uv_poly.empty()) {
        any_plain_face = true;
        AddPolygon(m, poly, nullptr);
        m.face_uvs.resize(m.faces.size(), Eigen::Vector3i(-1, -1, -1));
      } else {
        any_uv_face = true;
        m.face_uvs.resize(before);
        AddPolygon(m, poly, &uv_poly);
      }
    } else if (kw == "mtllib" && tok.size() >= 2) {
      if (mtllib.empty()) mtllib = std::string(tok[1]);
    } else if (kw == "usemtl" && tok.size() >= 2) {
      if (material.empty()) material = std::string(tok[1]);
    } else if (kw == "vn" || kw == "vp" || kw == "o" || kw == "g" || kw == "s" || kw == "l" || kw == "p") {
      // normals are recomputed; groups, smoothing groups, lines and points are ignored
    } else {
      Fail(name, ln, "unknown OBJ statement '" + std::string(kw) + "' (expected v, vt, vn, f, o, g, s, usemtl, mtllib)");
    }
  }
  if (any_color) m.colors = std::move(colors);
  if (any_uv_face) {
    if (any_plain_face) {  // faces without vt get a shared dummy coordinate
      const int dummy = static_cast<int>(m.uvs.size());
      m.uvs.emplace_back(0, 0);
      for (auto& f : m.face_uvs)
        if (f[0] < 0) f = Eigen::Vector3i(dummy, dummy, dummy);
    }
  } else {
    m.face_uvs.clear();
    m.uvs.clear();
  }
  if (!mtllib.empty() && !dir.empty()) m.texture_path = MtlTexture(dir / mtllib, material);
  if (m.faces.empty()) Fail(name, 0, "no faces found (is this an OBJ mesh?)");
  m.Validate();
  return m;
}

// ---------------------------------------------------------------- OFF

TriangleMesh ParseOffImpl(const std::string& text, const std::string& name) {
  TriangleMesh m;
  const auto lines = Lines(text);
  // Token stream with line numbers, comments removed.
  std::vector<std::pair<std::string_view, std::size_t>> toks;
  std::vector<std::size_t> line_start;  // index into toks of each line's first token
  for (std::size_t li = 0; li < lines.size(); ++li) {
    std::string_view l = lines[li];
    if (auto h = l.find('#'); h != std::string_view::npos) l = l.substr(0, h);
    for (auto t : Split(l)) toks.emplace_back(t, li + 1);
  }
  std::size_t p = 0;
  auto next = [&](const char* what) -> std::pair<std::string_view, std::size_t> {
    if (p >= toks.size()) Fail(name, lines.size(), std::string("file ends before ") + what);
    return toks[p++];
  };
  auto [head, hl] = next("the OFF header");
  const std::string h(head);
  if (h != "OFF" && h != "COFF" && h != "NOFF" && h != "CNOFF")
    Fail(name, hl, "expected 'OFF' or 'COFF' on the first line, got '" + h + "'");
  const bool has_color = h.find('C') != std::string::npos;
  const bool has_normal = h.find('N') != std::string::npos;
  auto [t1, l1] = next("the vertex count");
  auto [t2, l2] = next("the face count");
  auto [t3, l3] = next("the edge count");
  const long long nv = NeedInt(t1, name, l1, "the vertex count");
  const long long nf = NeedInt(t2, name, l2, "the face count");
  NeedInt(t3, name, l3, "the edge count");
  if (nv < 0 || nf < 0) Fail(name, l1, "negative element count");
  // Counts come from the file: a vertex takes 3 tokens, a face 4, so more than the file holds is a
  // lie (10^9 went to reserve() and ended in bad_alloc, issue #22).
  const long long left = static_cast<long long>(toks.size() - p);
  if (nv > left / 3 || nf > left / 4 || 3 * nv + 4 * nf > left)
    Fail(name, l1, "the header promises " + std::to_string(nv) + " vertices and " + std::to_string(nf) +
                       " faces, more than the file's " + std::to_string(left) + " values can hold (truncated?)");
  m.vertices.reserve(static_cast<std::size_t>(nv));
  for (long long i = 0; i < nv; ++i) {
    const std::size_t ln = p < toks.size() ? toks[p].second : lines.size();
    // Values of this vertex are the tokens on its line.
    std::vector<std::string_view> vals;
    while (p < toks.size() && toks[p].second == ln) vals.push_back(toks[p++].first);
    if (vals.size() < 3) Fail(name, ln, "vertex " + std::to_string(i) + " needs x y z, got " + std::to_string(vals.size()) + " values");
    m.vertices.emplace_back(NeedDouble(vals[0], name, ln, "x"), NeedDouble(vals[1], name, ln, "y"),
                            NeedDouble(vals[2], name, ln, "z"));
    const std::size_t c0 = has_normal ? 6 : 3;
    if (has_color) {
      if (vals.size() < c0 + 3) Fail(name, ln, "COFF vertex " + std::to_string(i) + " needs r g b after x y z");
      Eigen::Vector3f c(static_cast<float>(NeedDouble(vals[c0], name, ln, "r")),
                        static_cast<float>(NeedDouble(vals[c0 + 1], name, ln, "g")),
                        static_cast<float>(NeedDouble(vals[c0 + 2], name, ln, "b")));
      if (c.maxCoeff() > 1.0f) c /= 255.0f;  // integer colours
      m.colors.push_back(c);
    }
  }
  std::vector<int> poly;
  for (long long i = 0; i < nf; ++i) {
    auto [tn, ln] = next("all faces are read");
    const long long n = NeedInt(tn, name, ln, "a face's vertex count");
    if (n < 3) Fail(name, ln, "face " + std::to_string(i) + " has " + std::to_string(n) + " vertices (needs 3 or more)");
    if (n > kMaxPolygonVertices)
      Fail(name, ln, "face " + std::to_string(i) + " has " + std::to_string(n) + " vertices; at most " +
                         std::to_string(kMaxPolygonVertices) + " are read (triangulate the mesh first)");
    poly.clear();
    for (long long k = 0; k < n; ++k) {
      auto [ti, tl] = next("a face's vertex indices");
      const long long vi = NeedInt(ti, name, tl, "a face's vertex index");
      if (vi < 0 || vi >= nv)
        Fail(name, tl, "face vertex index " + std::to_string(vi) + " out of range (0.." + std::to_string(nv - 1) + ")");
      poly.push_back(static_cast<int>(vi));
    }
    while (p < toks.size() && toks[p].second == ln) ++p;  // per-face colour: ignored
    AddPolygon(m, poly, nullptr);
  }
  m.Validate();
  return m;
}

// ---------------------------------------------------------------- PLY

enum class PlyType { kI8, kU8, kI16, kU16, kI32, kU32, kF32, kF64 };
std::optional<PlyType> PlyTypeFrom(std::string_view s) {
  static const std::map<std::string, PlyType, std::less<>> t = {
      {"char", PlyType::kI8},    {"int8", PlyType::kI8},     {"uchar", PlyType::kU8},   {"uint8", PlyType::kU8},
      {"short", PlyType::kI16},  {"int16", PlyType::kI16},   {"ushort", PlyType::kU16}, {"uint16", PlyType::kU16},
      {"int", PlyType::kI32},    {"int32", PlyType::kI32},   {"uint", PlyType::kU32},   {"uint32", PlyType::kU32},
      {"float", PlyType::kF32},  {"float32", PlyType::kF32}, {"double", PlyType::kF64}, {"float64", PlyType::kF64}};
  auto it = t.find(s);
  if (it == t.end()) return std::nullopt;
  return it->second;
}
int PlySize(PlyType t) {
  switch (t) {
    case PlyType::kI8: case PlyType::kU8: return 1;
    case PlyType::kI16: case PlyType::kU16: return 2;
    case PlyType::kI32: case PlyType::kU32: case PlyType::kF32: return 4;
    case PlyType::kF64: return 8;
  }
  return 0;
}
bool PlyIsInt(PlyType t) { return t != PlyType::kF32 && t != PlyType::kF64; }

struct PlyProperty {
  std::string name;
  PlyType type{};
  bool is_list = false;
  PlyType count_type{};
};
struct PlyElement {
  std::string name;
  long long count = 0;
  std::vector<PlyProperty> props;
  std::size_t line = 0;
};

// Reads values of one element item, from ascii tokens or binary bytes.
class PlyReader {
 public:
  PlyReader(const std::string& bytes, std::size_t pos, int format, const std::string& name, std::size_t first_line)
      : b_(bytes), pos_(pos), format_(format), name_(name), line_(first_line - 1) {}

  void BeginItem() {
    if (format_ != 0) return;
    // ascii: one item per line
    tok_.clear();
    ti_ = 0;
    while (tok_.empty()) {
      if (pos_ >= b_.size()) Fail(name_, line_, "file ends before all elements are read (truncated?)");
      std::size_t e = b_.find('\n', pos_);
      if (e == std::string::npos) e = b_.size();
      std::string_view l(b_.data() + pos_, e - pos_);
      pos_ = std::min(e + 1, b_.size() + 1);
      ++line_;
      tok_ = Split(l);
    }
  }
  void EndItem(const std::string& elem) {
    if (format_ == 0 && ti_ != tok_.size())
      Fail(name_, line_, "element '" + elem + "' has " + std::to_string(tok_.size()) + " values on this line, expected " +
                             std::to_string(ti_));
  }
  double Read(PlyType t, const std::string& what) {
    if (format_ == 0) {
      if (ti_ >= tok_.size()) Fail(name_, line_, "too few values on this line (missing " + what + ")");
      auto v = ToDouble(tok_[ti_++]);
      if (!v) Fail(name_, line_, "expected a number for " + what + ", got '" + std::string(tok_[ti_ - 1]) + "'");
      return *v;
    }
    const int n = PlySize(t);
    if (pos_ + n > b_.size())
      throw MeshFormatError(name_ + ": byte offset " + std::to_string(pos_) + ": file ends inside " + what +
                            " (truncated binary PLY?)");
    std::array<unsigned char, 8> raw{};
    std::memcpy(raw.data(), b_.data() + pos_, n);
    pos_ += n;
    const bool swap = (format_ == 2) != (std::endian::native == std::endian::big);
    if (swap) std::reverse(raw.begin(), raw.begin() + n);
    switch (t) {
      case PlyType::kI8: { int8_t v; std::memcpy(&v, raw.data(), 1); return v; }
      case PlyType::kU8: return raw[0];
      case PlyType::kI16: { int16_t v; std::memcpy(&v, raw.data(), 2); return v; }
      case PlyType::kU16: { uint16_t v; std::memcpy(&v, raw.data(), 2); return v; }
      case PlyType::kI32: { int32_t v; std::memcpy(&v, raw.data(), 4); return v; }
      case PlyType::kU32: { uint32_t v; std::memcpy(&v, raw.data(), 4); return v; }
      case PlyType::kF32: { float v; std::memcpy(&v, raw.data(), 4); return v; }
      case PlyType::kF64: { double v; std::memcpy(&v, raw.data(), 8); return v; }
    }
    return 0;
  }
  std::size_t line() const { return line_; }
  std::size_t pos() const { return pos_; }
  bool ascii() const { return format_ == 0; }

 private:
  const std::string& b_;
  std::size_t pos_;
  int format_;  // 0 ascii, 1 binary little endian, 2 binary big endian
  const std::string& name_;
  std::size_t line_;
  std::vector<std::string_view> tok_;
  std::size_t ti_ = 0;
};

TriangleMesh ParsePlyImpl(const std::string& bytes, const std::string& name, const fs::path& dir) {
  // Header
  std::size_t pos = 0, line = 0;
  auto header_line = [&]() -> std::string_view {
    if (pos >= bytes.size()) Fail(name, line, "file ends inside the header (no end_header)");
    std::size_t e = bytes.find('\n', pos);
    if (e == std::string::npos) e = bytes.size();
    std::string_view l(bytes.data() + pos, e - pos);
    pos = e + 1;
    ++line;
    if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
    return l;
  };
  if (header_line() != "ply") Fail(name, 1, "not a PLY file (the first line must be 'ply')");
  int format = -1;
  std::vector<PlyElement> elems;
  std::string texture;
  for (;;) {
    const std::string_view l = header_line();
    const auto tok = Split(l);
    if (tok.empty()) continue;
    if (tok[0] == "end_header") break;
    if (tok[0] == "format") {
      if (tok.size() < 2) Fail(name, line, "format line needs a format name");
      if (tok[1] == "ascii") format = 0;
      else if (tok[1] == "binary_little_endian") format = 1;
      else if (tok[1] == "binary_big_endian") format = 2;
      else Fail(name, line, "unknown PLY format '" + std::string(tok[1]) + "'");
    } else if (tok[0] == "comment" || tok[0] == "obj_info") {
      if (tok.size() >= 3 && tok[0] == "comment" && (tok[1] == "TextureFile" || tok[1] == "texture"))
        texture = std::string(tok[2]);
    } else if (tok[0] == "element") {
      if (tok.size() != 3) Fail(name, line, "element line must be 'element NAME COUNT'");
      PlyElement e;
      e.name = std::string(tok[1]);
      e.count = NeedInt(tok[2], name, line, "the element count");
      e.line = line;
      if (e.count < 0) Fail(name, line, "negative element count");
      elems.push_back(e);
    } else if (tok[0] == "property") {
      if (elems.empty()) Fail(name, line, "property before any element");
      PlyProperty p;
      if (tok.size() == 5 && tok[1] == "list") {
        p.is_list = true;
        auto ct = PlyTypeFrom(tok[2]);
        auto it = PlyTypeFrom(tok[3]);
        if (!ct || !it || !PlyIsInt(*ct)) Fail(name, line, "bad list property types '" + std::string(l) + "'");
        p.count_type = *ct;
        p.type = *it;
        p.name = std::string(tok[4]);
      } else if (tok.size() == 3) {
        auto t = PlyTypeFrom(tok[1]);
        if (!t) Fail(name, line, "unknown property type '" + std::string(tok[1]) + "'");
        p.type = *t;
        p.name = std::string(tok[2]);
      } else {
        Fail(name, line, "property line must be 'property TYPE NAME' or 'property list CTYPE ITYPE NAME'");
      }
      elems.back().props.push_back(p);
    } else {
      Fail(name, line, "unknown header keyword '" + std::string(tok[0]) + "'");
    }
  }
  if (format < 0) Fail(name, line, "the header has no 'format' line");

  TriangleMesh m;
  std::vector<Eigen::Vector2d> vertex_uv;
  bool have_vertex = false, have_face = false;
  PlyReader r(bytes, pos, format, name, line + 1);
  for (const PlyElement& e : elems) {
    const bool is_vertex = e.name == "vertex", is_face = e.name == "face";
    int ix = -1, iy = -1, iz = -1, ir = -1, ig = -1, ib = -1, iu = -1, iv = -1, ifl = -1, itc = -1;
    for (int k = 0; k < static_cast<int>(e.props.size()); ++k) {
      const std::string& n = e.props[k].name;
      if (n == "x") ix = k;
      if (n == "y") iy = k;
      if (n == "z") iz = k;
      if (n == "red" || n == "r" || n == "diffuse_red") ir = k;
      if (n == "green" || n == "g" || n == "diffuse_green") ig = k;
      if (n == "blue" || n == "b" || n == "diffuse_blue") ib = k;
      if (n == "s" || n == "u" || n == "texture_u" || n == "texture_s") iu = k;
      if (n == "t" || n == "v" || n == "texture_v" || n == "texture_t") iv = k;
      if (n == "vertex_indices" || n == "vertex_index") ifl = k;
      if (n == "texcoord") itc = k;
    }
    if (is_vertex) {
      have_vertex = true;
      if (ix < 0 || iy < 0 || iz < 0) Fail(name, e.line, "element vertex lacks x, y or z");
      const bool color = ir >= 0 && ig >= 0 && ib >= 0;
      const bool uv = iu >= 0 && iv >= 0;
      // The count comes from the header: reserve no more than the rest of the file can hold (every
      // vertex takes at least one byte per property in binary, two in ASCII).
      {
        std::size_t min_item = 0;
        for (const auto& pp : e.props) min_item += format == 0 ? 2 : static_cast<std::size_t>(PlySize(pp.is_list ? pp.count_type : pp.type));
        const std::size_t left = bytes.size() > pos ? bytes.size() - pos : 0;
        if (static_cast<unsigned long long>(e.count) > left / std::max<std::size_t>(min_item, 1))
          Fail(name, e.line, "the header promises " + std::to_string(e.count) + " vertices, more than the file's " +
                                 std::to_string(left) + " bytes of data can hold (truncated?)");
        m.vertices.reserve(static_cast<std::size_t>(e.count));
      }
      for (long long i = 0; i < e.count; ++i) {
        r.BeginItem();
        std::vector<double> vals(e.props.size(), 0.0);
        for (int k = 0; k < static_cast<int>(e.props.size()); ++k) {
          const auto& p = e.props[k];
          if (p.is_list) {
            const auto n = static_cast<long long>(r.Read(p.count_type, "a list count"));
            for (long long j = 0; j < n; ++j) r.Read(p.type, "a list value");
          } else {
            const double v = r.Read(p.type, "vertex " + std::to_string(i) + " property " + p.name);
            vals[k] = v;
          }
        }
        r.EndItem(e.name);
        m.vertices.emplace_back(vals[ix], vals[iy], vals[iz]);
        if (!m.vertices.back().allFinite())
          Fail(name, r.ascii() ? r.line() : 0, "vertex " + std::to_string(i) + " has a non-finite coordinate");
        if (color) {
          Eigen::Vector3f c(static_cast<float>(vals[ir]), static_cast<float>(vals[ig]), static_cast<float>(vals[ib]));
          if (PlyIsInt(e.props[ir].type)) c /= 255.0f;
          m.colors.push_back(c);
        }
        if (uv) vertex_uv.emplace_back(vals[iu], vals[iv]);
      }
    } else if (is_face) {
      have_face = true;
      if (ifl < 0) Fail(name, e.line, "element face lacks a 'vertex_indices' list");
      std::vector<int> poly;
      std::vector<double> tc;
      for (long long i = 0; i < e.count; ++i) {
        r.BeginItem();
        poly.clear();
        tc.clear();
        for (int k = 0; k < static_cast<int>(e.props.size()); ++k) {
          const auto& p = e.props[k];
          if (!p.is_list) {
            r.Read(p.type, "face property " + p.name);
            continue;
          }
          const auto n = static_cast<long long>(r.Read(p.count_type, "face " + std::to_string(i) + "'s list count"));
          if (n < 0 || (k == ifl && n > kMaxPolygonVertices) || n > 1000000)
            Fail(name, r.ascii() ? r.line() : 0,
                 "face " + std::to_string(i) + "'s list holds " + std::to_string(n) + " values; a face may have at most " +
                     std::to_string(kMaxPolygonVertices) + " vertices (triangulate the mesh first)");
          for (long long j = 0; j < n; ++j) {
            const double v = r.Read(p.type, "face " + std::to_string(i) + "'s " + p.name);
            if (k == ifl) {
              // A float index type is legal PLY; a NaN or fractional one is not an index (a NaN was
              // cast to vertex -2^63, issue #22).
              if (!std::isfinite(v) || v != std::floor(v) || std::abs(v) > 9e15)
                Fail(name, r.ascii() ? r.line() : 0, "face " + std::to_string(i) + " has a vertex index that is not an integer");
              const long long vi = static_cast<long long>(v);
              if (vi < 0 || vi >= static_cast<long long>(m.vertices.size()))
                Fail(name, r.ascii() ? r.line() : 0,
                     "face " + std::to_string(i) + " uses vertex " + std::to_string(vi) + " of " +
                         std::to_string(m.vertices.size()) + (have_vertex ? "" : " (faces before vertices?)"));
              poly.push_back(static_cast<int>(vi));
            } else if (k == itc) {
              tc.push_back(v);
            }
          }
        }
        r.EndItem(e.name);
        if (poly.size() < 3)
          Fail(name, r.ascii() ? r.line() : 0, "face " + std::to_string(i) + " has fewer than 3 vertices");
        if (itc >= 0 && tc.size() == 2 * poly.size()) {
          std::vector<int> uvp;
          for (std::size_t j = 0; j < poly.size(); ++j) {
            uvp.push_back(static_cast<int>(m.uvs.size()));
            m.uvs.emplace_back(tc[2 * j], tc[2 * j + 1]);
          }
          m.face_uvs.resize(m.faces.size(), Eigen::Vector3i::Zero());
          AddPolygon(m, poly, &uvp);
        } else {
          AddPolygon(m, poly, nullptr);
        }
      }
    } else {  // other elements: skip
      for (long long i = 0; i < e.count; ++i) {
        r.BeginItem();
        for (const auto& p : e.props) {
          if (p.is_list) {
            const auto n = static_cast<long long>(r.Read(p.count_type, "a list count of " + e.name));
            for (long long j = 0; j < n; ++j) r.Read(p.type, "a list value of " + e.name);
          } else {
            r.Read(p.type, "property " + p.name + " of " + e.name);
          }
        }
        r.EndItem(e.name);
      }
    }
  }
  if (!have_vertex || !have_face) Fail(name, 0, "a PLY mesh needs 'element vertex' and 'element face'");
  if (!m.face_uvs.empty() && m.face_uvs.size() != m.faces.size()) {
    // some faces without texcoord: give them a dummy coordinate
    const int dummy = static_cast<int>(m.uvs.size());
    m.uvs.emplace_back(0, 0);
    m.face_uvs.resize(m.faces.size(), Eigen::Vector3i(dummy, dummy, dummy));
  }
  if (m.face_uvs.empty() && !vertex_uv.empty()) {
    m.uvs = vertex_uv;
    m.face_uvs = m.faces;
  }
  if (!texture.empty() && !dir.empty()) m.texture_path = (dir / texture).string();
  else if (!texture.empty()) m.texture_path = texture;
  m.Validate();
  return m;
}

// ---------------------------------------------------------------- STL

TriangleMesh ParseStlImpl(const std::string& bytes, const std::string& name, bool weld) {
  TriangleMesh m;
  bool binary = false;
  if (bytes.size() >= 84) {
    uint32_t n = 0;
    std::memcpy(&n, bytes.data() + 80, 4);
    if (std::endian::native == std::endian::big) n = ByteSwap(n);
    binary = 84 + 50ull * n == bytes.size();
  }
  if (!binary && bytes.rfind("solid", 0) != 0) {
    if (bytes.size() >= 84)
      throw MeshFormatError(name + ": neither ASCII STL (does not start with 'solid') nor binary STL (the size " +
                            std::to_string(bytes.size()) + " is not 84 + 50 x the triangle count in the header)");
    throw MeshFormatError(name + ": too short for an STL file");
  }
  if (binary) {
    uint32_t n = 0;
    std::memcpy(&n, bytes.data() + 80, 4);
    for (uint32_t i = 0; i < n; ++i) {
      const char* p = bytes.data() + 84 + 50ull * i + 12;
      for (int k = 0; k < 3; ++k) {
        float xyz[3];
        std::memcpy(xyz, p + 12 * k, 12);
        Eigen::Vector3d v(xyz[0], xyz[1], xyz[2]);
        if (!v.allFinite())
          throw MeshFormatError(name + ": byte offset " + std::to_string(84 + 50ull * i + 12 + 12 * k) +
                                ": triangle " + std::to_string(i) + " has a non-finite coordinate");
        m.vertices.push_back(v);
      }
      const int b = static_cast<int>(3 * i);
      m.faces.emplace_back(b, b + 1, b + 2);
    }
  } else {
    const auto lines = Lines(bytes);
    int in_loop = -1;
    std::size_t loop_line = 0;
    for (std::size_t li = 0; li < lines.size(); ++li) {
      const auto tok = Split(lines[li]);
      if (tok.empty()) continue;
      const std::size_t ln = li + 1;
      if (tok[0] == "vertex") {
        if (in_loop < 0) Fail(name, ln, "'vertex' outside 'outer loop'");
        if (tok.size() != 4) Fail(name, ln, "'vertex' needs x y z");
        m.vertices.emplace_back(NeedDouble(tok[1], name, ln, "x"), NeedDouble(tok[2], name, ln, "y"),
                                NeedDouble(tok[3], name, ln, "z"));
        ++in_loop;
      } else if (tok[0] == "outer") {
        in_loop = 0;
        loop_line = ln;
      } else if (tok[0] == "endloop") {
        if (in_loop != 3)
          Fail(name, loop_line, "a facet has " + std::to_string(std::max(in_loop, 0)) + " vertices (STL needs 3)");
        const int b = static_cast<int>(m.vertices.size()) - 3;
        m.faces.emplace_back(b, b + 1, b + 2);
        in_loop = -1;
      } else if (tok[0] == "solid" || tok[0] == "facet" || tok[0] == "endfacet" || tok[0] == "endsolid") {
      } else {
        Fail(name, ln, "unknown ASCII STL keyword '" + std::string(tok[0]) + "'");
      }
    }
    if (in_loop >= 0) Fail(name, loop_line, "file ends inside a facet");
  }
  if (m.faces.empty()) throw MeshFormatError(name + ": the STL file holds no triangles");
  if (weld) WeldVertices(m, 0.0);
  return m;
}

// ---------------------------------------------------------------- writers

void WritePly(const TriangleMesh& m, std::ostream& o, bool binary) {
  const bool col = m.HasColors(), uv = m.HasUvs();
  o << "ply\nformat " << (binary ? "binary_little_endian" : "ascii") << " 1.0\ncomment ngarig mesh, metres\n";
  if (uv && !m.texture_path.empty()) o << "comment TextureFile " << fs::path(m.texture_path).filename().string() << "\n";
  o << "element vertex " << m.vertices.size() << "\nproperty double x\nproperty double y\nproperty double z\n";
  if (col) o << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  o << "element face " << m.faces.size() << "\nproperty list uchar int vertex_indices\n";
  if (uv) o << "property list uchar float texcoord\n";
  o << "end_header\n";
  auto c8 = [](float c) { return static_cast<uint8_t>(std::lround(std::clamp(c, 0.f, 1.f) * 255.f)); };
  auto put = [&o](const auto& v) {
    auto x = v;
    if constexpr (std::endian::native == std::endian::big) x = ByteSwap(x);
    o.write(reinterpret_cast<const char*>(&x), sizeof x);
  };
  auto putd = [&](double d) { put(std::bit_cast<uint64_t>(d)); };
  auto putf = [&](float f) { put(std::bit_cast<uint32_t>(f)); };
  if (!binary) o << std::setprecision(17);
  for (std::size_t i = 0; i < m.vertices.size(); ++i) {
    const auto& v = m.vertices[i];
    if (binary) {
      putd(v.x());
      putd(v.y());
      putd(v.z());
      if (col) for (int k = 0; k < 3; ++k) put(c8(m.colors[i][k]));
    } else {
      o << v.x() << " " << v.y() << " " << v.z();
      if (col) o << " " << int(c8(m.colors[i][0])) << " " << int(c8(m.colors[i][1])) << " " << int(c8(m.colors[i][2]));
      o << "\n";
    }
  }
  for (std::size_t i = 0; i < m.faces.size(); ++i) {
    const auto& f = m.faces[i];
    if (binary) {
      put(uint8_t{3});
      for (int k = 0; k < 3; ++k) put(static_cast<int32_t>(f[k]));
      if (uv) {
        put(uint8_t{6});
        for (int k = 0; k < 3; ++k) {
          putf(static_cast<float>(m.uvs[m.face_uvs[i][k]].x()));
          putf(static_cast<float>(m.uvs[m.face_uvs[i][k]].y()));
        }
      }
    } else {
      o << "3 " << f[0] << " " << f[1] << " " << f[2];
      if (uv) {
        o << " 6";
        for (int k = 0; k < 3; ++k) o << " " << m.uvs[m.face_uvs[i][k]].x() << " " << m.uvs[m.face_uvs[i][k]].y();
      }
      o << "\n";
    }
  }
}

void WriteObj(const TriangleMesh& m, std::ostream& o) {
  const bool col = m.HasColors(), uv = m.HasUvs();
  o << "# ngarig mesh, metres\n" << std::setprecision(17);
  for (std::size_t i = 0; i < m.vertices.size(); ++i) {
    o << "v " << m.vertices[i].x() << " " << m.vertices[i].y() << " " << m.vertices[i].z();
    if (col) o << " " << m.colors[i][0] << " " << m.colors[i][1] << " " << m.colors[i][2];
    o << "\n";
  }
  if (uv)
    for (const auto& t : m.uvs) o << "vt " << t.x() << " " << t.y() << "\n";
  for (std::size_t i = 0; i < m.faces.size(); ++i) {
    o << "f";
    for (int k = 0; k < 3; ++k) {
      o << " " << m.faces[i][k] + 1;
      if (uv) o << "/" << m.face_uvs[i][k] + 1;
    }
    o << "\n";
  }
}

void WriteStl(const TriangleMesh& m, std::ostream& o, bool binary) {
  const auto n = FaceNormals(m);
  if (binary) {
    char header[80] = {};
    std::strncpy(header, "ngarig binary STL, metres", sizeof header - 1);
    o.write(header, 80);
    const auto count = static_cast<uint32_t>(m.faces.size());
    o.write(reinterpret_cast<const char*>(&count), 4);
    for (std::size_t i = 0; i < m.faces.size(); ++i) {
      float buf[12];
      for (int k = 0; k < 3; ++k) buf[k] = static_cast<float>(n[i][k]);
      for (int c = 0; c < 3; ++c)
        for (int k = 0; k < 3; ++k) buf[3 + 3 * c + k] = static_cast<float>(m.vertices[m.faces[i][c]][k]);
      o.write(reinterpret_cast<const char*>(buf), sizeof buf);
      const uint16_t attr = 0;
      o.write(reinterpret_cast<const char*>(&attr), 2);
    }
  } else {
    o << "solid ngarig\n" << std::setprecision(9);
    for (std::size_t i = 0; i < m.faces.size(); ++i) {
      o << " facet normal " << n[i].x() << " " << n[i].y() << " " << n[i].z() << "\n  outer loop\n";
      for (int c = 0; c < 3; ++c) {
        const auto& v = m.vertices[m.faces[i][c]];
        o << "   vertex " << v.x() << " " << v.y() << " " << v.z() << "\n";
      }
      o << "  endloop\n endfacet\n";
    }
    o << "endsolid ngarig\n";
  }
}

void WriteOff(const TriangleMesh& m, std::ostream& o) {
  const bool col = m.HasColors();
  o << (col ? "COFF\n" : "OFF\n") << m.vertices.size() << " " << m.faces.size() << " 0\n" << std::setprecision(17);
  for (std::size_t i = 0; i < m.vertices.size(); ++i) {
    o << m.vertices[i].x() << " " << m.vertices[i].y() << " " << m.vertices[i].z();
    if (col) o << " " << m.colors[i][0] << " " << m.colors[i][1] << " " << m.colors[i][2] << " 1";
    o << "\n";
  }
  for (const auto& f : m.faces) o << "3 " << f[0] << " " << f[1] << " " << f[2] << "\n";
}

}  // namespace

MeshFileFormat MeshFormatFromPath(const fs::path& path) {
  const std::string ext = Lower(path.extension().string());
  if (ext == ".ply") return MeshFileFormat::kPly;
  if (ext == ".obj") return MeshFileFormat::kObj;
  if (ext == ".stl") return MeshFileFormat::kStl;
  if (ext == ".off") return MeshFileFormat::kOff;
  throw MeshFormatError(path.string() + ": unknown mesh format '" + ext + "' (use .ply, .obj, .stl or .off)");
}

TriangleMesh LoadMesh(const fs::path& path, const MeshLoadOptions& options) {
  const MeshFileFormat f = options.format == MeshFileFormat::kAuto ? MeshFormatFromPath(path) : options.format;
  if (!(options.scale > 0) || !std::isfinite(options.scale))
    throw MeshFormatError("mesh load: scale must be a positive number");
  const std::string bytes = ReadFile(path);
  const std::string name = path.string();
  TriangleMesh m;
  switch (f) {
    case MeshFileFormat::kPly: m = ParsePlyImpl(bytes, name, path.parent_path()); break;
    case MeshFileFormat::kObj: m = ParseObjImpl(bytes, name, path.parent_path()); break;
    case MeshFileFormat::kStl: m = ParseStlImpl(bytes, name, options.weld_stl); break;
    case MeshFileFormat::kOff: m = ParseOffImpl(bytes, name); break;
    case MeshFileFormat::kAuto: break;
  }
  if (options.scale != 1.0)
    for (auto& v : m.vertices) v *= options.scale;
  return m;
}

void SaveMesh(const TriangleMesh& mesh, const fs::path& path, const MeshSaveOptions& options) {
  mesh.Validate();
  const MeshFileFormat f = options.format == MeshFileFormat::kAuto ? MeshFormatFromPath(path) : options.format;
  std::ostringstream o(std::ios::binary);
  switch (f) {
    case MeshFileFormat::kPly: WritePly(mesh, o, options.binary); break;
    case MeshFileFormat::kObj: WriteObj(mesh, o); break;
    case MeshFileFormat::kStl: WriteStl(mesh, o, options.binary); break;
    case MeshFileFormat::kOff: WriteOff(mesh, o); break;
    case MeshFileFormat::kAuto: break;
  }
  util::WriteFileAtomic(path, o.view());
}

TriangleMesh ParseObj(const std::string& text, const std::string& name) { return ParseObjImpl(text, name, {}); }
TriangleMesh ParseOff(const std::string& text, const std::string& name) { return ParseOffImpl(text, name); }
TriangleMesh ParsePly(const std::string& bytes, const std::string& name) { return ParsePlyImpl(bytes, name, {}); }
TriangleMesh ParseStl(const std::string& bytes, const std::string& name, bool weld) {
  return ParseStlImpl(bytes, name, weld);
}

std::vector<Eigen::Vector3i> TriangulatePolygon(const std::vector<Eigen::Vector3d>& V, const std::vector<int>& poly) {
  std::vector<Eigen::Vector3i> out;
  const int n = static_cast<int>(poly.size());
  if (n < 3) return out;
  if (n == 3) {
    out.emplace_back(poly[0], poly[1], poly[2]);
    return out;
  }
  // Newell normal, then a 2D frame in the polygon's plane.
  Eigen::Vector3d nrm = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d& a = V[poly[i]];
    const Eigen::Vector3d& b = V[poly[(i + 1) % n]];
    nrm += Eigen::Vector3d((a.y() - b.y()) * (a.z() + b.z()), (a.z() - b.z()) * (a.x() + b.x()),
                           (a.x() - b.x()) * (a.y() + b.y()));
  }
  if (nrm.norm() == 0) {  // degenerate polygon: fan
    for (int i = 1; i + 1 < n; ++i) out.emplace_back(poly[0], poly[i], poly[i + 1]);
    return out;
  }
  nrm.normalize();
  const Eigen::Vector3d ax = (std::abs(nrm.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY()).cross(nrm).normalized();
  const Eigen::Vector3d ay = nrm.cross(ax);
  std::vector<Eigen::Vector2d> p(n);
  for (int i = 0; i < n; ++i) p[i] = {V[poly[i]].dot(ax), V[poly[i]].dot(ay)};  // counter-clockwise
  auto cross = [](const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return (a - o).x() * (b - o).y() - (a - o).y() * (b - o).x();
  };
  std::vector<int> idx(n);
  std::iota(idx.begin(), idx.end(), 0);
  int guard = 0;
  while (idx.size() > 3 && guard < 10 * n * n) {
    ++guard;
    bool clipped = false;
    const int m = static_cast<int>(idx.size());
    for (int i = 0; i < m; ++i) {
      const int ia = idx[(i + m - 1) % m], ib = idx[i], ic = idx[(i + 1) % m];
      if (cross(p[ia], p[ib], p[ic]) <= 0) continue;  // reflex or flat
      bool inside = false;
      for (int j = 0; j < m && !inside; ++j) {
        const int q = idx[j];
        if (q == ia || q == ib || q == ic) continue;
        inside = cross(p[ia], p[ib], p[q]) >= 0 && cross(p[ib], p[ic], p[q]) >= 0 && cross(p[ic], p[ia], p[q]) >= 0;
      }
      if (inside) continue;
      out.emplace_back(poly[ia], poly[ib], poly[ic]);
      idx.erase(idx.begin() + i);
      clipped = true;
      break;
    }
    if (!clipped) break;  // not simple: fall back to a fan over what is left
  }
  for (std::size_t i = 1; i + 1 < idx.size(); ++i) out.emplace_back(poly[idx[0]], poly[idx[i]], poly[idx[i + 1]]);
  return out;
}

}  // namespace ngarig::planner
