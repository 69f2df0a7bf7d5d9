#pragma once
// cv::imread for files that come from users: an empty Mat for anything it cannot decode. OpenCV 4.6
// throws cv::Exception instead when a header promises more than CV_IO_MAX_IMAGE_PIXELS (a 100-byte
// PNG claiming 100 000 x 100 000 pixels ended ngarig with exit 1, issue #22); every caller already
// turns an empty image into an error naming the file. The consumer links opencv_imgcodecs.
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <string>
#include <vector>

namespace ngarig::util {

inline cv::Mat ReadImage(const std::string& path, int flags) {
  try {
    return cv::imread(path, flags);
  } catch (const cv::Exception&) {
    return {};
  }
}

// The same for a file's bytes already read (cv::imdecode).
inline cv::Mat DecodeImage(const std::vector<uchar>& bytes, int flags) {
  try {
    return bytes.empty() ? cv::Mat() : cv::imdecode(bytes, flags);
  } catch (const cv::Exception&) {
    return {};
  }
}

}  // namespace ngarig::util
