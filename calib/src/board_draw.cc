// Printable board drawings at true scale: SVG (mm), PDF (points, written by hand: one page, vector,
// the base-14 Helvetica font) and PNG (OpenCV, at a given dpi).
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <numbers>
#include <sstream>

#include "ngarig/calib/board.h"
#include "ngarig/util/atomic_write.h"
#include "ngarig/util/image_write.h"

namespace ngarig::calib {
namespace {

namespace fs = std::filesystem;

// A page in millimetres, origin bottom-left, y up (as PDF).
class Canvas {
 public:
  virtual ~Canvas() = default;
  // grey: 0 black .. 1 white
  virtual void Polygon(const std::vector<Eigen::Vector2d>& pts, double grey) = 0;
  virtual void Outline(const std::vector<Eigen::Vector2d>& pts, double width_mm, double grey) = 0;
  virtual void Circle(const Eigen::Vector2d& c, double r, double width_mm, double grey) = 0;
  // Text centred on c, cap height h (mm), rotated by `rot` (rad, counter-clockwise).
  virtual void Text(const std::string& s, const Eigen::Vector2d& c, double h, double rot, double grey) = 0;
  virtual void Finish(const fs::path& path) = 0;
};

std::string Num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.4f", v);
  std::string s(b);
  while (!s.empty() && s.back() == '0') s.pop_back();
  if (!s.empty() && s.back() == '.') s.pop_back();
  return s == "-0" ? "0" : s;
}

std::string XmlEscape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<') o += "&lt;";
    else if (c == '>') o += "&gt;";
    else if (c == '&') o += "&amp;";
    else o += c;
  }
  return o;
}

constexpr double kCapToEm = 0.718;  // Helvetica's cap height in em

class SvgCanvas : public Canvas {
 public:
  SvgCanvas(double w, double h) : w_(w), h_(h) {}
  void Polygon(const std::vector<Eigen::Vector2d>& p, double g) override {
    body_ << "<path fill=\"" << Grey(g) << "\" d=\"" << Path(p) << "\"/>\n";
  }
  void Outline(const std::vector<Eigen::Vector2d>& p, double wmm, double g) override {
    body_ << "<path fill=\"none\" stroke=\"" << Grey(g) << "\" stroke-width=\"" << Num(wmm) << "\" d=\"" << Path(p) << "\"/>\n";
  }
  void Circle(const Eigen::Vector2d& c, double r, double wmm, double g) override {
    body_ << "<circle cx=\"" << Num(c.x()) << "\" cy=\"" << Num(h_ - c.y()) << "\" r=\"" << Num(r)
          << "\" fill=\"none\" stroke=\"" << Grey(g) << "\" stroke-width=\"" << Num(wmm) << "\"/>\n";
  }
  void Text(const std::string& s, const Eigen::Vector2d& c, double h, double rot, double g) override {
    const double deg = -rot * 180 / std::numbers::pi;
    // baseline half a cap height below the centre
    body_ << "<text transform=\"translate(" << Num(c.x()) << " " << Num(h_ - c.y()) << ") rotate(" << Num(deg)
          << ")\" x=\"0\" y=\"" << Num(h / 2) << "\" font-family=\"Helvetica, Arial, sans-serif\" font-size=\""
          << Num(h / kCapToEm) << "\" text-anchor=\"middle\" fill=\"" << Grey(g) << "\">" << XmlEscape(s) << "</text>\n";
  }
  void Finish(const fs::path& path) override {
    std::ostringstream o;
    o << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << Num(w_)
      << "mm\" height=\"" << Num(h_) << "mm\" viewBox=\"0 0 " << Num(w_) << " " << Num(h_)
      << "\" shape-rendering=\"crispEdges\">\n<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n"
      << body_.str() << "</svg>\n";
    util::WriteFileAtomic(path, o.str());  // whole or not at all; a failure is a WriteError (exit 5)
  }

 private:
  static std::string Grey(double g) {
    char b[8];
    const int v = static_cast<int>(std::lround(std::clamp(g, 0.0, 1.0) * 255));
    std::snprintf(b, sizeof b, "#%02x%02x%02x", v, v, v);
    return b;
  }
  std::string Path(const std::vector<Eigen::Vector2d>& p) const {
    std::string d;
    for (std::size_t i = 0; i < p.size(); ++i) d += (i ? " L" : "M") + Num(p[i].x()) + " " + Num(h_ - p[i].y());
    return d + " Z";
  }
  double w_, h_;
  std::ostringstream body_;
};

class PdfCanvas : public Canvas {
 public:
  PdfCanvas(double w, double h) : w_(w), h_(h) {}
  static constexpr double k = 72.0 / 25.4;  // points per mm
  void Polygon(const std::vector<Eigen::Vector2d>& p, double g) override {
    c_ << Num(g) << " g " << Path(p) << " f\n";
  }
  void Outline(const std::vector<Eigen::Vector2d>& p, double wmm, double g) override {
    c_ << Num(g) << " G " << Num(wmm * k) << " w " << Path(p) << " S\n";
  }
  void Circle(const Eigen::Vector2d& c, double r, double wmm, double g) override {
    const double m = 0.5522847498 * r;  // four cubic Beziers
    const double x = c.x(), y = c.y();
    auto P = [](double a, double b) { return Num(a * k) + " " + Num(b * k) + " "; };
    c_ << Num(g) << " G " << Num(wmm * k) << " w " << P(x + r, y) << "m " << P(x + r, y + m) << P(x + m, y + r)
       << P(x, y + r) << "c " << P(x - m, y + r) << P(x - r, y + m) << P(x - r, y) << "c " << P(x - r, y - m)
       << P(x - m, y - r) << P(x, y - r) << "c " << P(x + m, y - r) << P(x + r, y - m) << P(x + r, y) << "c S\n";
  }
  void Text(const std::string& s, const Eigen::Vector2d& c, double h, double rot, double g) override {
    const double size = h / kCapToEm * k;  // points
    double width_em = 0;
    for (char ch : s) width_em += Advance(ch);
    const double cr = std::cos(rot), sr = std::sin(rot);
    // Start of the baseline: centre minus half the width along the text direction, minus half the cap
    // height along its up direction.
    const double bx = c.x() * k - cr * width_em * size / 2 + sr * h * k / 2;
    const double by = c.y() * k - sr * width_em * size / 2 - cr * h * k / 2;
    std::string esc;
    for (char ch : s) {
      if (ch == '(' || ch == ')' || ch == '\\') esc += '\\';
      esc += ch;
    }
    c_ << Num(g) << " g BT /F1 " << Num(size) << " Tf " << Num(cr) << " " << Num(sr) << " " << Num(-sr) << " " << Num(cr)
       << " " << Num(bx) << " " << Num(by) << " Tm (" << esc << ") Tj ET\n";
  }
  void Finish(const fs::path& path) override {
    const std::string content = c_.str();
    std::vector<std::string> objs = {
        "<< /Type /Catalog /Pages 2 0 R >>",
        "<< /Type /Pages /Kids [3 0 R] /Count 1 >>",
        "<< /Type /Page /Parent 2 0 R /MediaBox [0 0 " + Num(w_ * k) + " " + Num(h_ * k) +
            "] /Contents 4 0 R /Resources << /Font << /F1 5 0 R >> >> >>",
        "<< /Length " + std::to_string(content.size()) + " >>\nstream\n" + content + "endstream",
        "<< /Type /Font /Subtype /Type1 /BaseFont /Helvetica /Encoding /WinAnsiEncoding >>",
    };
    std::string out = "%PDF-1.4\n%\xe2\xe3\xcf\xd3\n";
    std::vector<std::size_t> offsets;
    for (std::size_t i = 0; i < objs.size(); ++i) {
      offsets.push_back(out.size());
      out += std::to_string(i + 1) + " 0 obj\n" + objs[i] + "\nendobj\n";
    }
    const std::size_t xref = out.size();
    out += "xref\n0 " + std::to_string(objs.size() + 1) + "\n0000000000 65535 f \n";
    for (std::size_t off : offsets) {
      char b[24];
      std::snprintf(b, sizeof b, "%010zu 00000 n \n", off);
      out += b;
    }
    out += "trailer\n<< /Size " + std::to_string(objs.size() + 1) + " /Root 1 0 R >>\nstartxref\n" + std::to_string(xref) +
           "\n%%EOF\n";
    util::WriteFileAtomic(path, out);
  }

 private:
  // Helvetica advance widths (em) for the characters we print.
  static double Advance(char ch) {
    if (ch >= '0' && ch <= '9') return 0.556;
    if (ch == ' ') return 0.278;
    if (ch == '.' || ch == ',' || ch == ':' || ch == ';') return 0.278;
    if (ch == '-') return 0.333;
    if (ch == '(' || ch == ')') return 0.333;
    if (ch == '%') return 0.889;
    if (ch == 'm' || ch == 'w') return ch == 'm' ? 0.833 : 0.722;
    if (ch >= 'A' && ch <= 'Z') return 0.667;
    return 0.556;
  }
  std::string Path(const std::vector<Eigen::Vector2d>& p) const {
    std::string d;
    for (std::size_t i = 0; i < p.size(); ++i) d += Num(p[i].x() * k) + " " + Num(p[i].y() * k) + (i ? " l " : " m ");
    return d + "h";
  }
  double w_, h_;
  std::ostringstream c_;
};

class PngCanvas : public Canvas {
 public:
  PngCanvas(double w, double h, double dpi) : px_per_mm_(dpi / 25.4), dpi_(dpi) {
    const int W = static_cast<int>(std::ceil(w * px_per_mm_)), H = static_cast<int>(std::ceil(h * px_per_mm_));
    if (static_cast<double>(W) * H > 4e8)
      throw InputError("board drawing: " + std::to_string(W) + " x " + std::to_string(H) +
                       " pixels is too large for a PNG; lower --dpi or draw SVG/PDF");
    im_ = cv::Mat(H, W, CV_8UC1, cv::Scalar(255));
    h_ = h;
  }
  void Polygon(const std::vector<Eigen::Vector2d>& p, double g) override {
    std::vector<cv::Point> pts;
    for (const auto& q : p) pts.push_back(Px(q));
    cv::fillPoly(im_, std::vector<std::vector<cv::Point>>{pts}, cv::Scalar(Grey(g)), cv::LINE_8, kShift);
  }
  void Outline(const std::vector<Eigen::Vector2d>& p, double wmm, double g) override {
    std::vector<cv::Point> pts;
    for (const auto& q : p) pts.push_back(Px(q));
    cv::polylines(im_, std::vector<std::vector<cv::Point>>{pts}, true, cv::Scalar(Grey(g)),
                  std::max(1, static_cast<int>(std::lround(wmm * px_per_mm_))), cv::LINE_AA, kShift);
  }
  void Circle(const Eigen::Vector2d& c, double r, double wmm, double g) override {
    cv::circle(im_, Px(c), static_cast<int>(std::lround(r * px_per_mm_ * (1 << kShift))), cv::Scalar(Grey(g)),
               std::max(1, static_cast<int>(std::lround(wmm * px_per_mm_))), cv::LINE_AA, kShift);
  }
  void Text(const std::string& s, const Eigen::Vector2d& c, double h, double rot, double g) override {
    const int font = cv::FONT_HERSHEY_SIMPLEX;
    const double cap_px = h * px_per_mm_;
    const double scale = cap_px / 22.0;  // Hershey simplex: cap height ~22 units at scale 1
    const int thick = std::max(1, static_cast<int>(std::lround(cap_px / 8)));
    int base = 0;
    const cv::Size sz = cv::getTextSize(s, font, scale, thick, &base);
    const int pad = thick + 2;
    cv::Mat t(sz.height + 2 * pad, sz.width + 2 * pad, CV_8UC1, cv::Scalar(0));
    cv::putText(t, s, cv::Point(pad, pad + sz.height), font, scale, cv::Scalar(255), thick, cv::LINE_AA);
    // Map the text image's centre to c, rotated counter-clockwise (in page y-up) by rot.
    const cv::Point2d centre = Pxd(c);
    const double cr = std::cos(rot), sr = std::sin(rot);
    const double tx = t.cols / 2.0, ty = t.rows / 2.0;
    // image coords (y down): counter-clockwise on the page is clockwise-negative in image space.
    cv::Mat A = (cv::Mat_<double>(2, 3) << cr, sr, centre.x - cr * tx - sr * ty, -sr, cr, centre.y + sr * tx - cr * ty);
    cv::Mat cover;
    cv::warpAffine(t, cover, A, im_.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
    const double gv = Grey(g);
    for (int y = 0; y < im_.rows; ++y) {
      const uint8_t* a = cover.ptr<uint8_t>(y);
      uint8_t* o = im_.ptr<uint8_t>(y);
      for (int x = 0; x < im_.cols; ++x)
        if (a[x]) o[x] = static_cast<uint8_t>(std::lround(o[x] + (gv - o[x]) * a[x] / 255.0));
    }
  }
  void Finish(const fs::path& path) override {
    const int dpm = static_cast<int>(std::lround(dpi_ / 0.0254));
    (void)dpm;  // OpenCV 4.6 cannot write pHYs; the dpi is in the file name's caption
    util::WriteImage(path, im_);
  }

 private:
  static constexpr int kShift = 8;
  cv::Point Px(const Eigen::Vector2d& q) const {
    // Pixel (i, j) covers [i, i+1) mm-scaled, so the centre convention is irrelevant for fills: a
    // boundary at x mm lands at x * px_per_mm in continuous pixel coordinates (OpenCV's fillPoly
    // treats integer coordinates as pixel centres, hence the -0.5).
    return {static_cast<int>(std::lround((q.x() * px_per_mm_ - 0.5) * (1 << kShift))),
            static_cast<int>(std::lround(((h_ - q.y()) * px_per_mm_ - 0.5) * (1 << kShift)))};
  }
  cv::Point2d Pxd(const Eigen::Vector2d& q) const { return {q.x() * px_per_mm_ - 0.5, (h_ - q.y()) * px_per_mm_ - 0.5}; }
  static double Grey(double g) { return std::lround(std::clamp(g, 0.0, 1.0) * 255); }
  double px_per_mm_, dpi_, h_ = 0;
  cv::Mat im_;
};

// Black regions of a tag image as rectangles of cells (runs merged across rows).
struct CellRect {
  int u0, v0, u1, v1;  // [u0, u1) x [v0, v1)
};
std::vector<CellRect> BlackRects(const TagBitmap& b) {
  std::vector<CellRect> open, done;
  for (int v = 0; v < b.width; ++v) {
    std::vector<CellRect> runs;
    for (int u = 0; u < b.width;) {
      if (b.at(u, v) != 0) {
        ++u;
        continue;
      }
      int e = u;
      while (e < b.width && b.at(e, v) == 0) ++e;
      runs.push_back({u, v, e, v + 1});
      u = e;
    }
    std::vector<CellRect> next;
    for (auto& r : runs) {
      bool merged = false;
      for (auto& o : open)
        if (o.u0 == r.u0 && o.u1 == r.u1 && o.v1 == v) {
          o.v1 = v + 1;
          next.push_back(o);
          o.u0 = -1;
          merged = true;
          break;
        }
      if (!merged) next.push_back(r);
    }
    for (auto& o : open)
      if (o.u0 >= 0) done.push_back(o);
    open = next;
  }
  done.insert(done.end(), open.begin(), open.end());
  return done;
}

std::string Mm(double m) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f mm", m * 1000);
  return b;
}

}  // namespace

void BoardDrawOptions::Check() const {
  if (!(dpi >= 50 && dpi <= 2400)) throw InputError("board drawing: dpi must be in 50..2400, got " + std::to_string(dpi));
}

DrawingFormat DrawingFormatFromPath(const fs::path& path) {
  std::string ext = path.extension().string();
  for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".svg") return DrawingFormat::kSvg;
  if (ext == ".pdf") return DrawingFormat::kPdf;
  if (ext == ".png") return DrawingFormat::kPng;
  throw InputError(path.string() + ": unknown drawing format '" + ext + "' (use .svg, .pdf or .png)");
}

void DrawBoard(const BoardLayout& layout, int index, const fs::path& path, const BoardDrawOptions& options) {
  layout.Check();
  options.Check();
  if (index < 0 || index >= static_cast<int>(layout.boards.size()))
    throw InputError("board drawing: no board " + std::to_string(index) + " (the layout has " +
                     std::to_string(layout.boards.size()) + ")");
  const Board& B = layout.boards[index];
  const TagFamilyInfo& fam = layout.Family();
  // Sheet extent in board-frame mm.
  Eigen::AlignedBox2d sheet;
  if (B.kind == BoardKind::kGrid) {
    sheet = B.GridSheet();
  } else {
    const double r = B.RingSheetRadii().y();
    sheet = Eigen::AlignedBox2d(Eigen::Vector2d(-r, -r), Eigen::Vector2d(r, r));
  }
  const double pad = 8.0;                              // mm of paper around the sheet
  const double caption = options.scale_bar ? 26.0 : 0; // mm below the sheet
  const Eigen::Vector2d smin = sheet.min() * 1000, smax = sheet.max() * 1000;
  const double W = std::max(smax.x() - smin.x() + 2 * pad, options.scale_bar ? 130.0 : 0.0);
  const double H = smax.y() - smin.y() + 2 * pad + caption;
  const double ox = (W - (smax.x() - smin.x())) / 2 - smin.x();  // page = board mm + offset
  const double oy = pad + caption - smin.y();
  auto P = [&](const Eigen::Vector2d& b_m) { return Eigen::Vector2d(b_m.x() * 1000 + ox, b_m.y() * 1000 + oy); };

  std::unique_ptr<Canvas> cv;
  switch (DrawingFormatFromPath(path)) {
    case DrawingFormat::kSvg: cv = std::make_unique<SvgCanvas>(W, H); break;
    case DrawingFormat::kPdf: cv = std::make_unique<PdfCanvas>(W, H); break;
    case DrawingFormat::kPng: cv = std::make_unique<PngCanvas>(W, H, options.dpi); break;
  }
  // Cut line: the sheet's edge.
  const double cut_grey = 0.7, cut_w = 0.2;
  if (B.kind == BoardKind::kGrid) {
    const auto s = B.GridSheet();
    cv->Outline({P(s.corner(Eigen::AlignedBox2d::BottomLeft)), P(s.corner(Eigen::AlignedBox2d::BottomRight)),
                 P(s.corner(Eigen::AlignedBox2d::TopRight)), P(s.corner(Eigen::AlignedBox2d::TopLeft))},
                cut_w, cut_grey);
  } else {
    const auto r = B.RingSheetRadii();
    cv->Circle(P({0, 0}), r.y() * 1000, cut_w, cut_grey);
    if (r.x() > 0) cv->Circle(P({0, 0}), r.x() * 1000, cut_w, cut_grey);
    // centre mark for placing the ring on the turntable axis
    cv->Outline({P({-0.005, 0}), P({0.005, 0})}, cut_w, cut_grey);
    cv->Outline({P({0, -0.005}), P({0, 0.005})}, cut_w, cut_grey);
  }
  for (const BoardTag& t : B.Tags(fam)) {
    const TagBitmap bm = MakeTagBitmap(layout.family, t.id);
    for (const CellRect& r : BlackRects(bm))
      cv->Polygon({P(t.FromTagImage(r.u0, r.v1)), P(t.FromTagImage(r.u1, r.v1)), P(t.FromTagImage(r.u1, r.v0)),
                   P(t.FromTagImage(r.u0, r.v0))},
                  0.0);
  }
  for (const BoardLabel& l : B.Labels(fam)) cv->Text(l.text, P(l.centre_m), l.height_m * 1000, l.rotation_rad, 0.45);
  if (options.scale_bar) {
    const double x0 = W / 2 - 50, y0 = pad + 12;
    cv->Polygon({{x0, y0}, {x0 + 100, y0}, {x0 + 100, y0 + 0.5}, {x0, y0 + 0.5}}, 0.0);
    for (int i = 0; i <= 10; ++i) {
      const double x = x0 + 10 * i, len = (i % 5 == 0) ? 4.0 : 2.5;
      cv->Polygon({{x - 0.15, y0}, {x + 0.15, y0}, {x + 0.15, y0 + len}, {x - 0.15, y0 + len}}, 0.0);
    }
    cv->Text("0", {x0, y0 + 6.5}, 2.2, 0, 0.0);
    cv->Text("50", {x0 + 50, y0 + 6.5}, 2.2, 0, 0.0);
    cv->Text("100 mm", {x0 + 100, y0 + 6.5}, 2.2, 0, 0.0);
    const auto ids = B.Ids();
    const std::string cap1 = "ngarig board " + B.name + ": " + fam.name + ", tag size " + Mm(B.tag_size_m) +
                             " (detected square), ids " + std::to_string(ids.front()) + "-" + std::to_string(ids.back());
    cv->Text(cap1, {W / 2, pad + 5.5}, 2.2, 0, 0.0);
    cv->Text("PRINT AT 100% (NO SCALING); CHECK THE 100 mm BAR; CUT ON THE GREY LINE", {W / 2, pad + 1.5}, 1.8, 0, 0.3);
  }
  cv->Finish(path);
}

}  // namespace ngarig::calib
