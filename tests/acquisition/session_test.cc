#include "ngarig/acquisition/session.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "ngarig/acquisition/errors.h"
#include "ngarig/test/support.h"

namespace ngarig::acq {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

void WriteImage(const fs::path& p, int w = 32, int h = 24) {
  fs::create_directories(p.parent_path());
  cv::Mat m(h, w, CV_8UC3, cv::Scalar(10, 20, 30));
  ASSERT_TRUE(cv::imwrite(p.string(), m));
}

// A valid two-view session in `dir` (images 32x24).
json ValidSession(const fs::path& dir) {
  WriteImage(dir / "frames/view_000.png");
  WriteImage(dir / "frames/view_001.png");
  json j = {
      {"format", "ngarig-session"},
      {"version", 1},
      {"status", "complete"},
      {"rig", {{"kind", "sim"}, {"steps", 2}, {"step_deg", 18.0}}},
      {"camera", {{"backend", "test"}, {"width_px", 32}, {"height_px", 24}}},
      {"views",
       {{{"index", 0}, {"status", "ok"}, {"file", "frames/view_000.png"}, {"commanded_deg", 0.0}, {"width_px", 32}, {"height_px", 24}},
        {{"index", 1}, {"status", "ok"}, {"file", "frames/view_001.png"}, {"commanded_deg", 18.0}, {"width_px", 32}, {"height_px", 24}}}},
  };
  return j;
}

std::string Error(const json& j, const fs::path& dir, SessionLoadOptions o = {}) {
  try {
    ParseSession(j.dump(), dir, o);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(Session, RoundTripsEveryField) {
  test::TempDir dir;
  Session s;
  s.producer = "ngarig test";
  s.created_utc = "2026-01-01T00:00:00Z";
  s.status = SessionStatus::kIncomplete;
  s.incomplete_reason = "interrupted by SIGINT";
  s.runs = 2;
  s.rig.kind = "can";
  s.rig.can_iface = "can0";
  s.rig.steps = 3;
  s.rig.step_deg = 120;
  s.rig.background_pass = true;
  s.rig.homing = "current";
  s.rig.zero_offset_deg = 12.5;
  s.rig.last_drive_deg = 132.5;
  s.camera.backend = "v4l2";
  s.camera.device = "/dev/video0";
  s.camera.width_px = 32;
  s.camera.height_px = 24;
  s.camera.fourcc = "MJPG";
  s.camera.exposure = 150;
  s.camera.exposure_locked = true;
  s.camera.warnings = {"white balance is automatic"};
  ViewRecord v;
  v.index = 1;
  v.file = ViewFileName(Pass::kObject, 1);
  v.meta_file = ViewMetaFileName(Pass::kObject, 1);
  v.commanded_deg = 120;
  v.reported_deg = 120.004;
  v.width_px = 32;
  v.height_px = 24;
  v.t_move_ns = 1;
  v.t_reached_ns = 2;
  v.t_settled_ns = 3;
  v.t_capture_ns = 4;
  v.run = 1;
  v.attempts = 2;
  v.sharpness = 77.5;
  ViewCamera c;
  c.K = {500, 0, 15.5, 0, 500, 11.5, 0, 0, 1};
  c.distortion = {0.1, -0.01, 0, 0, 0};
  c.table_from_camera = Pose{{0, -1, 0, 1, 0, 0, 0, 0, 1}, {0.1, 0.2, 0.3}};
  v.camera = c;
  s.views.push_back(v);
  ViewRecord f;
  f.index = 2;
  f.status = ViewStatus::kFailed;
  f.error = "black";
  f.commanded_deg = 240;
  s.views.push_back(f);
  ViewRecord b = v;
  b.pass = Pass::kBackground;
  b.index = 0;
  b.file = ViewFileName(Pass::kBackground, 0);
  b.meta_file.clear();
  b.camera.reset();
  s.background.push_back(b);
  s.can_log = "can.log";
  s.products["mesh_ply"] = "reconstruction/mesh.ply";
  s.extensions["x_sim"] = R"({"scene":"mug"})";
  WriteImage(dir / v.file);
  WriteImage(dir / b.file);

  SaveSession(s, dir.path());
  const Session r = LoadSession(dir.path(), {.check_files = true, .decode_images = true});
  EXPECT_EQ(SerializeSession(r), SerializeSession(s));
  EXPECT_EQ(r.status, SessionStatus::kIncomplete);
  EXPECT_EQ(r.incomplete_reason, "interrupted by SIGINT");
  ASSERT_EQ(r.views.size(), 2u);
  EXPECT_EQ(r.views[0].camera->table_from_camera->t[2], 0.3);
  EXPECT_EQ(r.Find(Pass::kBackground, 0)->file, "background/view_000.png");
  EXPECT_EQ(r.GoodViews(Pass::kObject), 1);
  EXPECT_EQ(r.extensions.at("x_sim"), R"({"scene":"mug"})");
  EXPECT_EQ(*r.rig.last_drive_deg, 132.5);
}

TEST(Session, RejectsWrongFormatAndNewerVersions) {
  test::TempDir dir;
  json j = ValidSession(dir.path());
  EXPECT_EQ(Error(j, dir.path()), "");
  j["format"] = "something-else";
  EXPECT_NE(Error(j, dir.path()).find("format"), std::string::npos);
  j = ValidSession(dir.path());
  j["version"] = 2;
  EXPECT_NE(Error(j, dir.path()).find("newer ngarig"), std::string::npos);
  j["version"] = "1";
  EXPECT_NE(Error(j, dir.path()).find("version: expected an integer"), std::string::npos);
  EXPECT_NE(Error(json::array(), dir.path()).find("expected an object"), std::string::npos);
  try {
    ParseSession("{\"format\": ", dir.path());
    ADD_FAILURE();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("not valid JSON"), std::string::npos);
  }
  EXPECT_THROW(ParseSession(std::string(100, '[') + std::string(100, ']'), dir.path()), InputError);
}

TEST(Session, NamesTheMissingOrMistypedField) {
  test::TempDir dir;
  struct Case {
    const char* expect;
    void (*mutate)(json&);
  };
  const Case cases[] = {
      {"rig: required field is missing", [](json& j) { j.erase("rig"); }},
      {"rig.steps: required field is missing", [](json& j) { j["rig"].erase("steps"); }},
      {"rig.step_deg: expected a number", [](json& j) { j["rig"]["step_deg"] = "18"; }},
      {"rig.kind", [](json& j) { j["rig"]["kind"] = "webcam"; }},
      {"camera.width_px: required", [](json& j) { j["camera"].erase("width_px"); }},
      {"views: required field is missing", [](json& j) { j.erase("views"); }},
      {"views[1].index: 5 is out of range", [](json& j) { j["views"][1]["index"] = 5; }},
      {"views[1].index: view 0 appears twice", [](json& j) { j["views"][1]["index"] = 0; }},
      {"views[0].commanded_deg: required", [](json& j) { j["views"][0].erase("commanded_deg"); }},
      {"views[0].status", [](json& j) { j["views"][0]["status"] = "great"; }},
      {"views[0].file: required", [](json& j) { j["views"][0].erase("file"); }},
      {"views[0].comanded_deg: unknown field", [](json& j) { j["views"][0]["comanded_deg"] = 1; }},
      {"views[0].width_px", [](json& j) { j["views"][0]["width_px"] = 64; }},
      {"views[1].file: 'frames/view_000.png' is used by two views", [](json& j) { j["views"][1]["file"] = "frames/view_000.png"; }},
      {"views[0].file: 'frames/missing.png' does not exist", [](json& j) { j["views"][0]["file"] = "frames/missing.png"; }},
      {"views[0].file: 'session.json' is not an image", [](json& j) { j["views"][0]["file"] = "session.json"; }},
      {"incomplete_reason: an incomplete session must say why", [](json& j) { j["status"] = "incomplete"; }},
      {"views[0].error: a failed view must say why", [](json& j) { j["views"][0]["status"] = "failed"; }},
      {"unknown field", [](json& j) { j["colour"] = 1; }},
      {"views[0].camera.K: focal lengths", [](json& j) { j["views"][0]["camera"] = {{"K", {0, 0, 16, 0, 500, 12, 0, 0, 1}}}; }},
      {"views[0].camera.K: expected an array of 9", [](json& j) { j["views"][0]["camera"] = {{"K", {1, 2, 3}}}; }},
      {"views[0].camera.distortion: 3 coefficients", [](json& j) {
         j["views"][0]["camera"] = {{"K", {500, 0, 16, 0, 500, 12, 0, 0, 1}}, {"distortion", {0, 0, 0}}};
       }},
      {"views[0].camera.table_from_camera.R: not a rotation", [](json& j) {
         j["views"][0]["camera"] = {{"K", {500, 0, 16, 0, 500, 12, 0, 0, 1}},
                                    {"table_from_camera", {{"R", {1, 0, 0, 0, 1, 0, 0, 0, 2}}, {"t", {0, 0, 0}}}}};
       }},
      {"views[0].camera.table_from_camera.R: not a rotation", [](json& j) {  // a reflection
         j["views"][0]["camera"] = {{"K", {500, 0, 16, 0, 500, 12, 0, 0, 1}},
                                    {"table_from_camera", {{"R", {1, 0, 0, 0, 1, 0, 0, 0, -1}}, {"t", {0, 0, 0}}}}};
       }},
      {"products.Mesh", [](json& j) { j["products"] = {{"Mesh", "mesh.ply"}}; }},
      {"rig.step_deg: steps x step_deg", [](json& j) { j["rig"]["step_deg"] = 200.0; }},
  };
  for (const Case& c : cases) {
    json j = ValidSession(dir.path());
    c.mutate(j);
    const std::string e = Error(j, dir.path());
    EXPECT_NE(e.find(c.expect), std::string::npos) << "expected '" << c.expect << "', got '" << e << "'";
  }
}

TEST(Session, DecodingChecksTheImageSize) {
  test::TempDir dir;
  json j = ValidSession(dir.path());
  WriteImage(dir / "frames/view_001.png", 40, 30);
  EXPECT_EQ(Error(j, dir.path()), "");  // sizes are only read when decoding
  const std::string e = Error(j, dir.path(), {.check_files = true, .decode_images = true});
  EXPECT_NE(e.find("views[1].file: 'frames/view_001.png' is 40x30 px"), std::string::npos) << e;
  std::ofstream(dir / "frames/view_000.png") << "not a png";
  EXPECT_NE(Error(j, dir.path(), {.check_files = true, .decode_images = true}).find("cannot be decoded"),
            std::string::npos);
}

TEST(Session, PathsStayInsideTheSessionFolder) {
  test::TempDir dir, outside;
  WriteImage(outside / "secret.png");
  fs::create_directories(dir / "frames");
  fs::create_symlink(outside / "secret.png", dir / "frames/link_out.png");
  fs::create_symlink(outside.path(), dir / "elsewhere");
  fs::create_symlink(dir / "frames/nothing_here.png", dir / "frames/dangling.png");
  WriteImage(dir / "import/img0.png");
  fs::create_symlink("../import/img0.png", dir / "frames/link_in.png");
  const fs::path d = dir.path();
  auto err = [&](const std::string& rel) {
    try {
      ConfinedPath(d, rel, "views[0].file");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(err("../secret.png").find("'..'"), std::string::npos);
  EXPECT_NE(err("frames/../../secret.png").find("'..'"), std::string::npos);
  EXPECT_NE(err((outside / "secret.png").string()).find("absolute"), std::string::npos);
  EXPECT_NE(err("frames\\view.png").find("backslash"), std::string::npos);
  EXPECT_NE(err("").find("empty"), std::string::npos);
  EXPECT_NE(err(std::string("a\0b", 3)).find("NUL"), std::string::npos);
  EXPECT_NE(err("frames/link_out.png").find("symlink"), std::string::npos);
  EXPECT_NE(err("elsewhere/secret.png").find("symlink"), std::string::npos);
  EXPECT_NE(err("frames/dangling.png").find("leads nowhere"), std::string::npos);
  EXPECT_EQ(err("frames/link_in.png"), "");    // a symlink that stays inside is fine
  EXPECT_EQ(err("frames/not_yet.png"), "");    // a file still to be written
  EXPECT_EQ(err("./frames/view_000.png"), "");
  EXPECT_NE(err("frames/link_out.png").find("views[0].file"), std::string::npos);

  json j = ValidSession(d);
  j["views"][0]["file"] = "frames/link_out.png";
  EXPECT_NE(Error(j, d).find("views[0].file"), std::string::npos);
  j = ValidSession(d);
  j["can_log"] = "../can.log";
  EXPECT_NE(Error(j, d).find("can_log"), std::string::npos);
  j = ValidSession(d);
  j["products"] = {{"mesh_ply", "/tmp/mesh.ply"}};
  EXPECT_NE(Error(j, d).find("products.mesh_ply"), std::string::npos);
}

// Issue #22: a 100-byte PNG whose header claims 100 000 x 100 000 pixels made cv::imread throw
// (exit 1); it is a frame that cannot be decoded, naming the field.
TEST(Session, AFrameWhoseHeaderClaimsTooManyPixelsIsBadInput) {
  test::TempDir dir;
  const json j = ValidSession(dir.path());
  // IHDR of a 100000 x 100000 RGB PNG with a valid CRC, then an empty IEND.
  const unsigned char png[] = {0x89, 'P', 'N', 'G', 0x0d, 0x0a, 0x1a, 0x0a, 0, 0, 0, 13, 'I', 'H', 'D', 'R', 0x00,
                               0x01, 0x86, 0xa0, 0x00, 0x01, 0x86, 0xa0, 8, 2, 0, 0, 0, 0x27, 0x30, 0x9c, 0x9f,
                               0, 0, 0, 0, 'I', 'E', 'N', 'D', 0xae, 0x42, 0x60, 0x82};
  {
    std::ofstream out(dir / "frames/view_001.png", std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(png), sizeof png);
  }
  const std::string e = Error(j, dir.path(), {.check_files = true, .decode_images = true});
  EXPECT_NE(e.find("cannot be decoded"), std::string::npos) << e;
  EXPECT_NE(e.find("views[1]"), std::string::npos) << e;
}

// Issue #22: a "complete" session with 19 of 20 views was accepted.
TEST(Session, CompleteMeansEveryStepHasAGoodView) {
  test::TempDir dir;
  json j = ValidSession(dir.path());
  EXPECT_EQ(Error(j, dir.path()), "");
  j["views"].erase(1);
  EXPECT_NE(Error(j, dir.path()).find("1 of the rig's 2 steps"), std::string::npos) << Error(j, dir.path());
  j["status"] = "incomplete";
  j["incomplete_reason"] = "interrupted";
  EXPECT_EQ(Error(j, dir.path()), "");
}

// Issue #22: a number too large for a double ended in an uncaught exception (exit 1).
TEST(Session, ANumberOutOfRangeIsBadInput) {
  test::TempDir dir;
  std::string text = ValidSession(dir.path()).dump();
  const auto at = text.find("\"version\":");
  ASSERT_NE(at, std::string::npos);
  text.insert(at, "\"x_huge\": 1e999, ");
  std::ofstream(dir / "session.json") << text;
  try {
    LoadSession(dir.path());
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("session.json"), std::string::npos) << e.what();
  }
}

// Issue #22: writes went outside the session through links inside it (frames/ on resume, can.log,
// calibration/, reconstruction/). A session folder holds no links: it is refused before any stage
// reads or writes, naming the link.
TEST(Session, ALinkAnywhereInsideTheFolderIsRefused) {
  for (const std::string link : {"frames", "can.log", "calibration", "calibration/calibration.json", "reconstruction",
                                 "reconstruction/mesh.ply"}) {
    test::TempDir dir, elsewhere;
    std::ofstream(dir / "session.json") << ValidSession(dir.path()).dump();
    ASSERT_NO_THROW(LoadSession(dir.path()));
    const fs::path at = dir / link;
    fs::create_directories(at.parent_path());
    if (link == "frames") {
      fs::rename(dir / "frames", elsewhere / "frames");
      fs::create_directory_symlink(elsewhere / "frames", at);
    } else {
      std::ofstream(elsewhere / "target") << "x";
      fs::create_symlink(elsewhere / "target", at);
    }
    try {
      LoadSession(dir.path());
      ADD_FAILURE() << link << ": accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(link + " is a symbolic link"), std::string::npos) << e.what();
    }
  }
}

TEST(Session, SessionJsonItselfMustNotBeASymlink) {
  test::TempDir dir, other;
  const json j = ValidSession(other.path());
  std::ofstream(other / "session.json") << j.dump();
  fs::create_symlink(other / "session.json", dir / "session.json");
  EXPECT_THROW(LoadSession(dir.path()), InputError);
  EXPECT_NO_THROW(LoadSession(other.path()));
  test::TempDir empty;
  try {
    LoadSession(empty.path());
    ADD_FAILURE();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("no session.json"), std::string::npos);
  }
}

// An external tool writes a calibrated multi-view data set (as from Middlebury's multi-view stereo
// sets: K and a pose per view, positions not on a turntable circle).
TEST(Session, AnExternalCalibratedDataSetLoads) {
  test::TempDir dir;
  WriteImage(dir / "images/temple0001.png", 640, 480);
  WriteImage(dir / "images/temple0002.png", 640, 480);
  const std::string text = R"({
    "format": "ngarig-session", "version": 1, "producer": "import-middlebury 1.0", "status": "complete",
    "rig": {"kind": "external", "steps": 2, "step_deg": 1},
    "camera": {"backend": "external", "width_px": 640, "height_px": 480},
    "views": [
      {"index": 0, "status": "ok", "file": "images/temple0001.png", "width_px": 640, "height_px": 480,
       "camera": {"K": [1520.4, 0, 302.32, 0, 1525.9, 246.87, 0, 0, 1], "distortion": [],
                  "table_from_camera": {"R": [0.0142, 0.9998, -0.0107, -0.9952, 0.0131, -0.0971, -0.0970, 0.0120, 0.9952],
                                        "t": [-0.0595, 0.0185, 0.6046]}}},
      {"index": 1, "status": "ok", "file": "images/temple0002.png", "width_px": 640, "height_px": 480,
       "camera": {"K": [1520.4, 0, 302.32, 0, 1525.9, 246.87, 0, 0, 1]}}
    ]})";
  std::ofstream(dir / "session.json") << text;
  const Session s = LoadSession(dir.path());
  ASSERT_EQ(s.views.size(), 2u);
  EXPECT_FALSE(s.views[0].commanded_deg.has_value());
  EXPECT_DOUBLE_EQ(s.views[0].camera->K[0], 1520.4);
  EXPECT_TRUE(s.views[0].camera->table_from_camera.has_value());
  EXPECT_FALSE(s.views[1].camera->table_from_camera.has_value());
}

TEST(Session, FileNamesAndMetadata) {
  EXPECT_EQ(ViewFileName(Pass::kObject, 7), "frames/view_007.png");
  EXPECT_EQ(ViewFileName(Pass::kBackground, 19), "background/view_019.png");
  EXPECT_EQ(ViewMetaFileName(Pass::kObject, 0), "frames/view_000.json");
  ViewRecord v;
  v.index = 3;
  v.commanded_deg = 54;
  v.reported_deg = 54.01;
  CameraSettings c;
  c.backend = "test";
  c.exposure = 100;
  const json j = json::parse(SerializeFrameMetadata(v, c));
  EXPECT_EQ(j["format"], "ngarig-frame");
  EXPECT_EQ(j["index"], 3);
  EXPECT_EQ(j["pass"], "object");
  EXPECT_EQ(j["reported_deg"], 54.01);
  EXPECT_EQ(j["camera_settings"]["exposure"], 100.0);
}

}  // namespace
}  // namespace ngarig::acq
