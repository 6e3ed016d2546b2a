#include "pprnet/infer/overlay.h"

#include "pprnet/core/error.h"
#include "pprnet/draw/bitmap_font.h"
#include "pprnet/draw/raster.h"
#include "pprnet/render/scene_view.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace pprnet::infer {
namespace {

using draw::disc;
using draw::line;
using draw::put_pixel;
using draw::Rgb;

}  // namespace

ImageRGB8 draw_overlay(const PredictResult& r, const std::vector<ClassInfo>& classes,
                       const DepthImage* depth, const OverlayOptions& o) {
  PPRNET_CHECK(o.scale >= 1 && o.scale <= 8, "OverlayOptions.scale must be in 1..8, got {}",
               o.scale);
  PPRNET_CHECK(o.point_radius >= 0 && o.axis_thickness >= 1 && o.text_scale >= 1,
               "OverlayOptions: point_radius >= 0, axis_thickness >= 1, text_scale >= 1");
  const Camera& cam = r.camera;
  const int S = o.scale;
  ImageRGB8 img(cam.width * S, cam.height * S, 3, 24);
  if (depth && !depth->empty()) {
    PPRNET_CHECK(depth->width == cam.width && depth->height == cam.height,
                 "overlay: depth image is {}x{} but the camera is {}x{}", depth->width,
                 depth->height, cam.width, cam.height);
    float lo = std::numeric_limits<float>::infinity(), hi = -lo;
    for (float z : depth->data)
      if (z > 0 && std::isfinite(z)) lo = std::min(lo, z), hi = std::max(hi, z);
    const float span = hi > lo ? hi - lo : 1.f;
    for (int y = 0; y < img.height; ++y)
      for (int x = 0; x < img.width; ++x) {
        const float z = (*depth)(x / S, y / S);
        if (!(z > 0 && std::isfinite(z))) continue;
        const auto g = static_cast<uint8_t>(60 + 160 * (1.0 - (z - lo) / span));  // near = light
        put_pixel(img, x, y, {g, g, g});
      }
  }
  auto project = [&](const Vec3& p, Vec2& uv) {
    if (!(p.z() > 1e-6)) return false;
    const Vec2 q = cam.project(p);
    uv = Vec2((q.x() + 0.5) * S, (q.y() + 0.5) * S);
    return std::isfinite(uv.x()) && std::isfinite(uv.y());
  };
  // Points: unassigned first (grey), then members in their instance's colour.
  for (int pass = 0; pass < 2; ++pass)
    for (size_t i = 0; i < r.points.size(); ++i) {
      const int d = i < r.point_detection.size() ? r.point_detection[i] : -1;
      if ((pass == 0) != (d < 0)) continue;
      Vec2 uv;
      if (!project(r.points[i].cast<double>(), uv)) continue;
      disc(img, uv.x(), uv.y(), o.point_radius,
           d < 0 ? Rgb{130, 130, 150} : draw::instance_colour(d));
    }
  // Axes and labels.
  const Rgb axis_colour[3] = {{235, 40, 40}, {40, 220, 40}, {60, 110, 255}};
  for (size_t k = 0; k < r.detections.size(); ++k) {
    const Detection& d = r.detections[k];
    double len = 0.05;
    if (d.class_id >= 0 && d.class_id < static_cast<int>(classes.size()))
      len = 0.5 * classes[d.class_id].diameter;
    Vec2 o2;
    if (!project(d.T_cam_obj.t, o2)) continue;
    for (int a = 0; a < 3; ++a) {
      Vec2 e;
      if (project(d.T_cam_obj * (len * Vec3::Unit(a)), e))
        line(img, o2, e, o.axis_thickness, axis_colour[a]);
    }
    disc(img, o2.x(), o2.y(), o.axis_thickness + 1, draw::instance_colour(static_cast<int>(k)));
    std::string label = d.pick_rank >= 0 ? "#" + std::to_string(d.pick_rank + 1) : "#?";
    if (d.pick_rank >= 0 && !d.pick_feasible) label += "x";
    const int tx = static_cast<int>(o2.x()) + 6, ty = static_cast<int>(o2.y()) - 4 * o.text_scale;
    // A dark box behind the text keeps it readable over any colour.
    const int tw = draw::text_width(label, o.text_scale), th = draw::text_height(o.text_scale);
    for (int y = ty - 1; y <= ty + th; ++y)
      for (int x = tx - 1; x <= tx + tw; ++x) put_pixel(img, x, y, {0, 0, 0});
    draw::draw_text(img, tx, ty, label, {255, 255, 255}, o.text_scale);
  }
  return img;
}

Camera camera_fitting_points(const std::vector<Vec3f>& points, const Pose& T_world_cam, int width,
                             int height) {
  Camera c;
  c.width = width;
  c.height = height;
  c.T_world_cam = T_world_cam;
  double x0 = 1e30, x1 = -1e30, y0 = 1e30, y1 = -1e30, z0 = 1e30, z1 = -1e30;
  for (const auto& p : points) {
    if (!(p.z() > 1e-6) || !p.allFinite()) continue;
    x0 = std::min(x0, double(p.x() / p.z())), x1 = std::max(x1, double(p.x() / p.z()));
    y0 = std::min(y0, double(p.y() / p.z())), y1 = std::max(y1, double(p.y() / p.z()));
    z0 = std::min(z0, double(p.z())), z1 = std::max(z1, double(p.z()));
  }
  if (x1 <= x0 || y1 <= y0) return c;  // nothing usable: the default intrinsics
  const double margin = 0.05;
  const double f =
      std::min(width * (1 - 2 * margin) / (x1 - x0), height * (1 - 2 * margin) / (y1 - y0));
  c.fu = c.fv = f;
  c.cu = 0.5 * width - f * 0.5 * (x0 + x1);
  c.cv = 0.5 * height - f * 0.5 * (y0 + y1);
  c.clip_start = std::max(1e-3, 0.9 * z0);
  c.clip_end = std::max(c.clip_start + 1e-3, 1.1 * z1);
  return c;
}

}  // namespace pprnet::infer
