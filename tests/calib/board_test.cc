#include "ngarig/calib/board.h"

#include <gtest/gtest.h>

#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>

#include <cmath>
#include <fstream>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <sstream>

#include "ngarig/test/support.h"
#include "ngarig/util/atomic_write.h"

namespace ngarig::calib {
namespace {

std::string ReadAll(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(Board, FamiliesMatchApriltag) {
  EXPECT_EQ(AllTagFamilies().size(), 9u);
  const auto& f = FamilyInfo(TagFamily::kTag36h11);
  EXPECT_EQ(f.name, "tag36h11");
  EXPECT_EQ(f.total_width, 10);
  EXPECT_EQ(f.width_at_border, 8);
  EXPECT_FALSE(f.reversed_border);
  EXPECT_EQ(f.ncodes, 587);
  EXPECT_EQ(f.MinGapCells(), 1);
  const auto& s = FamilyInfo(TagFamily::kTagStandard41h12);
  EXPECT_TRUE(s.reversed_border);
  EXPECT_EQ(s.ContentCells(), 2);
  EXPECT_EQ(s.MinGapCells(), 5);
  EXPECT_EQ(TagFamilyFromName("tagCircle21h7"), TagFamily::kTagCircle21h7);
  EXPECT_THROW(TagFamilyFromName("tag36h12"), InputError);
}

TEST(Board, BitmapsHaveTheBorderApriltagExpects) {
  for (TagFamily fam : AllTagFamilies()) {
    const auto& info = FamilyInfo(fam);
    const TagBitmap b = MakeTagBitmap(fam, 0);
    ASSERT_EQ(b.width, info.total_width) << info.name;
    // The detected square's border ring: black for the classic families (inside a white ring), the
    // inner edge of a black ring for the reversed ones.
    const int e = (info.total_width - info.width_at_border) / 2;
    if (!info.reversed_border) {
      for (int i = 0; i < b.width; ++i) {
        EXPECT_EQ(b.at(i, 0), 255) << info.name;  // white quiet ring
        EXPECT_EQ(b.at(0, i), 255) << info.name;
      }
      for (int i = e; i < b.width - e; ++i) EXPECT_EQ(b.at(i, e), 0) << info.name;  // black border
    } else {
      for (int i = e - 1; i <= b.width - e; ++i) EXPECT_EQ(b.at(i, e - 1), 0) << info.name;  // black ring
      for (int i = e; i < b.width - e; ++i) EXPECT_EQ(b.at(i, e), 255) << info.name;        // inner white
    }
  }
  EXPECT_THROW(MakeTagBitmap(TagFamily::kTag36h11, 587), InputError);
  EXPECT_THROW(MakeTagBitmap(TagFamily::kTag16h5, -1), InputError);
}

TEST(Board, GridGeometryAndCornerOrder) {
  Board b;
  b.rows = 2;
  b.cols = 3;
  b.tag_size_m = 0.05;
  b.spacing_m = 0.01;
  b.margin_m = 0.012;
  b.first_id = 4;
  const auto& fam = FamilyInfo(TagFamily::kTag36h11);
  const auto tags = b.Tags(fam);
  ASSERT_EQ(tags.size(), 6u);
  EXPECT_EQ(tags[0].id, 4);
  EXPECT_EQ(tags[5].id, 9);
  // row 0 is the top row, left to right; the board's origin is the middle of the sheet's bottom edge
  EXPECT_NEAR(tags[0].centre_m.x(), -0.06, 1e-12);
  EXPECT_NEAR(tags[0].centre_m.y(), 0.012 + 0.11 - 0.025, 1e-12);
  EXPECT_NEAR(tags[4].centre_m.x(), 0.0, 1e-12);
  EXPECT_NEAR(tags[4].centre_m.y(), 0.012 + 0.025, 1e-12);
  // apriltag order: bottom-left, bottom-right, top-right, top-left (counter-clockwise about +z)
  const auto& c = tags[4].corners;
  EXPECT_TRUE(c[0].isApprox(Eigen::Vector3d(-0.025, 0.012, 0)));
  EXPECT_TRUE(c[1].isApprox(Eigen::Vector3d(0.025, 0.012, 0)));
  EXPECT_TRUE(c[2].isApprox(Eigen::Vector3d(0.025, 0.062, 0)));
  EXPECT_TRUE(c[3].isApprox(Eigen::Vector3d(-0.025, 0.062, 0)));
  const double area = (c[1] - c[0]).cross(c[2] - c[0]).z();
  EXPECT_GT(area, 0);
  // tag image: cell (0, 0) is the top-left corner of the 10 x 10 image, one cell outside the square
  const Eigen::Vector2d tl = tags[4].FromTagImage(1, 1), br = tags[4].FromTagImage(9, 9);
  EXPECT_TRUE(tl.isApprox(c[3].head<2>()));
  EXPECT_TRUE(br.isApprox(c[1].head<2>()));
  EXPECT_TRUE(tags[4].ToTagImage(tl).isApprox(Eigen::Vector2d(1, 1)));
  const auto sheet = b.GridSheet();
  EXPECT_NEAR(sheet.min().x(), -0.085 - 0.012, 1e-12);
  EXPECT_NEAR(sheet.max().y(), 0.11 + 0.024, 1e-12);
}

TEST(Board, RingGeometry) {
  Board r;
  r.kind = BoardKind::kRing;
  r.count = 12;
  r.radius_m = 0.2;
  r.tag_size_m = 0.04;
  r.first_id = 100;
  const auto tags = r.Tags(FamilyInfo(TagFamily::kTag36h11));
  ASSERT_EQ(tags.size(), 12u);
  for (std::size_t i = 0; i < tags.size(); ++i) {
    EXPECT_NEAR(tags[i].centre_m.norm(), 0.2, 1e-12);
    // the tag's top edge (corners 3 -> 2) lies outside its bottom edge: tops point outwards
    const Eigen::Vector3d top = (tags[i].corners[2] + tags[i].corners[3]) / 2, bottom = (tags[i].corners[0] + tags[i].corners[1]) / 2;
    EXPECT_NEAR(top.head<2>().norm() - bottom.head<2>().norm(), 0.04, 1e-12);
  }
  EXPECT_NEAR(std::atan2(tags[3].centre_m.y(), tags[3].centre_m.x()), std::numbers::pi / 2, 1e-12);
  const auto radii = r.RingSheetRadii();
  EXPECT_NEAR(radii.x(), 0.2 - 0.02 - r.margin_m, 1e-12);
  EXPECT_TRUE(r.OnSheet({0.0, 0.2}));
  EXPECT_FALSE(r.OnSheet({0.0, 0.1}));
}

TEST(Board, LayoutCornersInTheTableFrame) {
  const BoardLayout L = DefaultRigLayout();
  EXPECT_NO_THROW(L.Check());
  const auto tags = L.AllTags();
  std::set<int> ids;
  for (const auto& t : tags) {
    EXPECT_TRUE(ids.insert(t.id).second) << "id " << t.id << " repeats";
    const Eigen::Isometry3d& T = L.boards[t.board].table_from_board;
    for (int k = 0; k < 4; ++k) EXPECT_TRUE(t.corners_table[k].isApprox(T * t.tag.corners[k]));
    // every tag is on or above the plate, and faces up (flat ring) or up and towards the axis
    for (const auto& c : t.corners_table) EXPECT_GE(c.z(), -1e-12);
    EXPECT_GT(t.normal_table.z(), 0.3);
    const Eigen::Vector3d centre = (t.corners_table[0] + t.corners_table[2]) / 2;
    if (L.boards[t.board].kind == BoardKind::kGrid) {
      EXPECT_LT(t.normal_table.head<2>().dot(centre.head<2>()), 0);
    }
  }
  // the default: at least two tilted boards at different tilts, and a ring
  int grids = 0;
  std::set<long> tilts;
  for (const auto& b : L.boards)
    if (b.kind == BoardKind::kGrid) {
      ++grids;
      const double tilt = std::acos(b.table_from_board.linear()(2, 2)) * 180 / std::numbers::pi;
      tilts.insert(std::lround(tilt));
    }
  EXPECT_GE(grids, 2);
  EXPECT_GE(tilts.size(), 2u);
  EXPECT_TRUE(tilts.count(45) && tilts.count(70));
  // boards[0] defines the table's x axis
  EXPECT_NEAR(L.boards[0].table_from_board.translation().y(), 0.0, 1e-12);
  EXPECT_GT(L.boards[0].table_from_board.translation().x(), 0.0);
  // tilted boards stand on the plate: their bottom edge at z = 0
  const auto sheet = L.boards[0].GridSheet();
  const Eigen::Vector3d bl = L.boards[0].table_from_board * Eigen::Vector3d(sheet.min().x(), sheet.min().y(), 0);
  EXPECT_NEAR(bl.z(), 0.0, 1e-12);
  ASSERT_TRUE(L.FindTag(20));
  EXPECT_EQ(L.boards[L.FindTag(20)->board].name, "ring");
}

TEST(Board, CheckRejectsRepeatedIdsNamingThem) {
  BoardLayout L = DefaultRigLayout();
  L.boards[1].first_id = 3;  // overlaps ids 3..5 of boards[0]
  try {
    L.Check();
    FAIL() << "no error";
  } catch (const InputError& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("id 3 on 'tilt45' 'tilt70'"), std::string::npos) << w;
    EXPECT_NE(w.find("id 5"), std::string::npos) << w;
  }
}

TEST(Board, CheckRejectsTouchingTagsAndBadFields) {
  BoardLayout L;
  Board b;
  b.name = "aprilgrid";
  b.tag_size_m = 0.04;
  b.spacing_m = 0.0;  // Kalibr-style touching squares
  b.table_from_board = BoardPose({0.2, 0, 0}, -90, 0);
  L.boards = {b};
  EXPECT_THROW(L.Check(), InputError);
  L.boards[0].spacing_m = 0.005;  // one cell of 36h11 at 40 mm
  EXPECT_NO_THROW(L.Check());
  L.family = TagFamily::kTagStandard41h12;  // needs 5 cells of 8 mm
  EXPECT_THROW(L.Check(), InputError);
  L.family = TagFamily::kTag36h11;
  L.boards[0].ids = {1, 2};  // 6 tags
  EXPECT_THROW(L.Check(), InputError);
  L.boards[0].ids.clear();
  L.boards[0].first_id = 585;  // 585..590 > 586
  EXPECT_THROW(L.Check(), InputError);
  L.boards[0].first_id = 0;
  L.boards[0].table_from_board = BoardPose({0.2, 0.1, 0}, -90, 0);  // not on +x
  EXPECT_THROW(L.Check(), InputError);
  Board ring;
  ring.name = "ring";
  ring.kind = BoardKind::kRing;
  ring.count = 60;  // far too many for the radius
  ring.radius_m = 0.2;
  ring.tag_size_m = 0.04;
  L.boards = {ring};
  EXPECT_THROW(L.Check(), InputError);
}

TEST(Board, JsonAndYamlLayoutsRoundTrip) {
  const BoardLayout a = DefaultRigLayout();
  const std::string text = BoardLayoutToJsonText(a);
  const BoardLayout b = BoardLayoutFromJsonText(text, "x.json");
  EXPECT_EQ(BoardLayoutToJsonText(b), text);
  test::TempDir dir;
  std::ofstream(dir / "l.yaml") << "family: tag25h9\nboards:\n  - name: flat\n    rows: 1\n    cols: 2\n"
                                   "    tag_size_m: 0.06\n    spacing_m: 0.02\n    margin_m: 0.015\n    first_id: 7\n"
                                   "    table_from_board: {position_m: [0.25, 0, 0], yaw_deg: -90, tilt_deg: 60}\n";
  const BoardLayout y = LoadBoardLayout(dir / "l.yaml");
  EXPECT_EQ(y.family, TagFamily::kTag25h9);
  ASSERT_EQ(y.boards.size(), 1u);
  EXPECT_EQ(y.boards[0].Ids(), (std::vector<int>{7, 8}));
  EXPECT_NEAR(y.boards[0].table_from_board.linear()(2, 2), 0.5, 1e-12);  // cos 60
  try {
    BoardLayoutFromJsonText(R"({"boards": [{"name": "a", "tag_sise_m": 0.05}]})", "typo.json");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("tag_sise_m"), std::string::npos) << e.what();
  }
  EXPECT_THROW(LoadBoardLayout(dir / "missing.json"), InputError);
}

// Issue #22: inputs that narrowed, overflowed or hung, each an InputError naming the field.
TEST(Board, LayoutFilesOutOfRangeOrHostileAreRefused) {
  auto error = [](const std::string& text, const std::string& name) {
    test::TempDir dir;
    std::ofstream(dir / name) << text;
    try {
      LoadBoardLayout(dir / name);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string grid = R"({"boards": [{"name": "g", "rows": ROWS, "cols": 2, "tag_size_m": 0.05, "first_id": FIRST}]})";
  auto with = [&](const std::string& rows, const std::string& first) {
    std::string t = grid;
    t.replace(t.find("ROWS"), 4, rows);
    t.replace(t.find("FIRST"), 5, first);
    return t;
  };
  // 4294967298 was read as 2 rows.
  EXPECT_NE(error(with("4294967298", "0"), "l.json").find("rows = 4294967298 is out of range"), std::string::npos);
  EXPECT_NE(error(with("-4294967298", "0"), "l.json").find("out of range"), std::string::npos);
  // first_id = INT_MAX overflowed first_id + k (UBSan, board.cc).
  EXPECT_NE(error(with("1", "2147483647"), "l.json").find("first_id must be in 0..586"), std::string::npos);
  EXPECT_NE(error(with("1", "-1"), "l.json").find("first_id"), std::string::npos);
  // A number out of range for a double was an uncaught exception (exit 1).
  std::string huge = with("1", "0");
  huge.replace(huge.find("0.05"), 4, "1e999");
  EXPECT_NE(error(huge, "l.json").find("l.json"), std::string::npos);
  // YAML: an alias bomb and a repeated key.
  std::string bomb = "a: &a [1, 1, 1, 1, 1, 1, 1, 1]\n";
  for (int k = 1; k <= 8; ++k) {
    const std::string prev = "*" + std::string(1, static_cast<char>('a' + k - 1));
    bomb += std::string(1, static_cast<char>('a' + k)) + ": &" + std::string(1, static_cast<char>('a' + k)) + " [" +
            prev + ", " + prev + ", " + prev + ", " + prev + ", " + prev + ", " + prev + ", " + prev + ", " + prev + "]\n";
  }
  EXPECT_NE(error(bomb, "l.yaml").find("l.yaml: line 2: an alias"), std::string::npos);
  EXPECT_NE(error("family: tag36h11\nfamily: tag25h9\nboards: []\n", "l.yaml").find("'family' appears twice"),
            std::string::npos);
}

TEST(BoardDrawing, SvgAndPdfAreAtTrueScale) {
  test::TempDir dir;
  const BoardLayout L = DefaultRigLayout();
  DrawBoard(L, 0, dir / "b.svg");
  const std::string svg = ReadAll(dir / "b.svg");
  // page = sheet (3 x 50 + 2 x 12 + 2 x 12 mm = 198 mm wide) + 2 x 8 mm paper
  EXPECT_NE(svg.find("width=\"214mm\""), std::string::npos) << svg.substr(0, 300);
  EXPECT_NE(svg.find("viewBox=\"0 0 214 "), std::string::npos);
  EXPECT_NE(svg.find(">100 mm</text>"), std::string::npos);  // the scale bar
  EXPECT_NE(svg.find(">0</text>"), std::string::npos);       // tag 0's id
  DrawBoard(L, 0, dir / "b.pdf");
  const std::string pdf = ReadAll(dir / "b.pdf");
  EXPECT_EQ(pdf.rfind("%PDF-1.4", 0), 0u);
  EXPECT_NE(pdf.find("/MediaBox [0 0 606.6142"), std::string::npos);  // 214 mm in points
  EXPECT_NE(pdf.find("%%EOF"), std::string::npos);
  // the xref offsets point at the objects
  const std::size_t xref = pdf.find("xref\n");
  ASSERT_NE(xref, std::string::npos);
  const std::size_t first = std::stoul(pdf.substr(pdf.find("0000000000 65535 f \n") + 20, 10));
  EXPECT_EQ(pdf.substr(first, 7), "1 0 obj");
  EXPECT_THROW(DrawBoard(L, 0, dir / "b.eps"), InputError);
  EXPECT_THROW(DrawBoard(L, 9, dir / "b.svg"), InputError);
}

// A drawing is written whole or not at all (issue #17): over an old file, the new one replaces it with
// no temporary left beside it; into a folder that cannot take it, a WriteError (a storage fault, exit
// 5, not bad input) naming the file, for each format.
TEST(BoardDrawing, IsWrittenAtomicallyAndAFailedWriteIsAStorageError) {
  test::TempDir dir;
  const BoardLayout L = DefaultRigLayout();
  for (const char* name : {"b.svg", "b.pdf", "b.png"}) {
    const std::filesystem::path path = dir / name;
    { std::ofstream(path) << "old"; }
    DrawBoard(L, 0, path);
    EXPECT_NE(ReadAll(path), "old") << name;
    const std::filesystem::path missing = dir / "no-such-folder" / name;
    try {
      DrawBoard(L, 0, missing);
      ADD_FAILURE() << name << ": no error for a folder that does not exist";
    } catch (const util::WriteError& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    } catch (const std::exception& e) {
      ADD_FAILURE() << name << ": not a WriteError: " << e.what();
    }
  }
  for (const auto& f : std::filesystem::directory_iterator(dir.path()))
    EXPECT_EQ(f.path().filename().string().find(".tmp-"), std::string::npos) << f.path();
}

// The printed PNG is what apriltag reads: every tag found, at the expected place and scale.
TEST(BoardDrawing, PngIsReadableByApriltagAtTheRightScale) {
  test::TempDir dir;
  const BoardLayout L = DefaultRigLayout();
  BoardDrawOptions o;
  o.dpi = 150;
  DrawBoard(L, 1, dir / "b.png", o);
  const cv::Mat img = cv::imread((dir / "b.png").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(img.empty());
  const double px_per_m = 150 / 0.0254;
  EXPECT_NEAR(img.cols, std::ceil((0.198 + 0.016) * px_per_m), 1);
  apriltag_family_t* tf = tag36h11_create();
  apriltag_detector_t* td = apriltag_detector_create();
  apriltag_detector_add_family(td, tf);
  td->quad_decimate = 1;
  image_u8_t im{img.cols, img.rows, static_cast<int32_t>(img.step), img.data};
  zarray_t* dets = apriltag_detector_detect(td, &im);
  std::set<int> found;
  for (int i = 0; i < zarray_size(dets); ++i) {
    apriltag_detection_t* d;
    zarray_get(dets, i, &d);
    found.insert(d->id);
    const double side = std::hypot(d->p[1][0] - d->p[0][0], d->p[1][1] - d->p[0][1]);
    EXPECT_NEAR(side, 0.05 * px_per_m, 2.0) << "tag " << d->id;  // +-1 px quantisation per edge at 150 dpi
    // corner 0 is bottom-left of the upright tag: below and left of corner 2
    EXPECT_GT(d->p[0][1], d->p[2][1]);
    EXPECT_LT(d->p[0][0], d->p[2][0]);
  }
  apriltag_detections_destroy(dets);
  apriltag_detector_destroy(td);
  tag36h11_destroy(tf);
  EXPECT_EQ(found, (std::set<int>{6, 7, 8, 9, 10, 11}));
}

}  // namespace
}  // namespace ngarig::calib
