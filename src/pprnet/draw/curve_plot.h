// pprnet/draw/curve_plot.h — the training-curve picture (PNG) of a run:
// loss against training step, one line per series, log-scaled y axis (or
// any series against any x on a linear axis: CurveAxes).
#pragma once

#include "pprnet/geometry/image.h"

#include <array>
#include <string>
#include <vector>

namespace pprnet::draw {

struct CurveSeries {
  std::string label;
  std::array<uint8_t, 3> colour{0, 0, 0};
  std::vector<double> x, y;  ///< step, value (non-positive / non-finite values are skipped)
};

/// How the axes are drawn: the default is a loss curve (log y against step).
struct CurveAxes {
  std::string x_label = "STEP";
  bool log_y = true;  ///< false: linear y from 0 to max(1, largest value) (APs, shares)
};

/// Draws the series into a width×height RGB image with axes, ticks and a legend.
ImageRGB8 plot_curves(const std::vector<CurveSeries>& series, const std::string& title,
                      int width = 800, int height = 500, const CurveAxes& axes = {});

/// plot_curves, written atomically as PNG.
void write_curve_png(const std::string& path, const std::vector<CurveSeries>& series,
                     const std::string& title, const CurveAxes& axes = {});

}  // namespace pprnet::draw
