// Board model: families, tag bitmaps (apriltag 3.3 tables, PRIVATE), tag geometry, Check().
#include "ngarig/calib/board.h"
#include "ngarig/util/units.h"

#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h10.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagCircle21h7.h>
#include <apriltag/tagCircle49h12.h>
#include <apriltag/tagCustom48h12.h>
#include <apriltag/tagStandard41h12.h>
#include <apriltag/tagStandard52h13.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <memory>
#include <mutex>
#include <numbers>
#include <set>
#include <sstream>

namespace ngarig::calib {
namespace {

constexpr double kDeg = util::kRadPerDeg;  // ngarig/util/units.h

struct FamilyTable {
  TagFamily family;
  const char* name;
  apriltag_family_t* (*create)();
  void (*destroy)(apriltag_family_t*);
};
const FamilyTable kFamilies[] = {
    {TagFamily::kTag36h11, "tag36h11", tag36h11_create, tag36h11_destroy},
    {TagFamily::kTag36h10, "tag36h10", tag36h10_create, tag36h10_destroy},
    {TagFamily::kTag25h9, "tag25h9", tag25h9_create, tag25h9_destroy},
    {TagFamily::kTag16h5, "tag16h5", tag16h5_create, tag16h5_destroy},
    {TagFamily::kTagStandard41h12, "tagStandard41h12", tagStandard41h12_create, tagStandard41h12_destroy},
    {TagFamily::kTagStandard52h13, "tagStandard52h13", tagStandard52h13_create, tagStandard52h13_destroy},
    {TagFamily::kTagCircle21h7, "tagCircle21h7", tagCircle21h7_create, tagCircle21h7_destroy},
    {TagFamily::kTagCircle49h12, "tagCircle49h12", tagCircle49h12_create, tagCircle49h12_destroy},
    {TagFamily::kTagCustom48h12, "tagCustom48h12", tagCustom48h12_create, tagCustom48h12_destroy},
};

const FamilyTable& Table(TagFamily f) {
  for (const auto& t : kFamilies)
    if (t.family == f) return t;
  throw InputError("unknown tag family enum value");
}

// apriltag family objects, created once per family and kept for the process.
apriltag_family_t* AprilFamily(TagFamily f) {
  static std::mutex mu;
  static std::map<TagFamily, std::unique_ptr<apriltag_family_t, void (*)(apriltag_family_t*)>> cache;
  std::lock_guard<std::mutex> lock(mu);
  auto it = cache.find(f);
  if (it == cache.end()) {
    const auto& t = Table(f);
    it = cache.emplace(f, std::unique_ptr<apriltag_family_t, void (*)(apriltag_family_t*)>(t.create(), t.destroy)).first;
  }
  return it->second.get();
}

Eigen::Matrix2d Rot2(double a) {
  Eigen::Matrix2d R;
  R << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
  return R;
}

std::string Fmt(double v) {
  std::ostringstream s;
  s.precision(6);
  s << v;
  return s.str();
}

// Distance between two convex polygons that do not overlap (0 when they touch or overlap).
double PolygonDistance(const std::array<Eigen::Vector2d, 4>& a, const std::array<Eigen::Vector2d, 4>& b) {
  auto seg_point = [](const Eigen::Vector2d& p, const Eigen::Vector2d& q, const Eigen::Vector2d& x) {
    const Eigen::Vector2d d = q - p;
    const double t = std::clamp((x - p).dot(d) / d.squaredNorm(), 0.0, 1.0);
    return (p + t * d - x).norm();
  };
  auto inside = [](const std::array<Eigen::Vector2d, 4>& poly, const Eigen::Vector2d& x) {
    bool pos = false, neg = false;
    for (int i = 0; i < 4; ++i) {
      const Eigen::Vector2d e = poly[(i + 1) % 4] - poly[i], r = x - poly[i];
      const double c = e.x() * r.y() - e.y() * r.x();
      pos |= c > 0;
      neg |= c < 0;
    }
    return !(pos && neg);
  };
  double d = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 4; ++i) {
    if (inside(b, a[i]) || inside(a, b[i])) return 0;
    for (int j = 0; j < 4; ++j) {
      d = std::min(d, seg_point(b[j], b[(j + 1) % 4], a[i]));
      d = std::min(d, seg_point(a[j], a[(j + 1) % 4], b[i]));
    }
  }
  return d;
}

std::array<Eigen::Vector2d, 4> Square2(const BoardTag& t) {
  std::array<Eigen::Vector2d, 4> s;
  for (int k = 0; k < 4; ++k) s[k] = t.corners[k].head<2>();
  return s;
}

}  // namespace

// ------------------------------------------------------------------------------- families

const std::vector<TagFamily>& AllTagFamilies() {
  static const std::vector<TagFamily> all = [] {
    std::vector<TagFamily> v;
    for (const auto& t : kFamilies) v.push_back(t.family);
    return v;
  }();
  return all;
}

const TagFamilyInfo& FamilyInfo(TagFamily family) {
  static const std::map<TagFamily, TagFamilyInfo> infos = [] {
    std::map<TagFamily, TagFamilyInfo> m;
    for (const auto& t : kFamilies) {
      const apriltag_family_t* f = AprilFamily(t.family);
      m.emplace(t.family, TagFamilyInfo{t.family, t.name, f->total_width, f->width_at_border, f->reversed_border,
                                        static_cast<int>(f->ncodes)});
    }
    return m;
  }();
  return infos.at(family);
}

TagFamily TagFamilyFromName(const std::string& name) {
  std::string known;
  for (const auto& t : kFamilies) {
    if (name == t.name) return t.family;
    known += std::string(known.empty() ? "" : ", ") + t.name;
  }
  throw InputError("unknown AprilTag family '" + name + "' (apriltag 3.3 families: " + known + ")");
}

TagBitmap MakeTagBitmap(TagFamily family, int id) {
  const TagFamilyInfo& info = FamilyInfo(family);
  if (id < 0 || id >= info.ncodes)
    throw InputError("tag id " + std::to_string(id) + " is out of range for " + info.name + " (0.." +
                     std::to_string(info.ncodes - 1) + ")");
  image_u8_t* im = apriltag_to_image(AprilFamily(family), id);
  TagBitmap b;
  b.width = im->width;
  b.cells.resize(static_cast<std::size_t>(im->width) * im->height);
  for (int y = 0; y < im->height; ++y)
    for (int x = 0; x < im->width; ++x) b.cells[static_cast<std::size_t>(y) * b.width + x] = im->buf[y * im->stride + x] ? 255 : 0;
  // libapriltag.so exports apriltag_to_image but not image_u8_destroy (that lives in the separate
  // apriltag-utils library); the image is two calloc'ed blocks (image_u8_create_stride), freed likewise.
  std::free(im->buf);
  std::free(im);
  return b;
}

// ------------------------------------------------------------------------------- geometry

Eigen::Vector2d BoardTag::FromTagImage(double u, double v) const {
  const Eigen::Vector2d local((u - 0.5 * total_width) * cell_m, (0.5 * total_width - v) * cell_m);
  return centre_m + Rot2(rotation_rad) * local;
}

Eigen::Vector2d BoardTag::ToTagImage(const Eigen::Vector2d& p) const {
  const Eigen::Vector2d local = Rot2(-rotation_rad) * (p - centre_m);
  return {local.x() / cell_m + 0.5 * total_width, 0.5 * total_width - local.y() / cell_m};
}

std::vector<int> Board::Ids() const {
  if (!ids.empty()) return ids;
  std::vector<int> v(std::max(TagCount(), 0));
  for (int i = 0; i < static_cast<int>(v.size()); ++i) v[i] = first_id + i;
  return v;
}

std::vector<BoardTag> Board::Tags(const TagFamilyInfo& fam) const {
  const std::vector<int> id = Ids();
  std::vector<BoardTag> out;
  const double s = tag_size_m, h = s / 2;
  auto make = [&](int k, const Eigen::Vector2d& c, double rot) {
    BoardTag t;
    t.id = k < static_cast<int>(id.size()) ? id[k] : -1;
    t.centre_m = c;
    t.rotation_rad = rot;
    t.size_m = s;
    t.cell_m = s / fam.width_at_border;
    t.total_width = fam.total_width;
    const Eigen::Matrix2d R = Rot2(rot);
    const Eigen::Vector2d local[4] = {{-h, -h}, {h, -h}, {h, h}, {-h, h}};
    for (int j = 0; j < 4; ++j) {
      const Eigen::Vector2d p = c + R * local[j];
      t.corners[j] = Eigen::Vector3d(p.x(), p.y(), 0);
    }
    out.push_back(t);
  };
  if (kind == BoardKind::kGrid) {
    const double W = cols * s + (cols - 1) * spacing_m, H = rows * s + (rows - 1) * spacing_m;
    for (int r = 0; r < rows; ++r)
      for (int c = 0; c < cols; ++c)
        make(r * cols + c, {-W / 2 + h + c * (s + spacing_m), margin_m + H - h - r * (s + spacing_m)}, 0.0);
  } else {
    for (int i = 0; i < count; ++i) {
      const double phi = (start_deg + 360.0 * i / count) * kDeg;
      make(i, radius_m * Eigen::Vector2d(std::cos(phi), std::sin(phi)), phi - std::numbers::pi / 2);
    }
  }
  return out;
}

std::vector<BoardLabel> Board::Labels(const TagFamilyInfo& fam) const {
  std::vector<BoardLabel> out;
  if (!labels) return out;
  const double cell = tag_size_m / fam.width_at_border;
  const double quiet = fam.MinMarginCells() * cell;  // white kept next to each square
  const double pad = 0.0005;
  // Labels go towards the nearest sheet edge: above the top row, below the bottom row (grid), on
  // the inner side (ring); rows in between only when the spacing leaves room.
  const double room_margin = margin_m - quiet - pad;
  const double room_inner = spacing_m - 2 * quiet - 2 * pad;
  auto height_for = [](double room) { return std::min(0.8 * room, 0.004); };
  const auto tags = Tags(fam);
  for (std::size_t i = 0; i < tags.size(); ++i) {
    const BoardTag& t = tags[i];
    double room = room_margin, dir = -1;  // dir: -1 below the tag, +1 above (tag frame)
    if (kind == BoardKind::kGrid) {
      const int r = static_cast<int>(i) / cols;
      if (r == 0 && rows > 1) dir = +1;
      else if (r != rows - 1) room = room_inner;
    }
    const double hgt = height_for(room);
    if (hgt < 0.0015) continue;
    BoardLabel l;
    l.text = std::to_string(t.id);
    l.height_m = hgt;
    l.rotation_rad = t.rotation_rad;
    l.centre_m = t.centre_m + Rot2(t.rotation_rad) * Eigen::Vector2d(0, dir * (t.size_m / 2 + quiet + pad + hgt / 2));
    out.push_back(l);
  }
  return out;
}

Eigen::AlignedBox2d Board::GridSheet() const {
  const double W = cols * tag_size_m + (cols - 1) * spacing_m, H = rows * tag_size_m + (rows - 1) * spacing_m;
  return Eigen::AlignedBox2d(Eigen::Vector2d(-W / 2 - margin_m, 0), Eigen::Vector2d(W / 2 + margin_m, H + 2 * margin_m));
}

Eigen::Vector2d Board::RingSheetRadii() const {
  const double h = tag_size_m / 2;
  return {std::max(0.0, radius_m - h - margin_m), std::hypot(radius_m + h, h) + margin_m};
}

bool Board::OnSheet(const Eigen::Vector2d& p) const {
  if (kind == BoardKind::kGrid) return GridSheet().contains(p);
  const Eigen::Vector2d r = RingSheetRadii();
  const double d = p.norm();
  return d >= r.x() && d <= r.y();
}

Eigen::Isometry3d BoardPose(const Eigen::Vector3d& position_m, double yaw_deg, double tilt_deg) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(yaw_deg * kDeg, Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(tilt_deg * kDeg, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = position_m;
  return T;
}

// ------------------------------------------------------------------------------- layout

void BoardLayout::Check() const {
  const TagFamilyInfo& fam = Family();
  if (boards.empty()) throw InputError("board layout: no boards (give at least one under \"boards\")");
  std::map<int, std::vector<std::string>> owners;  // id -> boards using it
  std::set<std::string> names;
  for (std::size_t b = 0; b < boards.size(); ++b) {
    const Board& B = boards[b];
    const std::string who = "board layout: boards[" + std::to_string(b) + "] ('" + B.name + "')";
    auto bad = [&](const std::string& field, const std::string& why) { throw InputError(who + ": " + field + " " + why); };
    if (B.name.empty()) bad("name", "must not be empty");
    if (!names.insert(B.name).second) bad("name", "is used by another board (names must be unique)");
    // Before anything numbers the tags from it (first_id + k overflowed for first_id = INT_MAX).
    if (B.ids.empty() && (B.first_id < 0 || B.first_id >= fam.ncodes))
      bad("first_id", "must be in 0.." + std::to_string(fam.ncodes - 1) + " for " + fam.name + ", got " +
                          std::to_string(B.first_id));
    if (!(B.tag_size_m >= 0.002 && B.tag_size_m <= 2.0)) bad("tag_size_m", "must be in 0.002..2 m, got " + Fmt(B.tag_size_m));
    const double cell = B.tag_size_m / fam.width_at_border;
    if (!(B.margin_m >= fam.MinMarginCells() * cell - 1e-12) || !std::isfinite(B.margin_m))
      bad("margin_m", "must be at least " + std::to_string(fam.MinMarginCells()) + " cell(s) = " +
                          Fmt(fam.MinMarginCells() * cell) + " m of white around the tags for " + fam.name +
                          ", got " + Fmt(B.margin_m));
    if (B.kind == BoardKind::kGrid) {
      if (B.rows < 1 || B.rows > 100) bad("rows", "must be in 1..100, got " + std::to_string(B.rows));
      if (B.cols < 1 || B.cols > 100) bad("cols", "must be in 1..100, got " + std::to_string(B.cols));
      if (!(B.spacing_m >= fam.MinGapCells() * cell - 1e-12) || !std::isfinite(B.spacing_m))
        bad("spacing_m", "must leave at least one cell of white between the tags' contents: >= " +
                             std::to_string(fam.MinGapCells()) + " cell(s) = " + Fmt(fam.MinGapCells() * cell) +
                             " m for " + fam.name + " at this tag size, got " + Fmt(B.spacing_m) +
                             " (touching squares, as in Kalibr's AprilGrid, cannot be read by apriltag)");
    } else {
      if (B.count < 1 || B.count > 1000) bad("count", "must be in 1..1000, got " + std::to_string(B.count));
      if (!(B.radius_m > B.tag_size_m / 2 + B.margin_m) || !std::isfinite(B.radius_m))
        bad("radius_m", "must exceed half the tag size plus the margin (" + Fmt(B.tag_size_m / 2 + B.margin_m) +
                            " m), got " + Fmt(B.radius_m));
      if (!std::isfinite(B.start_deg)) bad("start_deg", "must be finite");
      if (B.count > 1) {
        const auto tags = B.Tags(fam);
        const double gap = PolygonDistance(Square2(tags[0]), Square2(tags[1]));
        if (gap < fam.MinGapCells() * cell - 1e-12)
          bad("count", "puts neighbouring tags " + Fmt(gap) + " m apart at the inner edge; they need " +
                           Fmt(fam.MinGapCells() * cell) + " m (" + std::to_string(fam.MinGapCells()) +
                           " cells) of white: use fewer tags, smaller tags or a larger radius_m");
      }
    }
    if (!B.ids.empty() && static_cast<int>(B.ids.size()) != B.TagCount())
      bad("ids", "has " + std::to_string(B.ids.size()) + " entries for " + std::to_string(B.TagCount()) + " tags");
    for (int id : B.Ids()) {
      if (id < 0 || id >= fam.ncodes)
        bad("ids", "contains " + std::to_string(id) + ", out of range for " + fam.name + " (0.." +
                       std::to_string(fam.ncodes - 1) + ")");
      owners[id].push_back(B.name);
    }
    const Eigen::Matrix3d R = B.table_from_board.linear();
    if (!R.allFinite() || !B.table_from_board.translation().allFinite() ||
        !(R.transpose() * R).isApprox(Eigen::Matrix3d::Identity(), 1e-6) || R.determinant() < 0)
      bad("table_from_board", "must be a rotation (orthonormal, det +1) and a finite translation");
  }
  std::string repeats;
  for (const auto& [id, who] : owners)
    if (who.size() > 1) {
      repeats += (repeats.empty() ? "" : "; ") + std::string("id ") + std::to_string(id) + " on";
      for (const auto& n : who) repeats += " '" + n + "'";
    }
  if (!repeats.empty())
    throw InputError("board layout: tag ids repeat (each id may appear once in the whole layout): " + repeats);
  const Eigen::Vector3d o = boards[0].table_from_board.translation();
  if (o.head<2>().norm() > 1e-9 && (std::abs(o.y()) > 1e-6 * std::max(1.0, std::abs(o.x())) || o.x() <= 0))
    throw InputError("board layout: boards[0] ('" + boards[0].name + "') has its origin at (" + Fmt(o.x()) + ", " +
                     Fmt(o.y()) + ") m; the table frame's x axis points from the turntable axis to boards[0]'s " +
                     "origin (docs/conventions.md), so it must lie on the +x axis (y = 0, x > 0): rotate the "
                     "layout about z or put another board first");
}

std::vector<LayoutTag> BoardLayout::AllTags() const {
  std::vector<LayoutTag> out;
  const TagFamilyInfo& fam = Family();
  for (std::size_t b = 0; b < boards.size(); ++b) {
    const Eigen::Isometry3d& T = boards[b].table_from_board;
    for (const BoardTag& t : boards[b].Tags(fam)) {
      LayoutTag l;
      l.id = t.id;
      l.board = static_cast<int>(b);
      l.tag = t;
      for (int k = 0; k < 4; ++k) l.corners_table[k] = T * t.corners[k];
      l.normal_table = T.linear() * Eigen::Vector3d::UnitZ();
      out.push_back(l);
    }
  }
  return out;
}

std::optional<LayoutTag> BoardLayout::FindTag(int id) const {
  for (const auto& t : AllTags())
    if (t.id == id) return t;
  return std::nullopt;
}

std::optional<int> BoardLayout::BoardIndex(const std::string& name) const {
  for (std::size_t b = 0; b < boards.size(); ++b)
    if (boards[b].name == name) return static_cast<int>(b);
  return std::nullopt;
}

BoardLayout DefaultRigLayout() {
  BoardLayout L;
  L.family = TagFamily::kTag36h11;
  // Three boards standing on the plate just outside the ring, facing the axis, at three tilts: seen
  // from a fixed camera while the table turns, they sweep the image at many orientations, which
  // conditions the intrinsic calibration. boards[0] sits on the +x axis and defines the table's x.
  struct Tilted {
    const char* name;
    double azimuth_deg, tilt_deg;
    int first_id;
  };
  const Tilted tilted[] = {{"tilt45", 0, 45, 0}, {"tilt70", 120, 70, 6}, {"tilt58", 240, 58, 12}};
  for (const auto& t : tilted) {
    Board b;
    b.name = t.name;
    b.kind = BoardKind::kGrid;
    b.rows = 2;
    b.cols = 3;
    b.tag_size_m = 0.050;
    b.spacing_m = 0.012;
    b.margin_m = 0.012;
    b.first_id = t.first_id;
    const double a = t.azimuth_deg * kDeg, rho = 0.30;
    // Facing the axis: the board's +y (up its face) points outwards, so yaw = azimuth - 90 deg.
    b.table_from_board = BoardPose({rho * std::cos(a), rho * std::sin(a), 0.0}, t.azimuth_deg - 90, t.tilt_deg);
    L.boards.push_back(b);
  }
  Board ring;
  ring.name = "ring";
  ring.kind = BoardKind::kRing;
  ring.count = 20;
  ring.radius_m = 0.25;
  ring.start_deg = 9.0;  // tags between the tilted boards' azimuths
  ring.tag_size_m = 0.050;
  ring.margin_m = 0.011;
  ring.first_id = 20;
  L.boards.push_back(ring);
  return L;
}

}  // namespace ngarig::calib
