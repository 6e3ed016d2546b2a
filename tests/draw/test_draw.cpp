// Drawing into pictures (draw/): raster primitives clip and colour what they
// should, the font writes text, curve plots show their series.
#include "pprnet/core/error.h"
#include "pprnet/draw/bitmap_font.h"
#include "pprnet/draw/curve_plot.h"
#include "pprnet/draw/raster.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace pprnet::draw {
namespace {

size_t count(const ImageRGB8& img, const Rgb& c) {
  size_t n = 0;
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x)
      n += img(x, y, 0) == c[0] && img(x, y, 1) == c[1] && img(x, y, 2) == c[2];
  return n;
}

TEST(Raster, PrimitivesClipToTheImage) {
  ImageRGB8 img(20, 10, 3, 0);
  const Rgb red{255, 0, 0};
  fill_rect(img, -5, -5, 10, 8, red);  // the visible part: 5 × 3
  EXPECT_EQ(count(img, red), 15u);
  put_pixel(img, 20, 0, red);  // outside: nothing
  put_pixel(img, -1, 3, red);
  EXPECT_EQ(count(img, red), 15u);
  ImageRGB8 d(21, 21, 3, 0);
  disc(d, 10.5, 10.5, 3, red);
  const size_t n = count(d, red);
  EXPECT_GT(n, 20u);  // ≈ π r² = 28
  EXPECT_LT(n, 40u);
  disc(d, 1e300, 5, 3, red);  // absurd centres draw nothing
  disc(d, std::numeric_limits<double>::quiet_NaN(), 5, 3, red);
  EXPECT_EQ(count(d, red), n);
}

TEST(Raster, LinesJoinTheirEndsAndIgnoreNonFiniteOnes) {
  ImageRGB8 img(30, 30, 3, 0);
  const Rgb g{0, 255, 0};
  line(img, Vec2(2, 2), Vec2(27, 2), 1, g);
  EXPECT_EQ(img(2, 2, 1), 255);
  EXPECT_EQ(img(27, 2, 1), 255);
  EXPECT_EQ(img(15, 2, 1), 255);
  EXPECT_EQ(img(15, 5, 1), 0);
  const size_t before = count(img, g);
  line(img, Vec2(0, 0), Vec2(std::numeric_limits<double>::infinity(), 3), 1, g);
  EXPECT_EQ(count(img, g), before);
}

TEST(Raster, ColourMapsAreDistinctAndClamped) {
  EXPECT_EQ(depth_colour(-1.0), depth_colour(0.0));
  EXPECT_EQ(depth_colour(2.0), depth_colour(1.0));
  EXPECT_NE(depth_colour(0.0), depth_colour(1.0));
  EXPECT_EQ(depth_colour(std::numeric_limits<double>::quiet_NaN()), depth_colour(1.0));
  for (int k = 0; k < 8; ++k) EXPECT_NE(instance_colour(k), instance_colour(k + 1));
  EXPECT_EQ(mix(Rgb{0, 0, 0}, Rgb{200, 100, 50}, 0.5), (Rgb{100, 50, 25}));
  EXPECT_EQ(scale_rgb(Rgb{200, 100, 0}, 2.0), (Rgb{255, 200, 0}));
}

TEST(Font, TextIsDrawnWhereItIsMeasured) {
  ImageRGB8 img(80, 20, 3, 0);
  const Rgb white{255, 255, 255};
  const int end = draw_text(img, 2, 3, "AP 0.9", white, 2);
  const int w = text_width("AP 0.9", 2);  // the ink; the return value is the next pen position
  EXPECT_EQ(end, 2 + w + 2 * (kGlyphAdvance - kGlyphWidth));
  size_t inside = 0;
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x) {
      const bool lit = img(x, y, 0) == 255;
      if (lit && (x < 2 || x >= 2 + w || y < 3 || y >= 3 + text_height(2))) ADD_FAILURE() << x << "," << y;
      inside += lit;
    }
  EXPECT_GT(inside, 30u);
  draw_text(img, 75, 15, "CLIPPED", white, 3);  // partly outside: no crash, clipped
}

TEST(CurvePlot, SeriesAppearInTheirColourAndNonFiniteValuesAreSkipped) {
  CurveSeries a{"train", {200, 30, 30}, {0, 10, 20, 30}, {5.0, 2.0, 1.0, 0.5}};
  CurveSeries b{"val", {30, 30, 200}, {0, 10, 20, 30},
                {std::numeric_limits<double>::quiet_NaN(), 3.0, -1.0, 0.8}};
  const ImageRGB8 img = plot_curves({a, b}, "LOSS", 400, 250);
  EXPECT_EQ(img.width, 400);
  EXPECT_EQ(img.height, 250);
  EXPECT_GT(count(img, a.colour), 50u);
  EXPECT_GT(count(img, b.colour), 20u);
  CurveAxes lin;
  lin.x_label = "MINUTES";
  lin.log_y = false;
  const ImageRGB8 ap = plot_curves({{"AP", {0, 120, 0}, {0, 30, 60}, {0.2, 0.6, 0.7}}}, "AP", 300,
                                   200, lin);
  EXPECT_GT(count(ap, Rgb{0, 120, 0}), 20u);
  // Nothing to draw still gives a picture (axes, title).
  EXPECT_EQ(plot_curves({}, "EMPTY", 120, 80).width, 120);
  EXPECT_THROW(plot_curves({}, "TINY", 60, 40), Error);  // no room for the frame
  EXPECT_THROW(plot_curves({}, "NEGATIVE", -5, 300), Error);
}

}  // namespace
}  // namespace pprnet::draw
