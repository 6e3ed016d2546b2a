// pprnet/draw/raster.h — drawing into RGB pictures: pixels, filled
// rectangles and discs, thick line segments, colour mixing and the colour
// maps every picture of pprnet uses (depth, instances). All drawing is
// clipped to the image; non-finite or absurd coordinates draw nothing.
// Text: draw/bitmap_font.h; curves: draw/curve_plot.h.
#pragma once

#include "pprnet/geometry/image.h"
#include "pprnet/geometry/types.h"

#include <array>
#include <cstdint>

namespace pprnet::draw {

using Rgb = std::array<uint8_t, 3>;

/// Sets pixel (x, y) when it lies in the image.
void put_pixel(ImageRGB8& img, int x, int y, const Rgb& c);
/// Fills the w×h rectangle with top-left corner (x0, y0).
void fill_rect(ImageRGB8& img, int x0, int y0, int w, int h, const Rgb& c);
/// Fills the disc of radius r pixels centred on (cx, cy).
void disc(ImageRGB8& img, double cx, double cy, int r, const Rgb& c);
/// A segment from a to b, `thickness` pixels wide (round ends).
void line(ImageRGB8& img, Vec2 a, Vec2 b, int thickness, const Rgb& c);

/// c with each channel times f, clamped to [0, 255].
Rgb scale_rgb(const Rgb& c, double f);
/// (1 − t)·a + t·b, rounded.
Rgb mix(const Rgb& a, const Rgb& b, double t);
/// The colour map: t = 0 → near (dark red), 0.5 → green-yellow, 1 → far (dark blue);
/// a turbo-like rainbow, t clamped to [0, 1].
Rgb depth_colour(double t);
/// A distinct bright colour for instance number `k` (golden-ratio hues).
Rgb instance_colour(int k);

}  // namespace pprnet::draw
