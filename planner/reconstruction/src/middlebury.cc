#include "ngarig/planner/middlebury.h"

#include <charconv>
#include <cmath>
#include <fstream>
#include <set>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "ngarig/planner/reconstruction_options.h"
#include "ngarig/util/image_read.h"

namespace ngarig::planner {
namespace {

[[noreturn]] void Fail(const std::string& name, int line, const std::string& what) {
  throw InputError(name + ":" + std::to_string(line) + ": " + what);
}

std::vector<std::string> Tokens(const std::string& line) {
  std::istringstream s(line);
  std::vector<std::string> out;
  std::string t;
  while (s >> t) out.push_back(t);
  return out;
}

double Number(const std::string& tok, const std::string& name, int line, const char* field) {
  double v = 0;
  const char* b = tok.data();
  const char* e = tok.data() + tok.size();
  auto [p, ec] = std::from_chars(b, e, v);
  if (ec != std::errc() || p != e || !std::isfinite(v))
    Fail(name, line, std::string("field ") + field + " is not a number: '" + tok + "'");
  return v;
}

}  // namespace

std::vector<CalibratedView> ParseMiddleburyPar(const std::string& text, const std::string& name,
                                               const MiddleburyOptions& options) {
  static const char* kFields[21] = {"k11", "k12", "k13", "k21", "k22", "k23", "k31", "k32", "k33", "r11", "r12",
                                    "r13", "r21", "r22", "r23", "r31", "r32", "r33", "t1",  "t2",  "t3"};
  std::istringstream in(text);
  std::string line;
  int ln = 0;
  long expected = -1;
  std::vector<CalibratedView> views;
  while (std::getline(in, line)) {
    ++ln;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const auto tok = Tokens(line);
    if (tok.empty()) continue;
    if (expected < 0) {
      if (tok.size() != 1) Fail(name, ln, "the first line must hold the number of images");
      const double n = Number(tok[0], name, ln, "count");
      if (n < 1 || n != std::floor(n) || n > 100000) Fail(name, ln, "the image count must be a positive integer");
      expected = static_cast<long>(n);
      continue;
    }
    if (tok.size() != 22)
      Fail(name, ln, "expected 'imgname k11..k33 r11..r33 t1 t2 t3' (22 fields), got " + std::to_string(tok.size()));
    double v[21];
    for (int i = 0; i < 21; ++i) v[i] = Number(tok[static_cast<std::size_t>(i) + 1], name, ln, kFields[i]);
    Eigen::Matrix3d K, R;
    K << v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8];
    R << v[9], v[10], v[11], v[12], v[13], v[14], v[15], v[16], v[17];
    const Eigen::Vector3d t(v[18], v[19], v[20]);
    if (std::abs(K(1, 0)) > 1e-9 || std::abs(K(2, 0)) > 1e-9 || std::abs(K(2, 1)) > 1e-9 || std::abs(K(2, 2) - 1) > 1e-9)
      Fail(name, ln, "K must be upper triangular with k33 = 1");
    if (std::abs(K(0, 1)) > 1e-6 * std::abs(K(0, 0)))
      Fail(name, ln, "K has skew (k12 = " + tok[2] + "); ngarig's camera model has none");
    if ((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-4 || R.determinant() < 0)
      Fail(name, ln, "R is not a rotation (R R^T != I or det < 0)");
    CalibratedView view;
    view.source = tok[0];
    view.name = tok[0];
    if (const auto dot = view.name.rfind('.'); dot != std::string::npos && dot > 0) view.name.resize(dot);
    view.camera.fx_px = K(0, 0);
    view.camera.fy_px = K(1, 1);
    view.camera.cx_px = K(0, 2) + options.pixel_offset_px;
    view.camera.cy_px = K(1, 2) + options.pixel_offset_px;
    view.camera.width_px = 640;  // the data sets' size; LoadMiddlebury takes it from the image
    view.camera.height_px = 480;
    view.table_from_camera = FromCameraFromWorld(R, t);
    views.push_back(std::move(view));
  }
  if (expected < 0) Fail(name, ln, "empty file: expected the number of images on the first line");
  if (static_cast<long>(views.size()) != expected)
    Fail(name, ln, "the first line announces " + std::to_string(expected) + " images but " +
                       std::to_string(views.size()) + " follow");
  return views;
}

std::vector<CalibratedView> LoadMiddlebury(const std::filesystem::path& par_file, const MiddleburyOptions& options) {
  std::error_code ec;
  if (!std::filesystem::exists(par_file, ec))
    throw InputError(par_file.string() + ": no such Middlebury par file (check the path)");
  if (std::filesystem::is_directory(par_file, ec))
    throw InputError(par_file.string() + ": is a folder; give the *_par.txt file inside it");
  std::ifstream in(par_file);
  if (!in) throw InputError(par_file.string() + ": cannot open the Middlebury par file (check the path)");
  std::ostringstream s;
  s << in.rdbuf();
  auto views = ParseMiddleburyPar(s.str(), par_file.string(), options);
  const auto dir = par_file.parent_path();
  for (auto& v : views) {
    const auto file = dir / v.source;
    v.source = file.string();
    if (!options.load_images) continue;
    cv::Mat img = util::ReadImage(file.string(), cv::IMREAD_COLOR);
    if (img.empty()) throw InputError(file.string() + ": cannot read the image named in " + par_file.string());
    v.image = img;
    v.camera.width_px = img.cols;
    v.camera.height_px = img.rows;
  }
  return views;
}

std::optional<Eigen::AlignedBox3d> ParseMiddleburyBoundingBox(const std::string& text) {
  std::size_t pos = text.find("bounding box");
  if (pos == std::string::npos) return std::nullopt;
  // The first two parenthesised groups after the phrase that hold three numbers ("(tight)" does not).
  std::vector<Eigen::Vector3d> corners;
  while (corners.size() < 2) {
    const auto open = text.find('(', pos);
    if (open == std::string::npos) return std::nullopt;
    const auto close = text.find(')', open);
    if (close == std::string::npos) return std::nullopt;
    std::istringstream in(text.substr(open + 1, close - open - 1));
    double x, y, z;
    std::string rest;
    if (in >> x >> y >> z && !(in >> rest)) corners.emplace_back(x, y, z);
    pos = close + 1;
  }
  const Eigen::AlignedBox3d box(corners[0].cwiseMin(corners[1]), corners[0].cwiseMax(corners[1]));
  if (!box.sizes().allFinite() || !(box.sizes().array() > 0).all()) return std::nullopt;
  return box;
}

std::optional<Eigen::AlignedBox3d> ReadMiddleburyBoundingBox(const std::filesystem::path& par_file) {
  std::ifstream in(par_file.parent_path() / "README.txt");
  if (!in) return std::nullopt;
  std::stringstream text;
  text << in.rdbuf();
  return ParseMiddleburyBoundingBox(text.str());
}

MiddleburySet LoadMiddleburySet(const std::filesystem::path& par_file, bool all_views, bool use_readme_box,
                                double pad_m) {
  namespace fs = std::filesystem;
  MiddleburySet set;
  set.views = LoadMiddlebury(par_file);
  // The folder of the par file, also when it was named without one ("dinoSR_par.txt" run in its folder).
  const fs::path dir = fs::absolute(par_file).parent_path();
  if (!all_views) {
    std::error_code ec;
    for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
      const std::string name = it->path().filename().string();
      if (name.find("good_silhouette_images") == std::string::npos) continue;
      std::ifstream in(it->path());
      if (!in) throw InputError(it->path().string() + ": cannot read the list of good silhouettes");
      std::set<std::string> good;
      for (std::string w; in >> w;) good.insert(fs::path(w).stem().string());
      std::vector<CalibratedView> kept;
      for (auto& v : set.views)
        if (good.count(v.name)) kept.push_back(std::move(v));
        else set.left_out.push_back(v.name);
      if (kept.empty())
        throw InputError(it->path().string() + ": names none of the par file's images (give --all-views to use them all)");
      set.views = std::move(kept);
      set.good_list = it->path().string();
      break;
    }
  }
  if (use_readme_box)
    if (const auto box = ReadMiddleburyBoundingBox(dir / par_file.filename()))
      set.region = Eigen::AlignedBox3d(box->min() - Eigen::Vector3d::Constant(pad_m),
                                       box->max() + Eigen::Vector3d::Constant(pad_m));
  return set;
}

}  // namespace ngarig::planner
