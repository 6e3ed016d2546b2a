// pprnet/infer/overlay.h — the picture a person checks first after a
// prediction (`pprnet predict --overlay out.png`).
//
// Drawn in the camera's image (`result.camera`, `scale` picture pixels per
// image pixel): the depth image as a grey map (near = light) when given,
// else a dark background; the network's N points projected as small dots —
// grey when they belong to no detection, else in their detection's colour
// (draw::instance_colour); each detection's pose as projected axes from
// its origin (x red, y green, z blue, length = half the class diameter);
// and next to each detection its pick rank + 1 ("#1" = pick first; "x" when
// no pick order was planned or the pick is infeasible: "#3x"). The points
// coloured are the resampled ones the network saw (not every cloud point).
#pragma once

#include "pprnet/infer/detect.h"
#include "pprnet/io/png_io.h"

#include <vector>

namespace pprnet::infer {

struct OverlayOptions {
  int scale = 2;           ///< picture pixels per camera pixel (1…8)
  int point_radius = 1;    ///< dot radius in picture pixels
  int axis_thickness = 2;  ///< picture pixels
  int text_scale = 2;      ///< glyph scale of the rank labels
};

/// `depth` may be null or empty (cloud input); when given it must have the
/// camera's size. Throws pprnet::Error on bad sizes or options.
ImageRGB8 draw_overlay(const PredictResult& result, const std::vector<ClassInfo>& classes,
                       const DepthImage* depth, const OverlayOptions& options = {});

/// A camera that sees every point (for clouds given without intrinsics):
/// the given camera's T_world_cam, focal length and principal point chosen
/// so that the points' x/z and y/z ranges fill a width × height image.
Camera camera_fitting_points(const std::vector<Vec3f>& points, const Pose& T_world_cam,
                             int width = 640, int height = 480);

}  // namespace pprnet::infer
