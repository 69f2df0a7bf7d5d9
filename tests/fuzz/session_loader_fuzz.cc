// libFuzzer target: the strict session.json loader must never crash, hang or read out of bounds, and
// may only fail with acq::InputError. Anything it accepts must serialize to text it accepts again, to the
// same session. Paths are resolved against a small session folder made once (with one frame and a
// symlink leading out of it), so confinement is exercised too.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#include "ngarig/acquisition/errors.h"
#include "ngarig/acquisition/session.h"

namespace {

std::filesystem::path SessionDir() {
  static const std::filesystem::path dir = [] {
    namespace fs = std::filesystem;
    const fs::path d = fs::temp_directory_path() / "ngarig-fuzz-session";
    fs::create_directories(d / "frames");
    fs::create_directories(d / "background");
    std::ofstream(d / "frames/view_000.png") << "png";  // never decoded here
    std::ofstream(d / "background/view_000.png") << "png";
    std::error_code ec;
    fs::create_symlink("/etc", d / "frames/out", ec);
    return d;
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  // The first byte picks the loader options; the rest is the file.
  ngarig::acq::SessionLoadOptions opt;
  opt.check_files = (data[0] & 1) != 0;
  opt.decode_images = false;
  const std::string_view text(reinterpret_cast<const char*>(data + 1), size - 1);
  const auto dir = SessionDir();
  try {
    const ngarig::acq::Session s = ngarig::acq::ParseSession(text, dir, opt);
    const std::string once = ngarig::acq::SerializeSession(s);
    const ngarig::acq::Session again = ngarig::acq::ParseSession(once, dir, opt);
    if (ngarig::acq::SerializeSession(again) != once) std::abort();
  } catch (const ngarig::acq::InputError&) {
  }
  return 0;
}
