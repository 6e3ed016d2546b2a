#include "pprnet/draw/curve_plot.h"

#include "pprnet/core/error.h"

#include "pprnet/draw/bitmap_font.h"
#include "pprnet/draw/raster.h"
#include "pprnet/io/png_io.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>

namespace pprnet::draw {

namespace {

/// A segment in plot coordinates (pixels).
void seg(ImageRGB8& img, double x0, double y0, double x1, double y1, const Rgb& c, int thick = 1) {
  draw::line(img, Vec2(x0, y0), Vec2(x1, y1), thick, c);
}

}  // namespace

ImageRGB8 plot_curves(const std::vector<CurveSeries>& series, const std::string& title, int W,
                      int H, const CurveAxes& axes) {
  // The frame takes 90 × 75 pixels; below 100 × 80 nothing fits.
  PPRNET_CHECK(W >= 100 && H >= 80 && W <= kMaxImageSide && H <= kMaxImageSide,
               "curve plot: size {}x{} outside 100x80 ... {}x{}", W, H, kMaxImageSide,
               kMaxImageSide);
  ImageRGB8 img(W, H, 3, 255);
  const int left = 70, right = 20, top = 30, bottom = 45;
  const int pw = W - left - right, ph = H - top - bottom;
  double xmin = std::numeric_limits<double>::max(), xmax = -xmin;
  double ymin = xmin, ymax = -xmin;
  for (const auto& s : series)
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!(s.y[i] > 0 || (!axes.log_y && s.y[i] == 0)) || !std::isfinite(s.y[i]) ||
          !std::isfinite(s.x[i]))
        continue;
      xmin = std::min(xmin, s.x[i]);
      xmax = std::max(xmax, s.x[i]);
      ymin = std::min(ymin, s.y[i]);
      ymax = std::max(ymax, s.y[i]);
    }
  const std::array<uint8_t, 3> black{0, 0, 0}, grey{210, 210, 210};
  draw_text(img, left, 8, title, black, 2);
  if (xmin > xmax) {
    draw_text(img, left + 10, top + ph / 2, "no data yet", black, 2);
    return img;
  }
  if (xmax == xmin) xmax = xmin + 1;
  auto X = [&](double x) { return left + (x - xmin) / (xmax - xmin) * pw; };
  std::function<double(double)> Y;
  if (axes.log_y) {
    double ly0 = std::floor(std::log10(ymin)), ly1 = std::ceil(std::log10(ymax));
    if (ly1 == ly0) ly1 = ly0 + 1;
    Y = [=](double y) { return top + ph - (std::log10(y) - ly0) / (ly1 - ly0) * ph; };
    // Grid and y labels at each decade (and 2, 5 within it when there are few).
    for (int d = static_cast<int>(ly0); d <= static_cast<int>(ly1); ++d) {
      for (double m : {1.0, 2.0, 5.0}) {
        const double v = m * std::pow(10.0, d);
        if (std::log10(v) > ly1 + 1e-9) break;
        const double y = Y(v);
        seg(img, left, y, left + pw, y, grey);
        if (m == 1.0 || ly1 - ly0 <= 2)
          draw_text(img, 4, static_cast<int>(y) - 3, fmt::format("{:.3g}", v), black);
      }
    }
  } else {
    const double y1 = std::max(1.0, ymax);
    Y = [=](double y) { return top + ph - y / y1 * ph; };
    for (int i = 0; i <= 10; ++i) {
      const double v = y1 * i / 10.0;
      seg(img, left, Y(v), left + pw, Y(v), grey);
      if (i % 2 == 0)
        draw_text(img, 4, static_cast<int>(Y(v)) - 3, fmt::format("{:.2g}", v), black);
    }
  }
  // X ticks: 5 intervals.
  for (int i = 0; i <= 5; ++i) {
    const double v = xmin + (xmax - xmin) * i / 5.0;
    const double x = X(v);
    seg(img, x, top + ph, x, top + ph + 4, black);
    const std::string lab = fmt::format("{:.0f}", v);
    draw_text(img, static_cast<int>(x) - text_width(lab) / 2, top + ph + 8, lab,
                      black);
  }
  draw_text(img, left + pw / 2 - text_width(axes.x_label) / 2, H - 16,
                    axes.x_label, black);
  seg(img, left, top, left, top + ph, black);
  seg(img, left, top + ph, left + pw, top + ph, black);
  // Series and legend.
  int ly = top + 6;
  for (const auto& s : series) {
    bool have_prev = false;
    double px = 0, py = 0;
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!(s.y[i] > 0 || (!axes.log_y && s.y[i] == 0)) || !std::isfinite(s.y[i])) continue;
      const double x = X(s.x[i]), y = Y(s.y[i]);
      if (have_prev) seg(img, px, py, x, y, s.colour, 2);
      else put_pixel(img, static_cast<int>(x), static_cast<int>(y), s.colour);
      px = x;
      py = y;
      have_prev = true;
    }
    seg(img, left + pw - 150, ly + 3, left + pw - 130, ly + 3, s.colour, 3);
    draw_text(img, left + pw - 124, ly, s.label, black);
    ly += 12;
  }
  return img;
}

void write_curve_png(const std::string& path, const std::vector<CurveSeries>& series,
                     const std::string& title, const CurveAxes& axes) {
  io::write_png_rgb(path, plot_curves(series, title, 800, 500, axes));
}

}  // namespace pprnet::draw
