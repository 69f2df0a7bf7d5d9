#pragma once
// AprilTag boards: the layout file (which tags, where on the turntable plate), each tag's corners in
// the board and table frames, the tag bitmaps, and printable drawings. docs/boards.md explains the
// frames, the tag size (which edge), the corner order and the file format.
//
// Frames (docs/conventions.md): the table frame turns with the plate (z up, origin on the axis at the
// plate's top surface, x towards boards[0]'s origin). A board frame has x along the board's bottom
// edge, y up the board (towards the tops of upright tags) and z out of the printed face, towards
// whoever can read it. `table_from_board` places it on the plate.
//
// Corner order: apriltag 3.3's. Seen from the front of an upright tag: 0 bottom-left, 1 bottom-right,
// 2 top-right, 3 top-left (counter-clockwise about the board's +z). In an image of the upright tag
// (y down) that is counter-clockwise on screen too, as apriltag documents.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "ngarig/calib/camera.h"  // InputError

namespace ngarig::calib {

// The families of apriltag 3.3.
enum class TagFamily {
  kTag36h11,
  kTag36h10,
  kTag25h9,
  kTag16h5,
  kTagStandard41h12,
  kTagStandard52h13,
  kTagCircle21h7,
  kTagCircle49h12,
  kTagCustom48h12,
};

struct TagFamilyInfo {
  TagFamily family;
  std::string name;      // apriltag's name, e.g. "tag36h11"
  int total_width;       // cells across the tag's whole image (apriltag_to_image)
  int width_at_border;   // cells across the square apriltag detects: the TAG SIZE spans this many cells
  bool reversed_border;  // the detected square is the inner edge of a black ring (Standard, Circle, Custom)
  int ncodes;            // valid ids are 0 .. ncodes - 1
  // Cells of non-white content outside the detected square: 0 for the classic families (36h11,
  // 36h10, 25h9, 16h5: the image's outer ring is white), (total_width - width_at_border) / 2 for the
  // reversed-border ones (a black ring and a data ring lie outside the square).
  int ContentCells() const { return reversed_border ? (total_width - width_at_border) / 2 : 0; }
  // The layout rule (BoardLayout::Check): at least one cell of white beyond every tag's content, so
  // neighbouring squares are at least 2 * ContentCells() + 1 cells apart and the sheet edge at least
  // ContentCells() + 1 cells from every square.
  int MinGapCells() const { return 2 * ContentCells() + 1; }
  int MinMarginCells() const { return ContentCells() + 1; }
};

const TagFamilyInfo& FamilyInfo(TagFamily family);
const std::vector<TagFamily>& AllTagFamilies();
// "tag36h11", ... (case-sensitive, apriltag's spelling); throws InputError listing the names.
TagFamily TagFamilyFromName(const std::string& name);

// A tag's image: width x width cells (width = total_width), row-major, top row first, 0 black,
// 255 white; the detected square is the centred width_at_border x width_at_border block.
struct TagBitmap {
  int width = 0;
  std::vector<uint8_t> cells;
  uint8_t at(int x, int y) const { return cells[static_cast<std::size_t>(y) * width + x]; }
};
// From apriltag 3.3's family tables (apriltag_to_image). Throws InputError for an id out of range.
TagBitmap MakeTagBitmap(TagFamily family, int id);

enum class BoardKind {
  kGrid,  // rows x cols tags on a rectangular sheet
  kRing,  // `count` tags around a circle on an annular sheet, tops pointing outwards
};

// One tag placed on a board, in the board frame (z = 0 plane).
struct BoardTag {
  int id = 0;
  Eigen::Vector2d centre_m = Eigen::Vector2d::Zero();
  double rotation_rad = 0;  // the tag's up direction from board +y, counter-clockwise about +z
  double size_m = 0;        // the tag size (the detected square's edge)
  double cell_m = 0;        // one cell of the tag image: size_m / width_at_border
  int total_width = 0;      // cells across the tag's whole image
  // Corners in apriltag's order (0 bottom-left, 1 bottom-right, 2 top-right, 3 top-left of the
  // upright tag), board frame, z = 0.
  std::array<Eigen::Vector3d, 4> corners;
  // Board-frame position of tag-image point (u, v), in cells of the total_width image (u right,
  // v down, (0, 0) = the image's top-left corner), and the inverse.
  Eigen::Vector2d FromTagImage(double u, double v) const;
  Eigen::Vector2d ToTagImage(const Eigen::Vector2d& board_xy) const;
};

// A text label printed on a sheet (the tag ids), also rendered by the simulator.
struct BoardLabel {
  std::string text;
  Eigen::Vector2d centre_m = Eigen::Vector2d::Zero();  // board frame
  double height_m = 0;                                 // cap height of the text
  double rotation_rad = 0;                             // text up direction from board +y
};

struct Board {
  std::string name;           // unique, used in messages and file names
  BoardKind kind = BoardKind::kGrid;
  // kGrid
  int rows = 2;               // tags top to bottom
  int cols = 3;               // tags left to right
  double spacing_m = 0.0125;  // gap between neighbouring tag squares (edge to edge), metres
  // kRing
  int count = 0;              // tags around the ring
  double radius_m = 0;        // radius of the tag centres, metres
  double start_deg = 0;       // angle of the first tag's centre from board +x, counter-clockwise
  // both
  double tag_size_m = 0.05;   // edge of the detected square (docs/boards.md), metres
  double margin_m = 0.012;    // white sheet beyond the outermost tag squares, metres
  int first_id = 0;           // ids first_id, first_id + 1, ... (row-major from top-left; ring order)
  std::vector<int> ids;       // explicit ids instead (then first_id is unused)
  bool labels = true;         // print (and render) each tag's id next to it
  Eigen::Isometry3d table_from_board = Eigen::Isometry3d::Identity();

  int TagCount() const { return kind == BoardKind::kGrid ? rows * cols : count; }
  std::vector<int> Ids() const;
  // The tags in the board frame.
  std::vector<BoardTag> Tags(const TagFamilyInfo& family) const;
  std::vector<BoardLabel> Labels(const TagFamilyInfo& family) const;
  // The sheet: grid -> the rectangle [min, max] (board frame); ring -> inner and outer radius in
  // x() and y() of `ring_radii`.
  Eigen::AlignedBox2d GridSheet() const;
  Eigen::Vector2d RingSheetRadii() const;
  // True when the board-frame point lies on the sheet.
  bool OnSheet(const Eigen::Vector2d& p) const;
};

// Every tag of a layout with its corners in both frames.
struct LayoutTag {
  int id = 0;
  int board = 0;  // index into BoardLayout::boards
  BoardTag tag;   // board frame
  std::array<Eigen::Vector3d, 4> corners_table;
  Eigen::Vector3d normal_table = Eigen::Vector3d::UnitZ();  // the printed face's normal
};

struct BoardLayout {
  TagFamily family = TagFamily::kTag36h11;
  std::vector<Board> boards;

  // Throws InputError naming the board and the field: sizes, counts, ids in range, ids repeated
  // within or between boards (naming them), tags closer than the family's quiet zone (overlapping
  // or touching squares, as Kalibr's AprilGrid has, which apriltag cannot read), and the table-frame
  // convention (boards[0]'s origin on the table's +x axis).
  void Check() const;
  const TagFamilyInfo& Family() const { return FamilyInfo(family); }
  std::vector<LayoutTag> AllTags() const;
  std::optional<LayoutTag> FindTag(int id) const;
  // Index of the board named `name`, or nullopt.
  std::optional<int> BoardIndex(const std::string& name) const;
};

// The default rig: two grid boards standing on the plate tilted 45 and 70 degrees (boards[0] at +x,
// defining the table's x axis; the other at 180 deg), facing the axis, and a flat ring of tags around
// the object (outside the teapot's footprint). docs/boards.md lists it.
BoardLayout DefaultRigLayout();

// Pose helper for layout files: a board standing on the plate, its bottom edge's midpoint at
// `position_m`, yawed about the table's z by yaw_deg, then tilted about its own bottom edge by
// tilt_deg (0 = lying flat, face up; 90 = vertical). R = Rz(yaw) * Rx(tilt).
Eigen::Isometry3d BoardPose(const Eigen::Vector3d& position_m, double yaw_deg, double tilt_deg);

// Layout files: JSON (.json) or YAML (.yaml, .yml), docs/boards.md. Throws InputError naming the
// file and the field. "default" as a path means DefaultRigLayout().
BoardLayout BoardLayoutFromJsonText(const std::string& text, const std::string& source = "<json>");
BoardLayout LoadBoardLayout(const std::filesystem::path& path);
std::string BoardLayoutToJsonText(const BoardLayout& layout);
void SaveBoardLayout(const BoardLayout& layout, const std::filesystem::path& path);
// Reads a JSON or YAML (.yaml/.yml) file and returns it as JSON text (YAML scalars become numbers,
// booleans or strings). Shared by the layout and rig files. Throws InputError.
std::string ConfigFileToJsonText(const std::filesystem::path& path);

// Printable drawings at true scale. SVG (mm units), PDF (vector, points) or PNG (at `dpi`): the
// sheet outline (a thin grey cut line), the tags, their ids, and below the sheet a caption and a
// 100 mm scale bar with 10 mm ticks (check it with a ruler after printing at 100 %).
enum class DrawingFormat { kSvg, kPdf, kPng };
struct BoardDrawOptions {
  double dpi = 300;           // PNG only: pixels per inch, 50..2400
  bool scale_bar = true;      // draw the scale bar and caption below the sheet
  void Check() const;
};
// The format from the extension (.svg .pdf .png); throws InputError for others.
DrawingFormat DrawingFormatFromPath(const std::filesystem::path& path);
// Draws board `board` of `layout` to `path`.
void DrawBoard(const BoardLayout& layout, int board, const std::filesystem::path& path,
               const BoardDrawOptions& options = {});

}  // namespace ngarig::calib
