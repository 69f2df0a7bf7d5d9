#pragma once
// cv::imwrite, whole or not at all: the image is encoded in memory (the format from the file's
// extension, as imwrite picks it) and written with WriteFileAtomic, so a picture in a report or a
// frame never exists half-written. Throws WriteError naming the file (also when OpenCV cannot encode
// the image). The consumer links opencv_imgcodecs.
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cerrno>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "ngarig/util/atomic_write.h"

namespace ngarig::util {

inline void WriteImage(const std::filesystem::path& path, const cv::Mat& image, const std::vector<int>& params = {}) {
  std::vector<uchar> bytes;
  bool ok = false;
  try {
    ok = !image.empty() && cv::imencode(path.extension().string(), image, bytes, params);
  } catch (const cv::Exception&) {
    ok = false;
  }
  if (!ok) {
    std::string what = path.string();
    what.append(": cannot encode the image (an empty image, or an extension OpenCV does not write)");
    throw WriteError(what, EINVAL);
  }
  WriteFileAtomic(path, std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
}

}  // namespace ngarig::util
