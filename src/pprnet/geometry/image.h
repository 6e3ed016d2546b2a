// pprnet/geometry/image.h — images in memory: a row-major, interleaved
// pixel grid (pixel (x = column, y = row), channel c is
// data[(y * width + x) * channels + c]; row 0 is the top of the picture),
// and the size limits every reader checks before allocating pixels.
// Files and byte buffers are io's concern (io/png_io.h).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace pprnet {

template <typename T>
struct Image {
  int width = 0;
  int height = 0;
  int channels = 1;
  std::vector<T> data;  ///< [height][width][channels], row-major

  Image() = default;
  Image(int w, int h, int c = 1, T fill = T{})
      : width(w), height(h), channels(c), data(static_cast<size_t>(w) * h * c, fill) {}

  bool empty() const { return data.empty(); }
  size_t num_pixels() const { return static_cast<size_t>(width) * height; }
  T& operator()(int x, int y, int c = 0) {
    return data[(static_cast<size_t>(y) * width + x) * channels + c];
  }
  const T& operator()(int x, int y, int c = 0) const {
    return data[(static_cast<size_t>(y) * width + x) * channels + c];
  }
};

using Image16 = Image<uint16_t>;   ///< 1 channel: encoded depth or segmentation ids
using ImageRGB8 = Image<uint8_t>;  ///< 3 channels: R, G, B
using DepthImage = Image<float>;   ///< 1 channel: depth z in metres, 0 = no depth

/// Limits on images read from files and on camera sizes, checked before any
/// pixel memory is allocated: at most kMaxImageSide pixels a side and
/// kMaxImagePixels in all (64 Mpx: 8192 × 8192, far above depth sensors).
constexpr int kMaxImageSide = 32768;
constexpr int64_t kMaxImagePixels = int64_t(1) << 26;

}  // namespace pprnet
