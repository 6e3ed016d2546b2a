#include "pprnet/io/png_io.h"

#include "pprnet/core/error.h"
#include "pprnet/io/json_io.h"

#include <png.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csetjmp>
#include <cstring>
#include <fstream>
#include <iterator>

namespace pprnet {
namespace io {
namespace {

// libpng reports errors through a callback that must not return; we record
// the message and longjmp back to the setjmp in the caller. Only trivially
// destructible locals live in the frames the jump crosses.
struct PngErrorState {
  char message[256] = {0};
};

void png_error_fn(png_structp png, png_const_charp msg) {
  auto* st = static_cast<PngErrorState*>(png_get_error_ptr(png));
  std::snprintf(st->message, sizeof(st->message), "%s", msg ? msg : "unknown libpng error");
  png_longjmp(png, 1);
}
void png_warning_fn(png_structp, png_const_charp) {}

struct MemReader {
  const uint8_t* data;
  size_t size;
  size_t pos;
};

void mem_read_fn(png_structp png, png_bytep out, png_size_t n) {
  auto* r = static_cast<MemReader*>(png_get_io_ptr(png));
  if (r->pos + n > r->size) png_error(png, "unexpected end of file (truncated PNG)");
  std::memcpy(out, r->data + r->pos, n);
  r->pos += n;
}

std::vector<uint8_t> read_whole_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  PPRNET_CHECK(in.good(), "{}: cannot open PNG file ({})", path, std::strerror(errno));
  std::vector<uint8_t> buf((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  PPRNET_CHECK(!in.bad(), "{}: read error", path);
  return buf;
}

enum class Want { kGray16, kRgb8, kRgba8 };

// Decoded pixels land in `out` (resized here). Returns false with
// st->message set on a libpng error.
struct Decoded {
  int expect_width = 0, expect_height = 0;  // input: 0 = any
  int width = 0, height = 0;
  int channels = 0;  // of the output
  bool format_ok = true;
  char format_msg[160] = {0};
};

struct ByteSpan {
  const uint8_t* ptr;
  size_t n;
  const uint8_t* data() const { return ptr; }
  size_t size() const { return n; }
};

bool decode(ByteSpan buf, Want want, std::vector<uint16_t>* out16,
            std::vector<uint8_t>* out8, Decoded* d, PngErrorState* st) {
  if (buf.size() < 8 || png_sig_cmp(buf.data(), 0, 8) != 0) {
    std::snprintf(st->message, sizeof(st->message), "not a PNG file (bad signature)");
    return false;
  }
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, st, png_error_fn, png_warning_fn);
  if (!png) {
    std::snprintf(st->message, sizeof(st->message), "cannot create libpng reader");
    return false;
  }
  png_infop info = png_create_info_struct(png);
  MemReader reader{buf.data(), buf.size(), 0};
  std::vector<png_bytep>* rows = new std::vector<png_bytep>();  // freed on both paths
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, info ? &info : nullptr, nullptr);
    delete rows;
    return false;
  }
  if (!info) png_error(png, "cannot create libpng info struct");
  png_set_read_fn(png, &reader, mem_read_fn);
  png_read_info(png, info);
  const png_uint_32 w = png_get_image_width(png, info);
  const png_uint_32 h = png_get_image_height(png, info);
  const int bit_depth = png_get_bit_depth(png, info);
  const int color = png_get_color_type(png, info);
  // Sizes are checked before anything is allocated: a tiny file may declare
  // a 65535 × 65535 image.
  if (w > static_cast<png_uint_32>(kMaxImageSide) || h > static_cast<png_uint_32>(kMaxImageSide) ||
      static_cast<int64_t>(w) * h > kMaxImagePixels) {
    std::snprintf(st->message, sizeof(st->message),
                  "declared size %ux%u exceeds the limit (%d pixels a side, %lld in all)",
                  static_cast<unsigned>(w), static_cast<unsigned>(h), kMaxImageSide,
                  static_cast<long long>(kMaxImagePixels));
    png_destroy_read_struct(&png, &info, nullptr);
    delete rows;
    return false;
  }
  if ((d->expect_width > 0 && static_cast<int>(w) != d->expect_width) ||
      (d->expect_height > 0 && static_cast<int>(h) != d->expect_height)) {
    std::snprintf(st->message, sizeof(st->message), "the image is %ux%u, expected %dx%d",
                  static_cast<unsigned>(w), static_cast<unsigned>(h), d->expect_width,
                  d->expect_height);
    png_destroy_read_struct(&png, &info, nullptr);
    delete rows;
    return false;
  }
  {
    // Raw (filtered) image bytes vs what deflate could expand the file to.
    const int channels = png_get_channels(png, info);
    const double raw_bytes = static_cast<double>(h) *
                             (1.0 + std::ceil(static_cast<double>(w) * channels * bit_depth / 8.0));
    if (raw_bytes > 1100.0 * static_cast<double>(buf.size()) + 4096.0) {
      std::snprintf(st->message, sizeof(st->message),
                    "the file (%zu bytes) is too small to hold its declared %ux%u image "
                    "(truncated or corrupt)",
                    buf.size(), static_cast<unsigned>(w), static_cast<unsigned>(h));
      png_destroy_read_struct(&png, &info, nullptr);
      delete rows;
      return false;
    }
  }
  d->width = static_cast<int>(w);
  d->height = static_cast<int>(h);
  if (want == Want::kGray16) {
    if (color != PNG_COLOR_TYPE_GRAY || (bit_depth != 16 && bit_depth != 8)) {
      d->format_ok = false;
      std::snprintf(d->format_msg, sizeof(d->format_msg),
                    "expected 16-bit (or 8-bit) grayscale, got colour type %d, bit depth %d", color,
                    bit_depth);
      png_destroy_read_struct(&png, &info, nullptr);
      delete rows;
      return true;
    }
    d->channels = 1;
    if (bit_depth == 16) {
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
      png_set_swap(png);
#endif
    }
    png_read_update_info(png, info);
    const size_t rowbytes = png_get_rowbytes(png, info);
    out16->assign(static_cast<size_t>(w) * h * (bit_depth == 16 ? 1 : 1), 0);
    std::vector<uint8_t>* raw8 = nullptr;
    if (bit_depth == 8) {
      raw8 = out8;
      raw8->assign(rowbytes * h, 0);
    }
    rows->resize(h);
    for (png_uint_32 y = 0; y < h; ++y) {
      (*rows)[y] = bit_depth == 16
                       ? reinterpret_cast<png_bytep>(out16->data() + static_cast<size_t>(y) * w)
                       : raw8->data() + rowbytes * y;
    }
    png_read_image(png, rows->data());
    png_read_end(png, nullptr);
    if (bit_depth == 8) {
      for (size_t i = 0; i < out16->size(); ++i)
        (*out16)[i] = static_cast<uint16_t>((*raw8)[i] * 257);
    }
  } else {
    if (color == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
    if (color == PNG_COLOR_TYPE_GRAY || color == PNG_COLOR_TYPE_GRAY_ALPHA)
      png_set_gray_to_rgb(png);
    if (bit_depth == 16) png_set_strip_16(png);
    if (bit_depth < 8) png_set_packing(png);
    const int nc = want == Want::kRgba8 ? 4 : 3;
    if (want == Want::kRgba8) {
      if (png_get_valid(png, info, PNG_INFO_tRNS)) png_set_tRNS_to_alpha(png);
      if (!(color & PNG_COLOR_MASK_ALPHA)) png_set_add_alpha(png, 0xFF, PNG_FILLER_AFTER);
    } else if (color & PNG_COLOR_MASK_ALPHA) {
      png_set_strip_alpha(png);
    }
    png_read_update_info(png, info);
    const size_t rowbytes = png_get_rowbytes(png, info);
    if (rowbytes != static_cast<size_t>(w) * nc)
      png_error(png, nc == 4 ? "cannot convert to 8-bit RGBA" : "cannot convert to 8-bit RGB");
    d->channels = nc;
    out8->assign(static_cast<size_t>(w) * h * nc, 0);
    rows->resize(h);
    for (png_uint_32 y = 0; y < h; ++y) (*rows)[y] = out8->data() + rowbytes * y;
    png_read_image(png, rows->data());
    png_read_end(png, nullptr);
  }
  png_destroy_read_struct(&png, &info, nullptr);
  delete rows;
  return true;
}

void mem_write_fn(png_structp png, png_bytep data, png_size_t n) {
  auto* v = static_cast<std::vector<uint8_t>*>(png_get_io_ptr(png));
  v->insert(v->end(), data, data + n);
}
void mem_flush_fn(png_structp) {}

// Encodes rows of `bytes_per_row` bytes; 16-bit samples are given in host
// order and swapped by libpng.
bool encode(const uint8_t* pixels, int w, int h, int bit_depth, int color, size_t bytes_per_row,
            std::vector<uint8_t>* out, PngErrorState* st) {
  png_structp png =
      png_create_write_struct(PNG_LIBPNG_VER_STRING, st, png_error_fn, png_warning_fn);
  if (!png) {
    std::snprintf(st->message, sizeof(st->message), "cannot create libpng writer");
    return false;
  }
  png_infop info = png_create_info_struct(png);
  std::vector<png_bytep>* rows = new std::vector<png_bytep>();
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, info ? &info : nullptr);
    delete rows;
    return false;
  }
  if (!info) png_error(png, "cannot create libpng info struct");
  png_set_write_fn(png, out, mem_write_fn, mem_flush_fn);
  png_set_compression_level(png, 4);
  png_set_IHDR(png, info, static_cast<png_uint_32>(w), static_cast<png_uint_32>(h), bit_depth,
               color, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
  if (bit_depth == 16) png_set_swap(png);
#endif
  rows->resize(h);
  for (int y = 0; y < h; ++y) {
    (*rows)[y] = const_cast<png_bytep>(pixels + bytes_per_row * static_cast<size_t>(y));
  }
  png_write_image(png, rows->data());
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  delete rows;
  return true;
}

void check_size(const std::string& path, int w, int h, int c, size_t n, int want_c) {
  PPRNET_CHECK(w > 0 && h > 0, "{}: cannot write an empty {}x{} image", path, w, h);
  PPRNET_CHECK(c == want_c, "{}: image has {} channels, expected {}", path, c, want_c);
  PPRNET_CHECK(n == static_cast<size_t>(w) * h * c, "{}: image data size {} != {}x{}x{}", path, n,
               w, h, c);
}

}  // namespace

Image16 decode_png16(std::string_view bytes, const std::string& where, int expected_width,
                     int expected_height) {
  Image16 img;
  std::vector<uint8_t> scratch;
  Decoded d;
  d.expect_width = expected_width;
  d.expect_height = expected_height;
  PngErrorState st;
  const ByteSpan buf{reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()};
  if (!decode(buf, Want::kGray16, &img.data, &scratch, &d, &st)) {
    fail("{}: cannot read PNG: {}", where, st.message);
  }
  PPRNET_CHECK(d.format_ok, "{}: {}", where, d.format_msg);
  img.width = d.width;
  img.height = d.height;
  img.channels = 1;
  return img;
}

Image16 read_png16(const std::string& path, int expected_width, int expected_height) {
  const std::vector<uint8_t> buf = read_whole_file(path);
  return decode_png16(std::string_view(reinterpret_cast<const char*>(buf.data()), buf.size()), path,
                      expected_width, expected_height);
}

ImageRGB8 read_png_rgb(const std::string& path) {
  const std::vector<uint8_t> buf = read_whole_file(path);
  ImageRGB8 img;
  Decoded d;
  PngErrorState st;
  if (!decode({buf.data(), buf.size()}, Want::kRgb8, nullptr, &img.data, &d, &st)) {
    fail("{}: cannot read PNG: {}", path, st.message);
  }
  img.width = d.width;
  img.height = d.height;
  img.channels = 3;
  return img;
}

ImageRGB8 read_png_rgba(const std::string& path) {
  const std::vector<uint8_t> buf = read_whole_file(path);
  ImageRGB8 img;
  Decoded d;
  PngErrorState st;
  if (!decode({buf.data(), buf.size()}, Want::kRgba8, nullptr, &img.data, &d, &st)) {
    fail("{}: cannot read PNG: {}", path, st.message);
  }
  img.width = d.width;
  img.height = d.height;
  img.channels = 4;
  return img;
}

void write_png16(const std::string& path, const Image16& img) {
  check_size(path, img.width, img.height, img.channels, img.data.size(), 1);
  std::vector<uint8_t> out;
  PngErrorState st;
  if (!encode(reinterpret_cast<const uint8_t*>(img.data.data()), img.width, img.height, 16,
              PNG_COLOR_TYPE_GRAY, static_cast<size_t>(img.width) * 2, &out, &st)) {
    fail("{}: cannot encode PNG: {}", path, st.message);
  }
  write_file_atomic(path, std::string(out.begin(), out.end()));
}

void write_png_rgb(const std::string& path, const ImageRGB8& img) {
  check_size(path, img.width, img.height, img.channels, img.data.size(), 3);
  std::vector<uint8_t> out;
  PngErrorState st;
  if (!encode(img.data.data(), img.width, img.height, 8, PNG_COLOR_TYPE_RGB,
              static_cast<size_t>(img.width) * 3, &out, &st)) {
    fail("{}: cannot encode PNG: {}", path, st.message);
  }
  write_file_atomic(path, std::string(out.begin(), out.end()));
}

uint16_t encode_depth(double z, double clip_start, double clip_end) {
  if (!std::isfinite(z) || z <= 0 || z < clip_start || z >= clip_end) return kNoDepth16;
  const double d = (z - clip_start) / (clip_end - clip_start) * 65535.0;
  const double r = std::min(std::max(std::round(d), 0.0), 65534.0);
  return static_cast<uint16_t>(r);
}

double decode_depth(uint16_t v, double clip_start, double clip_end) {
  if (v == kNoDepth16) return 0.0;
  return clip_start + (v / 65535.0) * (clip_end - clip_start);
}

Image16 encode_depth_image(const DepthImage& depth, double clip_start, double clip_end) {
  PPRNET_CHECK(depth.channels == 1, "encode_depth_image: {} channels, expected 1", depth.channels);
  Image16 out(depth.width, depth.height, 1, kNoDepth16);
  for (size_t i = 0; i < depth.data.size(); ++i) {
    out.data[i] = encode_depth(depth.data[i], clip_start, clip_end);
  }
  return out;
}

DepthImage decode_depth_image(const Image16& img, double clip_start, double clip_end) {
  PPRNET_CHECK(img.channels == 1, "decode_depth_image: {} channels, expected 1", img.channels);
  DepthImage out(img.width, img.height, 1, 0.0f);
  for (size_t i = 0; i < img.data.size(); ++i) {
    out.data[i] = static_cast<float>(decode_depth(img.data[i], clip_start, clip_end));
  }
  return out;
}

}  // namespace io
}  // namespace pprnet
