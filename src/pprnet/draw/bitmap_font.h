// pprnet/draw/bitmap_font.h — a tiny built-in 5×7 bitmap font for labels
// drawn into pictures (pprnet view). Covers digits, A–Z (lower case is drawn
// as upper case) and  . , : ; - + _ / < > = % # ( ) [ ] * ' ! ? and space;
// other characters are drawn as '?'.
#pragma once

#include "pprnet/draw/raster.h"
#include "pprnet/geometry/image.h"

#include <array>
#include <cstdint>
#include <string>

namespace pprnet::draw {

constexpr int kGlyphWidth = 5;    ///< pixels, at scale 1
constexpr int kGlyphHeight = 7;   ///< pixels, at scale 1
constexpr int kGlyphAdvance = 6;  ///< pixels between character origins, at scale 1


/// Width and height in pixels of `text` drawn at `scale` (one line).
int text_width(const std::string& text, int scale = 1);
inline int text_height(int scale = 1) { return kGlyphHeight * scale; }

/// Draws `text` with its top-left corner at (x, y) into an RGB image
/// (clipped to the image). Returns the x just after the text.
int draw_text(ImageRGB8& img, int x, int y, const std::string& text, const Rgb& colour,
              int scale = 1);

/// True when the glyph of `c` has its pixel (col, row) set (for tests).
bool glyph_pixel(char c, int col, int row);

}  // namespace pprnet::draw
