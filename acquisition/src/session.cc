#include "ngarig/acquisition/session.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <sstream>

#include "ngarig/acquisition/errors.h"
#include "ngarig/util/image_read.h"

namespace ngarig::acq {

namespace fs = std::filesystem;
using nlohmann::json;

const char* PassName(Pass p) { return p == Pass::kBackground ? "background" : "object"; }
const char* ViewStatusName(ViewStatus s) { return s == ViewStatus::kOk ? "ok" : "failed"; }
const char* SessionStatusName(SessionStatus s) {
  switch (s) {
    case SessionStatus::kInProgress: return "in_progress";
    case SessionStatus::kComplete: return "complete";
    case SessionStatus::kIncomplete: return "incomplete";
  }
  return "?";
}

std::string ViewFileName(Pass pass, int index) {
  return fmt::format("{}/view_{:03d}.png", pass == Pass::kBackground ? "background" : "frames", index);
}
std::string ViewMetaFileName(Pass pass, int index) {
  return fmt::format("{}/view_{:03d}.json", pass == Pass::kBackground ? "background" : "frames", index);
}

const ViewRecord* Session::Find(Pass pass, int index) const {
  const auto& list = pass == Pass::kBackground ? background : views;
  for (const auto& v : list)
    if (v.index == index) return &v;
  return nullptr;
}

int Session::GoodViews(Pass pass) const {
  const auto& list = pass == Pass::kBackground ? background : views;
  return static_cast<int>(std::count_if(list.begin(), list.end(), [](const ViewRecord& v) { return v.status == ViewStatus::kOk; }));
}

// ---------------------------------------------------------------------------------------------------------
// Path confinement

namespace {

[[noreturn]] void Bad(std::string_view field, const std::string& what) {
  throw InputError(fmt::format("session.json: {}: {}", field, what));
}

bool IsWithin(const fs::path& base, const fs::path& p) {
  auto b = base.begin(), pe = p.begin();
  for (; b != base.end(); ++b, ++pe) {
    if (pe == p.end() || *b != *pe) return false;
  }
  return true;
}

}  // namespace

fs::path ConfinedPath(const fs::path& dir, std::string_view relative, std::string_view field) {
  if (relative.empty()) Bad(field, "empty path");
  if (relative.size() > 1024) Bad(field, "path longer than 1024 characters");
  if (relative.find('\0') != std::string_view::npos) Bad(field, "path contains a NUL character");
  if (relative.find('\\') != std::string_view::npos) Bad(field, "path contains a backslash (use '/')");
  const fs::path rel{std::string(relative)};
  if (rel.is_absolute() || rel.has_root_directory() || rel.has_root_name())
    Bad(field, fmt::format("'{}' is absolute; paths must be relative to the session folder", relative));
  for (const auto& c : rel) {
    if (c == "..") Bad(field, fmt::format("'{}' contains '..'; paths must stay inside the session folder", relative));
  }
  std::error_code ec;
  fs::path base = fs::weakly_canonical(dir, ec);
  if (ec) Bad(field, fmt::format("cannot resolve the session folder {}: {}", dir.string(), ec.message()));
  // Walk the components, resolving each symlink that exists: it must lead to something inside the folder.
  fs::path cur = base;
  bool walking = true;
  for (const auto& c : rel) {
    if (c == "." || c.empty()) continue;
    cur /= c;
    if (!walking) continue;
    const fs::file_status st = fs::symlink_status(cur, ec);
    if (ec || st.type() == fs::file_type::not_found) {
      walking = false;  // the rest does not exist yet: nothing to resolve
      ec.clear();
      continue;
    }
    if (st.type() == fs::file_type::symlink) {
      fs::path target = fs::canonical(cur, ec);
      if (ec)
        Bad(field, fmt::format("'{}' goes through a symlink that leads nowhere ({})", relative, ec.message()));
      if (!IsWithin(base, target))
        Bad(field, fmt::format("'{}' leads out of the session folder through a symlink (to {})", relative,
                               target.string()));
      cur = target;
    }
  }
  if (!IsWithin(base, fs::weakly_canonical(cur, ec)) || ec)
    Bad(field, fmt::format("'{}' leads out of the session folder", relative));
  return base / rel;
}

// ---------------------------------------------------------------------------------------------------------
// Serialization

namespace {

json PoseJson(const Pose& p) { return {{"R", p.R}, {"t", p.t}}; }

json ViewJson(const ViewRecord& v) {
  json j;
  j["index"] = v.index;
  j["status"] = ViewStatusName(v.status);
  if (!v.file.empty()) j["file"] = v.file;
  if (!v.meta_file.empty()) j["meta_file"] = v.meta_file;
  if (!v.error.empty()) j["error"] = v.error;
  if (v.commanded_deg) j["commanded_deg"] = *v.commanded_deg;
  if (v.reported_deg) j["reported_deg"] = *v.reported_deg;
  if (v.width_px) j["width_px"] = v.width_px;
  if (v.height_px) j["height_px"] = v.height_px;
  if (v.t_move_ns) j["t_move_ns"] = *v.t_move_ns;
  if (v.t_reached_ns) j["t_reached_ns"] = *v.t_reached_ns;
  if (v.t_settled_ns) j["t_settled_ns"] = *v.t_settled_ns;
  if (v.t_capture_ns) j["t_capture_ns"] = *v.t_capture_ns;
  if (!v.captured_utc.empty()) j["captured_utc"] = v.captured_utc;
  j["run"] = v.run;
  j["attempts"] = v.attempts;
  if (v.sharpness) j["sharpness"] = *v.sharpness;
  if (v.camera) {
    json c;
    c["K"] = v.camera->K;
    c["distortion"] = v.camera->distortion;
    if (v.camera->table_from_camera) c["table_from_camera"] = PoseJson(*v.camera->table_from_camera);
    j["camera"] = c;
  }
  return j;
}

json CameraJson(const CameraSettings& c) {
  json j;
  j["backend"] = c.backend;
  if (!c.device.empty()) j["device"] = c.device;
  j["width_px"] = c.width_px;
  j["height_px"] = c.height_px;
  if (!c.fourcc.empty()) j["fourcc"] = c.fourcc;
  if (c.fps) j["fps"] = *c.fps;
  if (c.exposure) j["exposure"] = *c.exposure;
  if (c.gain) j["gain"] = *c.gain;
  if (c.white_balance_k) j["white_balance_k"] = *c.white_balance_k;
  j["exposure_locked"] = c.exposure_locked;
  j["white_balance_locked"] = c.white_balance_locked;
  if (!c.warnings.empty()) j["warnings"] = c.warnings;
  return j;
}

}  // namespace

std::string SerializeSession(const Session& s) {
  json j;
  j["format"] = kSessionFormatName;
  j["version"] = s.version;
  if (!s.producer.empty()) j["producer"] = s.producer;
  if (!s.created_utc.empty()) j["created_utc"] = s.created_utc;
  j["status"] = SessionStatusName(s.status);
  if (!s.incomplete_reason.empty()) j["incomplete_reason"] = s.incomplete_reason;
  j["runs"] = s.runs;
  json rig;
  rig["kind"] = s.rig.kind;
  if (!s.rig.can_iface.empty()) rig["can_iface"] = s.rig.can_iface;
  if (!s.rig.drive.empty()) rig["drive"] = s.rig.drive;
  rig["steps"] = s.rig.steps;
  rig["step_deg"] = s.rig.step_deg;
  rig["extra_settle_ms"] = s.rig.extra_settle_ms;
  rig["flush_frames"] = s.rig.flush_frames;
  rig["capture_retries"] = s.rig.capture_retries;
  rig["background_pass"] = s.rig.background_pass;
  rig["homing"] = s.rig.homing;
  rig["zero_offset_deg"] = s.rig.zero_offset_deg;
  if (s.rig.last_drive_deg) rig["last_drive_deg"] = *s.rig.last_drive_deg;
  if (s.rig.position_lost) rig["position_lost"] = true;
  j["rig"] = rig;
  j["camera"] = CameraJson(s.camera);
  j["views"] = json::array();
  for (const auto& v : s.views) j["views"].push_back(ViewJson(v));
  j["background"] = json::array();
  for (const auto& v : s.background) j["background"].push_back(ViewJson(v));
  if (!s.can_log.empty()) j["can_log"] = s.can_log;
  if (!s.products.empty()) j["products"] = s.products;
  for (const auto& [k, text] : s.extensions) {
    if (k.rfind("x_", 0) != 0) continue;  // only extension keys: anything else would make the file invalid
    json v = json::parse(text, nullptr, /*allow_exceptions=*/false);
    j[k] = v.is_discarded() ? json(text) : v;  // text that is not JSON is kept as a string
  }
  return j.dump(2) + "\n";
}

std::string SerializeFrameMetadata(const ViewRecord& view, const CameraSettings& camera) {
  json j = ViewJson(view);
  j["format"] = "ngarig-frame";
  j["version"] = kSessionFormatVersion;
  j["pass"] = PassName(view.pass);
  j["camera_settings"] = CameraJson(camera);
  return j.dump(2) + "\n";
}

void SaveSession(const Session& session, const fs::path& dir, FileSystem& fs) {
  fs.WriteFileAtomic(dir / kSessionFileName, SerializeSession(session));
}

// ---------------------------------------------------------------------------------------------------------
// The strict loader

namespace {

const char* TypeName(const json& j) {
  switch (j.type()) {
    case json::value_t::null: return "null";
    case json::value_t::boolean: return "a boolean";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned: return "an integer";
    case json::value_t::number_float: return "a number";
    case json::value_t::string: return "a string";
    case json::value_t::array: return "an array";
    case json::value_t::object: return "an object";
    default: return "something else";
  }
}

// A view of one JSON object with the field path for messages, and the set of keys it allows.
class Obj {
 public:
  Obj(const json& j, std::string path, std::initializer_list<const char*> allowed) : j_(j), path_(std::move(path)) {
    if (!j.is_object()) Bad(path_.empty() ? "(top level)" : path_, std::string("expected an object, got ") + TypeName(j));
    for (const auto& [key, value] : j.items()) {
      (void)value;
      bool ok = key.rfind("x_", 0) == 0;  // extensions are allowed anywhere
      for (const char* a : allowed) ok = ok || key == a;
      if (!ok) Bad(Field(key), "unknown field (a typo? extensions must start with 'x_')");
    }
  }
  std::string Field(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }
  bool Has(const char* key) const { return j_.contains(key) && !j_.at(key).is_null(); }
  const json& At(const char* key) const {
    if (!Has(key)) Bad(Field(key), "required field is missing");
    return j_.at(key);
  }
  std::string Str(const char* key, size_t max_len = 4096) const {
    const json& v = At(key);
    if (!v.is_string()) Bad(Field(key), std::string("expected a string, got ") + TypeName(v));
    const auto& s = v.get_ref<const std::string&>();
    if (s.size() > max_len) Bad(Field(key), fmt::format("longer than {} characters", max_len));
    return s;
  }
  std::string Str(const char* key, const std::string& dflt) const { return Has(key) ? Str(key) : dflt; }
  int64_t Int(const char* key, int64_t lo, int64_t hi) const {
    const json& v = At(key);
    if (!v.is_number_integer()) Bad(Field(key), std::string("expected an integer, got ") + TypeName(v));
    int64_t x;
    if (v.is_number_unsigned()) {
      const uint64_t u = v.get<uint64_t>();
      if (u > static_cast<uint64_t>(hi)) Bad(Field(key), fmt::format("{} is out of range {}..{}", u, lo, hi));
      x = static_cast<int64_t>(u);
    } else {
      x = v.get<int64_t>();
    }
    if (x < lo || x > hi) Bad(Field(key), fmt::format("{} is out of range {}..{}", x, lo, hi));
    return x;
  }
  int64_t Int(const char* key, int64_t lo, int64_t hi, int64_t dflt) const { return Has(key) ? Int(key, lo, hi) : dflt; }
  double Num(const char* key, double lo, double hi) const {
    const json& v = At(key);
    if (!v.is_number()) Bad(Field(key), std::string("expected a number, got ") + TypeName(v));
    const double x = v.get<double>();
    if (!std::isfinite(x) || x < lo || x > hi) Bad(Field(key), fmt::format("{} is out of range [{}, {}]", x, lo, hi));
    return x;
  }
  double Num(const char* key, double lo, double hi, double dflt) const { return Has(key) ? Num(key, lo, hi) : dflt; }
  std::optional<double> OptNum(const char* key, double lo, double hi) const {
    return Has(key) ? std::optional<double>(Num(key, lo, hi)) : std::nullopt;
  }
  bool Bool(const char* key, bool dflt) const {
    if (!Has(key)) return dflt;
    const json& v = j_.at(key);
    if (!v.is_boolean()) Bad(Field(key), std::string("expected true or false, got ") + TypeName(v));
    return v.get<bool>();
  }
  // A fixed-length array of finite numbers.
  template <size_t N>
  std::array<double, N> Numbers(const char* key) const {
    const json& v = At(key);
    if (!v.is_array() || v.size() != N) Bad(Field(key), fmt::format("expected an array of {} numbers", N));
    std::array<double, N> out{};
    for (size_t i = 0; i < N; ++i) {
      if (!v[i].is_number() || !std::isfinite(v[i].get<double>()))
        Bad(fmt::format("{}[{}]", Field(key), i), "expected a finite number");
      out[i] = v[i].get<double>();
    }
    return out;
  }
  const json& j() const { return j_; }
  const std::string& path() const { return path_; }

 private:
  const json& j_;
  std::string path_;
};

// Rejects nesting deeper than `max_depth` before parsing (the parser itself has no depth limit).
void CheckDepth(std::string_view text, int max_depth) {
  int depth = 0;
  bool in_string = false, escaped = false;
  for (char c : text) {
    if (in_string) {
      if (escaped) escaped = false;
      else if (c == '\\') escaped = true;
      else if (c == '"') in_string = false;
      continue;
    }
    if (c == '"') in_string = true;
    else if (c == '[' || c == '{') {
      if (++depth > max_depth) throw InputError(fmt::format("session.json: nested deeper than {} levels", max_depth));
    } else if (c == ']' || c == '}') --depth;
  }
}

Pose ParsePose(const Obj& parent, const char* key) {
  const Obj o(parent.At(key), parent.Field(key), {"R", "t"});
  Pose p;
  p.R = o.Numbers<9>("R");
  p.t = o.Numbers<3>("t");
  for (double x : p.t)
    if (std::abs(x) > 1e3) Bad(o.Field("t"), "translation beyond 1 km (metres expected)");
  // R must be a rotation: R R^T = I, det = +1.
  const auto& R = p.R;
  double err = 0;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) {
      double d = 0;
      for (int k = 0; k < 3; ++k) d += R[3 * a + k] * R[3 * b + k];
      err = std::max(err, std::abs(d - (a == b ? 1.0 : 0.0)));
    }
  const double det = R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6]) +
                     R[2] * (R[3] * R[7] - R[4] * R[6]);
  if (err > 1e-4 || det < 0)
    Bad(o.Field("R"), fmt::format("not a rotation matrix (|R R^T - I| = {:.2g}, det = {:.4g})", err, det));
  return p;
}

ViewCamera ParseViewCamera(const Obj& parent, const char* key, int width, int height) {
  const Obj o(parent.At(key), parent.Field(key), {"K", "distortion", "table_from_camera"});
  ViewCamera c;
  c.K = o.Numbers<9>("K");
  const auto& K = c.K;
  if (!(K[0] > 0) || !(K[4] > 0)) Bad(o.Field("K"), "focal lengths K[0] and K[4] must be positive (pixels)");
  if (K[3] != 0 || K[6] != 0 || K[7] != 0 || std::abs(K[8] - 1) > 1e-9)
    Bad(o.Field("K"), "expected [fx s cx, 0 fy cy, 0 0 1]");
  if (K[2] < -0.5 * width || K[2] > 1.5 * width || K[5] < -0.5 * height || K[5] > 1.5 * height)
    Bad(o.Field("K"), fmt::format("principal point ({}, {}) is far outside the {}x{} image", K[2], K[5], width, height));
  if (o.Has("distortion")) {
    const json& d = o.At("distortion");
    if (!d.is_array()) Bad(o.Field("distortion"), std::string("expected an array, got ") + TypeName(d));
    const size_t n = d.size();
    if (n != 0 && n != 4 && n != 5 && n != 8 && n != 12 && n != 14)
      Bad(o.Field("distortion"), fmt::format("{} coefficients; OpenCV takes 4, 5, 8, 12 or 14", n));
    for (size_t i = 0; i < n; ++i) {
      if (!d[i].is_number() || !std::isfinite(d[i].get<double>()))
        Bad(fmt::format("{}[{}]", o.Field("distortion"), i), "expected a finite number");
      c.distortion.push_back(d[i].get<double>());
    }
  }
  if (o.Has("table_from_camera")) c.table_from_camera = ParsePose(o, "table_from_camera");
  return c;
}

bool IsImageName(const std::string& f) {
  std::string ext = fs::path(f).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".ppm" || ext == ".pgm" || ext == ".bmp" ||
         ext == ".tif" || ext == ".tiff";
}

void CheckRegularFile(const fs::path& p, const std::string& field, const std::string& rel) {
  std::error_code ec;
  const auto st = fs::status(p, ec);
  if (ec || st.type() == fs::file_type::not_found) Bad(field, fmt::format("'{}' does not exist in the session folder", rel));
  if (st.type() != fs::file_type::regular) Bad(field, fmt::format("'{}' is not a regular file", rel));
}

ViewRecord ParseView(const json& jv, const std::string& path, Pass pass, const Session& s, const fs::path& dir,
                     const SessionLoadOptions& opt) {
  const Obj o(jv, path,
              {"index", "status", "file", "meta_file", "error", "commanded_deg", "reported_deg", "width_px",
               "height_px", "t_move_ns", "t_reached_ns", "t_settled_ns", "t_capture_ns", "captured_utc", "run",
               "attempts", "sharpness", "camera"});
  ViewRecord v;
  v.pass = pass;
  v.index = static_cast<int>(o.Int("index", 0, s.rig.steps - 1));
  const std::string status = o.Str("status");
  if (status == "ok") v.status = ViewStatus::kOk;
  else if (status == "failed") v.status = ViewStatus::kFailed;
  else Bad(o.Field("status"), "expected 'ok' or 'failed', got '" + status + "'");
  constexpr int64_t kMaxNs = int64_t{1} << 62;
  if (v.status == ViewStatus::kOk || o.Has("file")) {
    v.file = o.Str("file", 1024);
    if (!IsImageName(v.file)) Bad(o.Field("file"), "'" + v.file + "' is not an image (png, jpg, ppm, pgm, bmp, tif)");
    const fs::path full = ConfinedPath(dir, v.file, o.Field("file"));
    if (opt.check_files && v.status == ViewStatus::kOk) CheckRegularFile(full, o.Field("file"), v.file);
  }
  if (o.Has("meta_file")) {
    v.meta_file = o.Str("meta_file", 1024);
    ConfinedPath(dir, v.meta_file, o.Field("meta_file"));
  }
  v.error = o.Str("error", std::string());
  if (v.status == ViewStatus::kFailed && v.error.empty()) Bad(o.Field("error"), "a failed view must say why");
  const bool external = s.rig.kind == "external";
  if (!external || o.Has("commanded_deg")) v.commanded_deg = o.Num("commanded_deg", -3600, 3600);
  v.reported_deg = o.OptNum("reported_deg", -1e6, 1e6);
  if (v.status == ViewStatus::kOk || o.Has("width_px")) {
    v.width_px = static_cast<int>(o.Int("width_px", 1, 100000));
    v.height_px = static_cast<int>(o.Int("height_px", 1, 100000));
    if (v.width_px != s.camera.width_px || v.height_px != s.camera.height_px)
      Bad(o.Field("width_px"), fmt::format("the view is {}x{} px but camera is {}x{}", v.width_px, v.height_px,
                                           s.camera.width_px, s.camera.height_px));
  }
  if (o.Has("t_move_ns")) v.t_move_ns = o.Int("t_move_ns", -kMaxNs, kMaxNs);
  if (o.Has("t_reached_ns")) v.t_reached_ns = o.Int("t_reached_ns", -kMaxNs, kMaxNs);
  if (o.Has("t_settled_ns")) v.t_settled_ns = o.Int("t_settled_ns", -kMaxNs, kMaxNs);
  if (o.Has("t_capture_ns")) v.t_capture_ns = o.Int("t_capture_ns", -kMaxNs, kMaxNs);
  v.captured_utc = o.Str("captured_utc", std::string());
  v.run = static_cast<int>(o.Int("run", 0, 100000, 0));
  v.attempts = static_cast<int>(o.Int("attempts", 0, 1000, 1));
  v.sharpness = o.OptNum("sharpness", 0, 1e12);
  if (o.Has("camera")) v.camera = ParseViewCamera(o, "camera", s.camera.width_px, s.camera.height_px);
  if (opt.decode_images && v.status == ViewStatus::kOk) {
    const cv::Mat img = util::ReadImage(ConfinedPath(dir, v.file, o.Field("file")).string(), cv::IMREAD_UNCHANGED);
    if (img.empty()) Bad(o.Field("file"), "'" + v.file + "' cannot be decoded as an image");
    if (img.depth() != CV_8U || (img.channels() != 1 && img.channels() != 3))
      Bad(o.Field("file"), fmt::format("'{}' is not an 8-bit gray or BGR image (depth {}, {} channels)", v.file,
                                       img.depth(), img.channels()));
    if (img.cols != v.width_px || img.rows != v.height_px)
      Bad(o.Field("file"), fmt::format("'{}' is {}x{} px; the session says {}x{}", v.file, img.cols, img.rows,
                                       v.width_px, v.height_px));
  }
  return v;
}

std::vector<ViewRecord> ParseViews(const Obj& top, const char* key, Pass pass, const Session& s, const fs::path& dir,
                                   const SessionLoadOptions& opt, bool required) {
  std::vector<ViewRecord> out;
  if (!top.Has(key)) {
    if (required) Bad(key, "required field is missing");
    return out;
  }
  const json& a = top.At(key);
  if (!a.is_array()) Bad(key, std::string("expected an array, got ") + TypeName(a));
  if (static_cast<int64_t>(a.size()) > s.rig.steps)
    Bad(key, fmt::format("{} views for {} steps", a.size(), s.rig.steps));
  std::set<int> seen;
  std::set<std::string> files;
  for (size_t i = 0; i < a.size(); ++i) {
    ViewRecord v = ParseView(a[i], fmt::format("{}[{}]", key, i), pass, s, dir, opt);
    if (!seen.insert(v.index).second) Bad(fmt::format("{}[{}].index", key, i), fmt::format("view {} appears twice", v.index));
    if (!v.file.empty() && !files.insert(v.file).second)
      Bad(fmt::format("{}[{}].file", key, i), fmt::format("'{}' is used by two views", v.file));
    out.push_back(std::move(v));
  }
  std::sort(out.begin(), out.end(), [](const ViewRecord& x, const ViewRecord& y) { return x.index < y.index; });
  return out;
}

}  // namespace

Session ParseSession(std::string_view text, const fs::path& dir, const SessionLoadOptions& opt) {
  if (text.size() > (64u << 20)) throw InputError("session.json: larger than 64 MiB");
  CheckDepth(text, 32);
  json j;
  try {
    j = json::parse(text.begin(), text.end());
  } catch (const json::parse_error& e) {
    throw InputError(fmt::format("session.json: not valid JSON (byte {}): {}", e.byte, e.what()));
  } catch (const json::exception& e) {  // a number out of range (1e999): still bad input
    throw InputError(fmt::format("session.json: not valid JSON: {}", e.what()));
  }
  try {
    const Obj top(j, "",
                  {"format", "version", "producer", "created_utc", "status", "incomplete_reason", "runs", "rig",
                   "camera", "views", "background", "can_log", "products"});
    Session s;
    const std::string format = top.Str("format");
    if (format != kSessionFormatName)
      Bad("format", fmt::format("'{}' is not a session (expected '{}')", format, kSessionFormatName));
    s.version = static_cast<int>(top.Int("version", 1, 1000000));
    if (s.version > kSessionFormatVersion)
      Bad("version", fmt::format("version {} was written by a newer ngarig; this one reads up to version {}",
                                 s.version, kSessionFormatVersion));
    s.producer = top.Str("producer", std::string());
    s.created_utc = top.Str("created_utc", std::string());
    const std::string status = top.Str("status");
    if (status == "in_progress") s.status = SessionStatus::kInProgress;
    else if (status == "complete") s.status = SessionStatus::kComplete;
    else if (status == "incomplete") s.status = SessionStatus::kIncomplete;
    else Bad("status", "expected 'in_progress', 'complete' or 'incomplete', got '" + status + "'");
    s.incomplete_reason = top.Str("incomplete_reason", std::string());
    if (s.status == SessionStatus::kIncomplete && s.incomplete_reason.empty())
      Bad("incomplete_reason", "an incomplete session must say why");
    s.runs = static_cast<int>(top.Int("runs", 1, 100000, 1));

    {
      const Obj rig(top.At("rig"), "rig",
                    {"kind", "can_iface", "drive", "steps", "step_deg", "extra_settle_ms", "flush_frames",
                     "capture_retries", "background_pass", "homing", "zero_offset_deg", "last_drive_deg", "position_lost"});
      s.rig.kind = rig.Str("kind");
      if (s.rig.kind != "sim" && s.rig.kind != "can" && s.rig.kind != "external" && s.rig.kind != "recorded")
        Bad("rig.kind", "expected 'sim', 'can', 'recorded' or 'external', got '" + s.rig.kind + "'");
      s.rig.can_iface = rig.Str("can_iface", std::string());
      s.rig.drive = rig.Str("drive", std::string());
      s.rig.steps = static_cast<int>(rig.Int("steps", 1, 3600));
      s.rig.step_deg = rig.Num("step_deg", 1e-9, 360);
      if (s.rig.kind != "external" && s.rig.steps * s.rig.step_deg > 360.0 + 1e-9)
        Bad("rig.step_deg", fmt::format("steps x step_deg = {} deg exceeds one revolution", s.rig.steps * s.rig.step_deg));
      s.rig.extra_settle_ms = rig.Num("extra_settle_ms", 0, 60000, 200);
      s.rig.flush_frames = static_cast<int>(rig.Int("flush_frames", 0, 100, 4));
      s.rig.capture_retries = static_cast<int>(rig.Int("capture_retries", 0, 100, 3));
      s.rig.background_pass = rig.Bool("background_pass", false);
      s.rig.homing = rig.Str("homing", std::string("home"));
      if (s.rig.homing != "home" && s.rig.homing != "current") Bad("rig.homing", "expected 'home' or 'current'");
      s.rig.zero_offset_deg = rig.Num("zero_offset_deg", -1e6, 1e6, 0);
      s.rig.last_drive_deg = rig.OptNum("last_drive_deg", -1e6, 1e6);
      s.rig.position_lost = rig.Bool("position_lost", false);
    }
    {
      const Obj cam(top.At("camera"), "camera",
                    {"backend", "device", "width_px", "height_px", "fourcc", "fps", "exposure", "gain",
                     "white_balance_k", "exposure_locked", "white_balance_locked", "warnings"});
      CameraSettings& c = s.camera;
      c.backend = cam.Str("backend", 64);
      c.device = cam.Str("device", std::string());
      c.width_px = static_cast<int>(cam.Int("width_px", 1, 100000));
      c.height_px = static_cast<int>(cam.Int("height_px", 1, 100000));
      c.fourcc = cam.Str("fourcc", std::string());
      c.fps = cam.OptNum("fps", 0, 1e6);
      c.exposure = cam.OptNum("exposure", -1e9, 1e9);
      c.gain = cam.OptNum("gain", -1e9, 1e9);
      c.white_balance_k = cam.OptNum("white_balance_k", 0, 1e6);
      c.exposure_locked = cam.Bool("exposure_locked", false);
      c.white_balance_locked = cam.Bool("white_balance_locked", false);
      if (cam.Has("warnings")) {
        const json& w = cam.At("warnings");
        if (!w.is_array()) Bad("camera.warnings", "expected an array of strings");
        for (size_t i = 0; i < w.size(); ++i) {
          if (!w[i].is_string()) Bad(fmt::format("camera.warnings[{}]", i), "expected a string");
          c.warnings.push_back(w[i].get<std::string>());
        }
      }
    }
    s.views = ParseViews(top, "views", Pass::kObject, s, dir, opt, /*required=*/true);
    s.background = ParseViews(top, "background", Pass::kBackground, s, dir, opt, /*required=*/false);
    // "complete" means every step has its frame (a complete session with 19 of 20 views was accepted,
    // issue #22; `ngarig scan --resume` completes one that is not).
    if (s.status == SessionStatus::kComplete) {
      if (s.GoodViews(Pass::kObject) != s.rig.steps)
        Bad("status", fmt::format("is 'complete' but {} of the rig's {} steps have a good view (resume the scan, or "
                                  "set the status to 'incomplete')",
                                  s.GoodViews(Pass::kObject), s.rig.steps));
      if (s.rig.background_pass && s.GoodViews(Pass::kBackground) != s.rig.steps)
        Bad("status", fmt::format("is 'complete' but {} of the rig's {} background views are good",
                                  s.GoodViews(Pass::kBackground), s.rig.steps));
    }
    if (top.Has("can_log")) {
      s.can_log = top.Str("can_log", 1024);
      const fs::path p = ConfinedPath(dir, s.can_log, "can_log");
      std::error_code ec;
      if (opt.check_files && fs::exists(p, ec) && !fs::is_regular_file(p, ec))
        Bad("can_log", "'" + s.can_log + "' is not a regular file");
    }
    if (top.Has("products")) {
      const json& p = top.At("products");
      if (!p.is_object()) Bad("products", std::string("expected an object, got ") + TypeName(p));
      for (const auto& [name, value] : p.items()) {
        const std::string field = "products." + name;
        if (name.empty() || name.size() > 64 ||
            !std::all_of(name.begin(), name.end(), [](char ch) { return (ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') || ch == '_'; }))
          Bad(field, "product names are lower-case letters, digits and '_'");
        if (!value.is_string()) Bad(field, std::string("expected a path string, got ") + TypeName(value));
        ConfinedPath(dir, value.get<std::string>(), field);
        s.products[name] = value.get<std::string>();
      }
    }
    for (const auto& [key, value] : j.items())
      if (key.rfind("x_", 0) == 0) s.extensions[key] = value.dump();
    return s;
  } catch (const json::exception& e) {  // a type mismatch the checks above missed: still bad input
    throw InputError(std::string("session.json: ") + e.what());
  }
}

bool IsUnstartedSessionFolder(const fs::path& dir) {
  std::error_code ec;
  const auto st = fs::symlink_status(dir, ec);
  if (ec || st.type() == fs::file_type::not_found) return true;
  if (st.type() != fs::file_type::directory) return false;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    const bool log = name == "can.log" ||
                     (name.rfind("can.log.", 0) == 0 && name.size() > 8 &&
                      std::all_of(name.begin() + 8, name.end(), [](char c) { return c >= '0' && c <= '9'; }));
    if (!log || it->symlink_status(ec).type() != fs::file_type::regular) return false;
  }
  return !ec;
}

fs::path KeepFailedStartLog(const fs::path& dir) {
  std::error_code ec;
  const fs::path log = dir / "can.log";
  if (fs::symlink_status(log, ec).type() != fs::file_type::regular) return {};
  for (int n = 1; n < 1000; ++n) {
    const fs::path kept = dir / ("can.log." + std::to_string(n));
    if (fs::exists(kept, ec)) continue;
    fs::rename(log, kept);
    return kept;
  }
  throw InputError(fmt::format("{}: 999 failed starts kept already; remove the old can.log.N files", dir.string()));
}

namespace {

// A session folder made by ngarig holds no symbolic links. One inside it (frames/, can.log,
// calibration/, reconstruction/, ...) would make the next stage read or write outside the folder
// through it (issue #22: a resume wrote 40 frames elsewhere, a calibration overwrote the link's
// target), so the folder is refused before anything is read or written. The walk is bounded.
void RefuseLinksInside(const fs::path& dir) {
  constexpr int kMaxEntries = 200000;
  int seen = 0;
  std::error_code ec;
  for (fs::recursive_directory_iterator it(dir, fs::directory_options::none, ec), end; !ec && it != end;
       it.increment(ec)) {
    if (++seen > kMaxEntries)
      throw InputError(fmt::format("session {} holds more than {} files: not a session folder", dir.string(), kMaxEntries));
    if (it->is_symlink(ec)) {
      std::error_code ec2;
      const fs::path target = fs::read_symlink(it->path(), ec2);
      throw InputError(fmt::format("session {}: {} is a symbolic link (to {}): a session folder holds no links, "
                                   "since ngarig would read and write through it; copy the files in instead",
                                   dir.string(), it->path().lexically_relative(dir).string(), target.string()));
    }
  }
}

}  // namespace

Session LoadSession(const fs::path& dir, const SessionLoadOptions& opt) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw InputError(fmt::format("session {} is not a folder", dir.string()));
  if (opt.check_files) RefuseLinksInside(dir);
  const fs::path file = dir / kSessionFileName;
  const auto st = fs::symlink_status(file, ec);
  if (ec || st.type() == fs::file_type::not_found)
    throw InputError(fmt::format("session {} has no {} (is it a session folder?)", dir.string(), kSessionFileName));
  if (st.type() != fs::file_type::regular)
    throw InputError(fmt::format("{} is not a regular file (symlinks are not followed)", file.string()));
  std::ifstream in(file, std::ios::binary);
  if (!in) throw InputError(fmt::format("cannot read {}", file.string()));
  std::ostringstream ss;
  ss << in.rdbuf();
  try {
    return ParseSession(ss.str(), dir, opt);
  } catch (const InputError& e) {
    throw InputError(fmt::format("{}: {}", dir.string(), e.what()));
  }
}

}  // namespace ngarig::acq
