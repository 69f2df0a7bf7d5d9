#pragma once
// Reading a whole input file (a configuration, a layout, a mesh) with the checks std::ifstream does
// not make: on Linux a directory opens and reads as empty, so `--config some_folder` ran a scan with
// the defaults (issue #22); a FIFO would block forever; a huge file would be read into memory whole.
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <system_error>

namespace ngarig::util {

inline constexpr std::uintmax_t kMaxInputFileBytes = std::uintmax_t{1} << 31;  // 2 GiB
inline constexpr std::uintmax_t kMaxConfigFileBytes = std::uintmax_t{16} << 20;  // 16 MiB: rig.yaml, layouts, faults

struct FileText {
  std::string text;
  std::string error;  // empty when read; else what is wrong, to follow the file's name
  bool ok() const { return error.empty(); }
};

inline FileText ReadWholeFile(const std::filesystem::path& path, std::uintmax_t max_bytes = kMaxInputFileBytes) {
  namespace fs = std::filesystem;
  FileText r;
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (ec || st.type() == fs::file_type::not_found) {
    r.error = "no such file (check the path)";
    return r;
  }
  if (st.type() == fs::file_type::directory) {
    r.error = "is a folder, not a file";
    return r;
  }
  if (st.type() != fs::file_type::regular) {
    r.error = "is not a regular file";
    return r;
  }
  const std::uintmax_t size = fs::file_size(path, ec);
  if (!ec && size > max_bytes) {
    r.error = "is " + std::to_string(size) + " bytes, more than the " + std::to_string(max_bytes) + " read";
    return r;
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    r.error = "cannot be opened (check its permissions)";
    return r;
  }
  std::ostringstream s;
  s << in.rdbuf();
  if (in.bad()) {
    r.error = "cannot be read";
    return r;
  }
  r.text = s.str();
  return r;
}

}  // namespace ngarig::util
