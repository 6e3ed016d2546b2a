// pprnet/io/png_io.h — PNG files and buffers (libpng) and Siléane's depth
// encoding. The Image type is geometry's (geometry/image.h).
//
// PNG files: 16-bit grayscale (depth, segmentation) and 8-bit RGB (pictures).
// read_png16 also accepts 8-bit grayscale (values widened, v * 257) so that
// hand-made fixtures work; anything else (colour, palette, alpha) is refused.
// Corrupt or truncated files throw pprnet::Error naming the file and libpng's
// message. Writes are atomic (encoded in memory, then io::write_file_atomic).
//
// Depth encoding (SPEC §5, Siléane): a 16-bit value V encodes the normalised
// D = V / 65535 and the depth z = clip_start + D · (clip_end − clip_start),
// metres along the optical axis; V = 65535 means "no depth". Depth images in
// metres (DepthImage) use 0 for "no depth".
#pragma once

#include "pprnet/geometry/image.h"

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace pprnet {

/// The 16-bit value meaning "no depth".
constexpr uint16_t kNoDepth16 = 65535;

namespace io {

/// Reads a 16-bit (or 8-bit, widened) grayscale PNG. With expected_width /
/// expected_height > 0 (e.g. the camera's), another size is an error raised
/// from the PNG header, before the pixels are allocated or decoded. Sizes
/// beyond kMaxImageSide / kMaxImagePixels, or that the file's compressed data
/// could not hold (deflate expands at most ~1032:1), are errors too.
Image16 read_png16(const std::string& path, int expected_width = 0, int expected_height = 0);
/// The same from the bytes of a PNG in memory (a request body, a fuzz
/// input); `where` names the image in errors.
Image16 decode_png16(std::string_view bytes, const std::string& where, int expected_width = 0,
                     int expected_height = 0);
/// Writes a 1-channel 16-bit grayscale PNG (atomic). Throws if channels != 1.
void write_png16(const std::string& path, const Image16& img);
/// Writes a 3-channel 8-bit RGB PNG (atomic). Throws if channels != 3.
void write_png_rgb(const std::string& path, const ImageRGB8& img);
/// Reads an 8-bit RGB (or RGBA, alpha dropped) PNG — for tests and tools.
ImageRGB8 read_png_rgb(const std::string& path);
/// Reads any 8-bit (or 16-bit, stripped) colour or grey PNG as 4 channels
/// R, G, B, A (alpha 255 where the file has none; tRNS becomes alpha).
/// Throws pprnet::Error naming the file on a truncated or corrupt file.
ImageRGB8 read_png_rgba(const std::string& path);

/// Encodes depth z (metres) to the 16-bit value: round((z − clip_start) /
/// (clip_end − clip_start) · 65535), clamped to [0, 65534]; z ≤ 0, non-finite
/// z, z < clip_start or z ≥ clip_end give kNoDepth16 (outside the encoded range).
uint16_t encode_depth(double z, double clip_start, double clip_end);
/// Decodes a 16-bit value to metres; kNoDepth16 gives 0 (no depth).
double decode_depth(uint16_t v, double clip_start, double clip_end);
/// Whole-image versions (metres ↔ 16-bit, 0 ↔ kNoDepth16).
Image16 encode_depth_image(const DepthImage& depth, double clip_start, double clip_end);
DepthImage decode_depth_image(const Image16& img, double clip_start, double clip_end);
/// The encoding's step in metres: (clip_end − clip_start) / 65535.
inline double depth_quantum(double clip_start, double clip_end) {
  return (clip_end - clip_start) / 65535.0;
}

}  // namespace io
}  // namespace pprnet
