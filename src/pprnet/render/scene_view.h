// pprnet/render/scene_view.h — a picture of a scene a person can read
// (`pprnet view`): depth as a colour map (near = warm, far = cool), each
// instance's visible region outlined in its own colour with its segmentation
// id and occlusion rate printed at the centre of its visible pixels, a title
// line, and a colour bar with the depth range in metres.
//
// Layout (picture pixels, `scale` per depth pixel): a title strip on top,
// the scene below it, the colour bar to the right. Pixels without depth are
// dark grey. Instances to be found (occlusion rate ≤ find_max_occlusion) get
// a bright outline and label; the others a dimmed one.
#pragma once

#include "pprnet/io/png_io.h"
#include "pprnet/io/scene_io.h"
#include "pprnet/draw/bitmap_font.h"
#include "pprnet/draw/raster.h"

#include <string>
#include <vector>

namespace pprnet::render {

struct SceneViewOptions {
  int scale = 2;          ///< picture pixels per depth pixel (1…8)
  double depth_near = 0;  ///< metres, warm end of the colour map;
  double depth_far = 0;   ///<   both 0: the 1st and 99th percentiles of valid depths
  bool labels = true;     ///< print "id rate" next to each visible instance
  int text_scale = 1;     ///< glyph scale of labels (title and legend use 2 when scale ≥ 2)
  double find_max_occlusion = 0.5;  ///< instances up to this rate are "to find" (SPEC §4)
  std::string title;                ///< drawn in the title strip (e.g. the scene name)
};

/// Draws the picture. `segmentation` must match `depth`'s size (it may be
/// empty: no outlines); `gt` gives each segmentation id's occlusion rate (an
/// id missing from gt is outlined in white and labelled "id ?").
/// Throws pprnet::Error when sizes disagree or options are out of range.
ImageRGB8 draw_scene_view(const DepthImage& depth, const Image16& segmentation,
                          const std::vector<GtInstance>& gt, const SceneViewOptions& opts = {});

}  // namespace pprnet::render
