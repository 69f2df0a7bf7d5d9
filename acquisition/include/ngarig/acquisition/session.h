#pragma once
// A scan session on disk (docs/session-format.md): session.json, frames/, background/, can.log, and the
// places later stages write (calibration/, reconstruction/, axes.json, report.html). The loader is strict:
// format name and version, required fields and their types, image sizes, and every path confined to the
// session folder (relative, no "..", no symlink leading out). Errors are InputError naming the field.
#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "ngarig/acquisition/camera.h"
#include "ngarig/acquisition/file_system.h"

namespace ngarig::acq {

inline constexpr const char* kSessionFormatName = "ngarig-session";
inline constexpr int kSessionFormatVersion = 1;  // the newest version this build reads and writes
inline constexpr const char* kSessionFileName = "session.json";

// A rigid transform a_from_b, in files {"R": [9 row-major], "t": [3 metres]} (docs/conventions.md).
struct Pose {
  std::array<double, 9> R{1, 0, 0, 0, 1, 0, 0, 0, 1};
  std::array<double, 3> t{0, 0, 0};
};

// A view's camera when the session comes calibrated (e.g. imported from an external data set).
struct ViewCamera {
  std::array<double, 9> K{};           // intrinsic matrix, row-major, pixels (OpenCV pixel convention)
  std::vector<double> distortion;      // OpenCV order (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1..s4 [tx ty]]]]): 0,4,5,8,12,14
  std::optional<Pose> table_from_camera;
};

enum class ViewStatus { kOk, kFailed };
const char* ViewStatusName(ViewStatus s);  // "ok", "failed"

struct ViewRecord {
  Pass pass = Pass::kObject;
  int index = 0;                         // 0..steps-1 within its pass
  ViewStatus status = ViewStatus::kOk;
  std::string file;                      // the image, relative to the session folder (required when ok)
  std::string meta_file;                 // the frame's metadata sidecar (optional)
  std::string error;                     // why a failed view failed
  std::optional<double> commanded_deg;   // k x step_deg (required unless rig.kind is "external")
  std::optional<double> reported_deg;    // the drive's position at capture, relative to the zero, degrees
  int width_px = 0;                      // image size (required when ok; must match the camera's)
  int height_px = 0;
  std::optional<int64_t> t_move_ns;      // move commanded, on the scan's monotonic clock, nanoseconds
  std::optional<int64_t> t_reached_ns;   // target reached
  std::optional<int64_t> t_settled_ns;   // extra settle over
  std::optional<int64_t> t_capture_ns;   // frame exposed
  std::string captured_utc;              // wall-clock time of the capture, ISO 8601 UTC
  int run = 0;                           // which run captured it: 0, then +1 per resume
  int attempts = 1;                      // captures needed (1 + retries used)
  std::optional<double> sharpness;       // variance of the Laplacian (the blur check's history)
  std::optional<ViewCamera> camera;      // K, distortion, table_from_camera when known
};

enum class SessionStatus { kInProgress, kComplete, kIncomplete };
const char* SessionStatusName(SessionStatus s);  // "in_progress", "complete", "incomplete"

struct RigInfo {
  std::string kind = "sim";        // "sim", "can", "external" (written by another tool), "recorded"
  std::string can_iface;           // "can0" (kind can)
  std::string drive;               // the drive, in words
  int steps = 20;                  // views per pass
  double step_deg = 18.0;          // degrees between views
  double extra_settle_ms = 200;
  int flush_frames = 4;
  int capture_retries = 3;
  bool background_pass = false;
  std::string homing = "home";     // "home" or "current"
  double zero_offset_deg = 0;      // the drive position taken as 0, degrees
  // The drive's last reported position (absolute, degrees), updated after every view and when the
  // scan stops: a resume that finds the drive elsewhere knows it lost its position.
  std::optional<double> last_drive_deg;
  bool position_lost = false;      // the scan stopped because the drive lost its position (resume re-homes)
};

struct Session {
  int version = kSessionFormatVersion;
  std::string producer;            // "ngarig 0.1.0", or the external tool
  std::string created_utc;
  SessionStatus status = SessionStatus::kInProgress;
  std::string incomplete_reason;   // required when status is incomplete
  int runs = 1;                    // runs that wrote it (1 + resumes)
  RigInfo rig;
  CameraSettings camera;           // width_px/height_px required
  std::vector<ViewRecord> views;       // the object pass
  std::vector<ViewRecord> background;  // the background pass (empty turntable)
  std::string can_log;             // "can.log" when the scan's CAN traffic was logged
  std::map<std::string, std::string> products;     // later stages' files: name -> relative path
  std::map<std::string, std::string> extensions;   // top-level "x_*" keys, kept as JSON text

  const ViewRecord* Find(Pass pass, int index) const;
  // Views of `pass` with status ok.
  int GoodViews(Pass pass) const;
};

struct SessionLoadOptions {
  bool check_files = true;     // every referenced file exists and is a regular file inside the folder
  bool decode_images = false;  // decode each ok view's image; check size and type (8-bit, 1 or 3 channels)
};

// A folder a new scan may use: absent, empty, or left by a scan that failed before its first
// session.json (connect refused, an SDO timeout, a full disk at start): nothing in it but CAN logs
// ("can.log", and "can.log.N" kept from earlier failed starts). Issue #22: such a folder could be
// neither resumed (no session.json) nor reused (not empty).
bool IsUnstartedSessionFolder(const std::filesystem::path& dir);
// Before a new scan reuses an unstarted folder: its can.log becomes can.log.N (the first free N), so
// the failed start's traffic is kept and the new scan's log starts empty. Returns the new name, or
// empty when there was no can.log.
std::filesystem::path KeepFailedStartLog(const std::filesystem::path& dir);

// Loads DIR/session.json; throws InputError naming the field (or the file) on anything wrong.
Session LoadSession(const std::filesystem::path& dir, const SessionLoadOptions& options = {});
// Parses session.json text for the session folder `dir` (the paths are checked against it).
Session ParseSession(std::string_view json_text, const std::filesystem::path& dir,
                     const SessionLoadOptions& options = {});
std::string SerializeSession(const Session& session);
// Writes DIR/session.json atomically.
void SaveSession(const Session& session, const std::filesystem::path& dir, FileSystem& fs = DefaultFileSystem());
// The metadata sidecar of one frame (the view record with the camera settings), as JSON text.
std::string SerializeFrameMetadata(const ViewRecord& view, const CameraSettings& camera);

// `relative` resolved inside the session folder `dir`; throws InputError naming `field` when it is empty,
// absolute, contains "..", or leads out of the folder through a symlink (or through a dangling one).
std::filesystem::path ConfinedPath(const std::filesystem::path& dir, std::string_view relative,
                                   std::string_view field);

// "frames/view_007.png", "background/view_007.png".
std::string ViewFileName(Pass pass, int index);
std::string ViewMetaFileName(Pass pass, int index);

}  // namespace ngarig::acq
