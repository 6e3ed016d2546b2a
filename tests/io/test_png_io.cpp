#include "pprnet/io/png_io.h"

#include "pprnet/core/error.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>

namespace fs = std::filesystem;
using namespace pprnet;

namespace {

std::string tmp_path(const std::string& name) {
  const fs::path dir =
      fs::temp_directory_path() / ("pprnet_test_png_io_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return (dir / name).string();
}

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}
void write_bytes(const std::string& path, const std::string& b) {
  std::ofstream(path, std::ios::binary) << b;
}

template <typename F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

Image16 random_image16(int w, int h, uint32_t seed) {
  std::mt19937 rng(seed);
  Image16 img(w, h);
  for (auto& v : img.data) v = static_cast<uint16_t>(rng());
  img.data[0] = 0;
  img.data.back() = 65535;
  return img;
}

}  // namespace

TEST(PngIo, RoundTrip16) {
  for (auto [w, h] : {std::pair{1, 1}, {506, 474}, {7, 3}, {3, 7}}) {
    const Image16 img = random_image16(w, h, static_cast<uint32_t>(w * 31 + h));
    const std::string path = tmp_path("a16.png");
    io::write_png16(path, img);
    const Image16 back = io::read_png16(path);
    EXPECT_EQ(back.width, w);
    EXPECT_EQ(back.height, h);
    EXPECT_EQ(back.channels, 1);
    EXPECT_EQ(back.data, img.data);
  }
}

TEST(PngIo, RoundTripRgb) {
  std::mt19937 rng(5);
  ImageRGB8 img(33, 17, 3);
  for (auto& v : img.data) v = static_cast<uint8_t>(rng());
  const std::string path = tmp_path("rgb.png");
  io::write_png_rgb(path, img);
  const ImageRGB8 back = io::read_png_rgb(path);
  EXPECT_EQ(back.width, 33);
  EXPECT_EQ(back.height, 17);
  EXPECT_EQ(back.channels, 3);
  EXPECT_EQ(back.data, img.data);
  // Pixel addressing: (x, y, c) is row-major interleaved.
  EXPECT_EQ(&img(2, 1, 1) - img.data.data(), (1 * 33 + 2) * 3 + 1);
}

TEST(PngIo, UpperCaseExtensionAndOverwrite) {
  const std::string path = tmp_path("SCENE.PNG");
  io::write_png16(path, random_image16(5, 5, 1));
  const Image16 b = random_image16(6, 4, 2);
  io::write_png16(path, b);  // atomic replace
  EXPECT_EQ(io::read_png16(path).data, b.data);
}

TEST(PngIo, CorruptAndTruncatedFilesThrowNamingTheFile) {
  const Image16 img = random_image16(64, 48, 9);
  const std::string good = tmp_path("good.png");
  io::write_png16(good, img);
  const std::string bytes = read_bytes(good);

  // Truncated at many places: every cut must throw (not crash), naming the file.
  const std::string cut = tmp_path("truncated.png");
  for (size_t n : {size_t{0}, size_t{4}, size_t{8}, size_t{20}, size_t{40}, bytes.size() / 2,
                   bytes.size() - 13}) {
    write_bytes(cut, bytes.substr(0, n));
    const std::string e = error_of([&] { io::read_png16(cut); });
    EXPECT_NE(e.find(cut), std::string::npos) << "cut at " << n << ": " << e;
  }
  // Corrupted data: flip bytes in the compressed stream (CRC errors).
  const std::string bad = tmp_path("corrupt.png");
  std::string c = bytes;
  for (size_t i = 60; i < c.size() - 20; i += 97) c[i] = static_cast<char>(c[i] ^ 0x5A);
  write_bytes(bad, c);
  std::string e = error_of([&] { io::read_png16(bad); });
  EXPECT_NE(e.find(bad), std::string::npos) << e;
  // Not a PNG at all.
  write_bytes(bad, "this is not a png file at all");
  e = error_of([&] { io::read_png16(bad); });
  EXPECT_NE(e.find("not a PNG"), std::string::npos) << e;
  // Missing file.
  e = error_of([&] { io::read_png16(tmp_path("missing.png")); });
  EXPECT_NE(e.find("missing.png"), std::string::npos) << e;
}

TEST(PngIo, WrongFormatIsRefused) {
  ImageRGB8 rgb(4, 4, 3, 100);
  const std::string path = tmp_path("rgb_as_16.png");
  io::write_png_rgb(path, rgb);
  const std::string e = error_of([&] { io::read_png16(path); });
  EXPECT_NE(e.find("grayscale"), std::string::npos) << e;
  // Wrong channel counts on write.
  EXPECT_THROW(io::write_png16(path, Image16(4, 4, 3)), Error);
  EXPECT_THROW(io::write_png_rgb(path, ImageRGB8(4, 4, 1)), Error);
  EXPECT_THROW(io::write_png16(path, Image16()), Error);
}

TEST(PngIo, DepthEncodingRoundTrip) {
  const double cs = 0.87599, ce = 1.70602;
  const double q = io::depth_quantum(cs, ce);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> U(cs, ce - q);
  for (int k = 0; k < 10000; ++k) {
    const double z = U(rng);
    const uint16_t v = io::encode_depth(z, cs, ce);
    ASSERT_NE(v, kNoDepth16);
    EXPECT_LE(std::abs(io::decode_depth(v, cs, ce) - z), q / 2 + 1e-12);
  }
  EXPECT_EQ(io::encode_depth(cs, cs, ce), 0);
  EXPECT_EQ(io::encode_depth(ce, cs, ce), kNoDepth16);
  EXPECT_EQ(io::encode_depth(cs - 0.01, cs, ce), kNoDepth16);
  EXPECT_EQ(io::encode_depth(0.0, cs, ce), kNoDepth16);
  EXPECT_EQ(io::encode_depth(std::nan(""), cs, ce), kNoDepth16);
  EXPECT_EQ(io::encode_depth(ce - q * 0.4, cs, ce), 65534);
  EXPECT_EQ(io::decode_depth(kNoDepth16, cs, ce), 0.0);
  EXPECT_DOUBLE_EQ(io::decode_depth(0, cs, ce), cs);
  // Siléane's formula: z = clip_start + D (clip_end − clip_start), D = V / 65535.
  EXPECT_DOUBLE_EQ(io::decode_depth(32768, cs, ce), cs + 32768.0 / 65535.0 * (ce - cs));

  DepthImage d(3, 2, 1, 0.0f);
  d(1, 0) = 1.2f;
  d(2, 1) = 1.5f;
  const Image16 e = io::encode_depth_image(d, cs, ce);
  EXPECT_EQ(e(0, 0), kNoDepth16);
  const DepthImage back = io::decode_depth_image(e, cs, ce);
  EXPECT_EQ(back(0, 0), 0.0f);
  EXPECT_NEAR(back(1, 0), 1.2, q);
  EXPECT_NEAR(back(2, 1), 1.5, q);
}

// RGBA reading: an RGB file comes back with alpha 255, a grey one widened;
// truncated or corrupt files throw naming the file.
TEST(PngIo, ReadRgbaAddsOpaqueAlphaAndRefusesCorruptFiles) {
  std::mt19937 rng(11);
  ImageRGB8 img(21, 13, 3);
  for (auto& v : img.data) v = static_cast<uint8_t>(rng());
  const std::string path = tmp_path("rgba.png");
  io::write_png_rgb(path, img);
  const ImageRGB8 back = io::read_png_rgba(path);
  ASSERT_EQ(back.width, 21);
  ASSERT_EQ(back.height, 13);
  ASSERT_EQ(back.channels, 4);
  for (int y = 0; y < 13; ++y) {
    for (int x = 0; x < 21; ++x) {
      for (int c = 0; c < 3; ++c) ASSERT_EQ(back(x, y, c), img(x, y, c));
      ASSERT_EQ(back(x, y, 3), 255);
    }
  }
  // A 16-bit grey file: stripped to 8 bits, grey copied to R, G, B.
  Image16 g(4, 3, 1, 0);
  for (size_t i = 0; i < g.data.size(); ++i) g.data[i] = static_cast<uint16_t>(i * 257 * 20);
  const std::string gpath = tmp_path("grey16.png");
  io::write_png16(gpath, g);
  const ImageRGB8 gb = io::read_png_rgba(gpath);
  ASSERT_EQ(gb.channels, 4);
  for (size_t i = 0; i < g.data.size(); ++i) {
    EXPECT_EQ(gb.data[i * 4 + 0], g.data[i] >> 8);
    EXPECT_EQ(gb.data[i * 4 + 1], gb.data[i * 4 + 0]);
    EXPECT_EQ(gb.data[i * 4 + 3], 255);
  }
  const std::string bytes = read_bytes(path);
  const std::string cut = tmp_path("rgba_truncated.png");
  for (size_t n : {size_t{0}, size_t{8}, size_t{30}, bytes.size() / 2, bytes.size() - 13}) {
    write_bytes(cut, bytes.substr(0, n));
    const std::string e = error_of([&] { io::read_png_rgba(cut); });
    EXPECT_NE(e.find(cut), std::string::npos) << "cut at " << n << ": " << e;
  }
}

// From memory (serve's request bodies): the same pixels as the file, the
// expected size checked from the header, errors named by `where`.
TEST(PngIo, DecodeFromBytesMatchesTheFile) {
  const Image16 img = random_image16(23, 11, 9);
  const std::string path = tmp_path("mem16.png");
  io::write_png16(path, img);
  const std::string bytes = read_bytes(path);
  const Image16 back = io::decode_png16(bytes, "the depth PNG", 23, 11);
  EXPECT_EQ(back.data, img.data);
  EXPECT_EQ(back.width, 23);
  const std::string wrong = error_of([&] { io::decode_png16(bytes, "the depth PNG", 24, 11); });
  EXPECT_NE(wrong.find("the depth PNG"), std::string::npos) << wrong;
  EXPECT_NE(wrong.find("expected 24x11"), std::string::npos) << wrong;
  const std::string cut =
      error_of([&] { io::decode_png16(bytes.substr(0, bytes.size() / 2), "the depth PNG"); });
  EXPECT_NE(cut.find("the depth PNG"), std::string::npos) << cut;
  EXPECT_FALSE(error_of([&] { io::decode_png16("", "x"); }).empty());
}
