#include "pprnet/render/scene_view.h"

#include "pprnet/core/error.h"
#include "pprnet/draw/bitmap_font.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>

using namespace pprnet;
using namespace pprnet::render;
using namespace pprnet::draw;

TEST(BitmapFont, EveryGlyphHasInkAndDigitsDiffer) {
  const std::string chars = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZ.,:;-+_/<>=%#()[]*'!?";
  std::set<std::vector<bool>> shapes;
  for (char c : chars) {
    std::vector<bool> bits;
    int ink = 0;
    for (int r = 0; r < kGlyphHeight; ++r) {
      for (int k = 0; k < kGlyphWidth; ++k) {
        bits.push_back(glyph_pixel(c, k, r));
        ink += bits.back();
      }
    }
    EXPECT_GT(ink, 0) << "glyph '" << c << "' is blank";
    shapes.insert(bits);
  }
  EXPECT_EQ(shapes.size(), chars.size()) << "two glyphs look the same";
  for (int r = 0; r < kGlyphHeight; ++r) {
    for (int k = 0; k < kGlyphWidth; ++k) {
      EXPECT_FALSE(glyph_pixel(' ', k, r));
      EXPECT_EQ(glyph_pixel('a', k, r), glyph_pixel('A', k, r));  // lower case drawn as upper
      EXPECT_EQ(glyph_pixel('~', k, r), glyph_pixel('?', k, r));  // unknown drawn as '?'
    }
  }
}

TEST(BitmapFont, DrawTextPlacesInkAndClips) {
  ImageRGB8 img(40, 12, 3, 0);
  const int end = draw_text(img, 1, 2, "1.5", {255, 0, 0}, 1);
  EXPECT_EQ(end, 1 + 3 * kGlyphAdvance);
  EXPECT_EQ(text_width("1.5"), 3 * kGlyphAdvance - 1);
  int red = 0;
  for (int y = 0; y < img.height; ++y) {
    for (int x = 0; x < img.width; ++x) {
      if (img(x, y, 0) == 255) {
        ++red;
        EXPECT_GE(y, 2);
        EXPECT_LT(y, 2 + kGlyphHeight);
        EXPECT_EQ(glyph_pixel("1.5"[(x - 1) / kGlyphAdvance], (x - 1) % kGlyphAdvance, y - 2),
                  true);
      }
    }
  }
  EXPECT_GT(red, 10);
  // Scale 2 has four times the ink; drawing off the image does not crash.
  ImageRGB8 big(80, 24, 3, 0);
  draw_text(big, 1, 2, "1.5", {255, 0, 0}, 2);
  int red2 = 0;
  for (size_t i = 0; i < big.data.size(); i += 3) red2 += big.data[i] == 255;
  EXPECT_EQ(red2, 4 * red);
  draw_text(img, -50, -3, "OFF IMAGE 123", {1, 2, 3}, 3);
}

TEST(SceneView, ColourMapEndsAndInstanceColours) {
  const Rgb near = depth_colour(0), far = depth_colour(1);
  EXPECT_GT(near[0], near[2]);  // warm
  EXPECT_GT(far[2], far[0]);    // cool
  EXPECT_EQ(depth_colour(-3), near);
  EXPECT_EQ(depth_colour(7), far);
  std::set<Rgb> distinct;
  for (int k = 0; k < 20; ++k) distinct.insert(instance_colour(k));
  EXPECT_EQ(distinct.size(), 20u);
}

TEST(SceneView, DrawsOutlinesLabelsAndLegend) {
  // Two square instances on a background plane, one to find, one hidden.
  const int W = 200, H = 100;
  DepthImage depth(W, H, 1, 1.5f);
  Image16 seg(W, H, 1, 0);
  for (int y = 10; y < 70; ++y) {
    for (int x = 5; x < 75; ++x) {
      depth(x, y) = 1.2f;
      seg(x, y) = 300;
    }
    for (int x = 105; x < 175; ++x) {
      depth(x, y) = 1.3f;
      seg(x, y) = 7;
    }
  }
  depth(0, 0) = 0;  // no depth
  std::vector<GtInstance> gt(3);
  gt[0].segmentation_id = 300;
  gt[0].occlusion_rate = 0.1;
  gt[1].segmentation_id = 7;
  gt[1].occlusion_rate = 0.8;
  gt[2].segmentation_id = 9;  // not in view
  gt[2].occlusion_rate = 1.0;
  SceneViewOptions o;
  o.scale = 2;
  o.title = "TEST";
  const ImageRGB8 img = draw_scene_view(depth, seg, gt, o);
  EXPECT_GT(img.width, W * 2);
  EXPECT_GT(img.height, H * 2);
  const int title_h = img.height - H * 2;
  auto px = [&](int x, int y) { return Rgb{img(x, y, 0), img(x, y, 1), img(x, y, 2)}; };
  // Interior of a square: the (dimmed) depth colour; its border: the outline colour.
  const Rgb outline0 = instance_colour(0);
  EXPECT_EQ(px(5 * 2, title_h + 20 * 2), outline0);
  EXPECT_EQ(px(6 * 2, title_h + 20 * 2), outline0);                         // thick: to find
  EXPECT_NE(px(105 * 2, title_h + 20 * 2), instance_colour(1));             // hidden: dimmed
  EXPECT_NE(px(106 * 2, title_h + 20 * 2), px(105 * 2, title_h + 20 * 2));  // and thin
  // The background next to the square carries the black halo.
  EXPECT_EQ(px(4 * 2, title_h + 20 * 2), (Rgb{0, 0, 0}));
  // No-depth pixel: grey.
  const Rgb nd = px(0, title_h);
  EXPECT_EQ(nd[0], nd[1]);
  // Colour bar on the right: warm at the top, cool at the bottom.
  bool warm = false, cool = false;
  for (int y = title_h; y < img.height; ++y) {
    for (int x = W * 2; x < img.width; ++x) {
      const Rgb c = px(x, y);
      if (c == depth_colour(0)) warm = true;
      if (c == depth_colour(1)) cool = true;
    }
  }
  EXPECT_TRUE(warm);
  EXPECT_TRUE(cool);
  // Labels: text in the lightened instance colour near the square's centre
  // (40, 40); none with labels off.
  const Rgb c0 = instance_colour(0);
  Rgb text;
  for (int k = 0; k < 3; ++k)
    text[k] = static_cast<uint8_t>(std::lround(c0[k] * 0.65 + 255 * 0.35));
  auto label_ink = [&](const ImageRGB8& im) {
    int n = 0;
    for (int y = title_h + 60; y < title_h + 100; ++y) {
      for (int x = 30; x < 130; ++x) n += Rgb{im(x, y, 0), im(x, y, 1), im(x, y, 2)} == text;
    }
    return n;
  };
  SceneViewOptions no = o;
  no.labels = false;
  EXPECT_GT(label_ink(img), 20);
  EXPECT_EQ(label_ink(draw_scene_view(depth, seg, gt, no)), 0);
}

TEST(SceneView, BadInputThrows) {
  DepthImage d(10, 10, 1, 1.0f);
  EXPECT_THROW(draw_scene_view(d, Image16(9, 10), {}), Error);
  EXPECT_THROW(draw_scene_view(DepthImage(), Image16(), {}), Error);
  SceneViewOptions o;
  o.scale = 0;
  EXPECT_THROW(draw_scene_view(d, Image16(), {}, o), Error);
  EXPECT_NO_THROW(draw_scene_view(d, Image16(), {}));  // no segmentation: depth only
}
