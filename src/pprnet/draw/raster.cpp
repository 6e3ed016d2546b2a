#include "pprnet/draw/raster.h"

#include <algorithm>
#include <cmath>

namespace pprnet::draw {

void put_pixel(ImageRGB8& img, int x, int y, const Rgb& c) {
  if (x < 0 || y < 0 || x >= img.width || y >= img.height) return;
  for (int k = 0; k < 3; ++k) img(x, y, k) = c[k];
}

void fill_rect(ImageRGB8& img, int x0, int y0, int w, int h, const Rgb& c) {
  for (int y = std::max(0, y0); y < std::min(img.height, y0 + h); ++y)
    for (int x = std::max(0, x0); x < std::min(img.width, x0 + w); ++x)
      for (int k = 0; k < 3; ++k) img(x, y, k) = c[k];
}

void disc(ImageRGB8& img, double cx, double cy, int r, const Rgb& c) {
  if (!std::isfinite(cx) || !std::isfinite(cy) || std::abs(cx) > 1e7 || std::abs(cy) > 1e7) return;
  const int x0 = static_cast<int>(std::floor(cx)), y0 = static_cast<int>(std::floor(cy));
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx)
      if (dx * dx + dy * dy <= r * r) put_pixel(img, x0 + dx, y0 + dy, c);
}

void line(ImageRGB8& img, Vec2 a, Vec2 b, int thickness, const Rgb& c) {
  const double len = (b - a).norm();
  if (!std::isfinite(len) || len > 1e5) return;
  const int steps = std::max(1, static_cast<int>(std::ceil(len * 2)));
  for (int s = 0; s <= steps; ++s) {
    const Vec2 p = a + (b - a) * (static_cast<double>(s) / steps);
    disc(img, p.x(), p.y(), std::max(0, thickness / 2), c);
  }
}

Rgb scale_rgb(const Rgb& c, double f) {
  return {static_cast<uint8_t>(std::clamp(c[0] * f, 0.0, 255.0)),
          static_cast<uint8_t>(std::clamp(c[1] * f, 0.0, 255.0)),
          static_cast<uint8_t>(std::clamp(c[2] * f, 0.0, 255.0))};
}

Rgb mix(const Rgb& a, const Rgb& b, double t) {
  Rgb r;
  for (int k = 0; k < 3; ++k) r[k] = static_cast<uint8_t>(std::lround(a[k] * (1 - t) + b[k] * t));
  return r;
}

Rgb depth_colour(double t) {
  // Anchors of a turbo-like rainbow, near (t = 0) to far (t = 1).
  static const double kT[] = {0.0, 0.12, 0.27, 0.42, 0.55, 0.68, 0.82, 1.0};
  static const Rgb kC[] = {{122, 4, 3},    {215, 50, 10},  {250, 140, 35}, {225, 220, 55},
                           {130, 250, 90}, {30, 210, 200}, {60, 120, 230}, {48, 18, 90}};
  t = std::clamp(std::isfinite(t) ? t : 1.0, 0.0, 1.0);
  int i = 0;
  while (i < 6 && t > kT[i + 1]) ++i;
  return mix(kC[i], kC[i + 1], (t - kT[i]) / (kT[i + 1] - kT[i]));
}

Rgb instance_colour(int k) {
  const double h = std::fmod(0.13 + 0.6180339887 * k, 1.0) * 6.0;
  const double s = 0.75, v = 1.0;
  const int i = static_cast<int>(h);
  const double f = h - i, p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  double r, g, b;
  switch (i % 6) {
    case 0:
      r = v, g = t, b = p;
      break;
    case 1:
      r = q, g = v, b = p;
      break;
    case 2:
      r = p, g = v, b = t;
      break;
    case 3:
      r = p, g = q, b = v;
      break;
    case 4:
      r = t, g = p, b = v;
      break;
    default:
      r = v, g = p, b = q;
      break;
  }
  return {static_cast<uint8_t>(255 * r), static_cast<uint8_t>(255 * g),
          static_cast<uint8_t>(255 * b)};
}

}  // namespace pprnet::draw
