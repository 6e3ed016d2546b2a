#include "pprnet/data/sensor_fit.h"

#include "pprnet/core/error.h"
#include "pprnet/core/progress.h"
#include "pprnet/data/generate.h"
#include "pprnet/io/scene_io.h"
#include "pprnet/render/primitives.h"
#include "pprnet/render/renderer.h"
#include "pprnet/sim/pile.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

namespace pprnet::data {
namespace {

using json = nlohmann::json;

bool reference_missing(const ImageRGB8& img, int x, int y) {
  const uint8_t* p = &img.data[(static_cast<size_t>(y) * img.width + x) * 4];
  return p[3] < 128 || (p[0] >= 240 && p[1] >= 240 && p[2] >= 240);
}
double lightness(const ImageRGB8& img, int x, int y) {
  const uint8_t* p = &img.data[(static_cast<size_t>(y) * img.width + x) * 4];
  return 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
}

// Pearson correlation of the picture's lightness with our depth, over pixels
// valid in both, for reference column c = our column c + offset.
double alignment_correlation(const ImageRGB8& ref, const DepthImage& ideal, int offset) {
  double n = 0, sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
  for (int y = 0; y < ref.height; ++y) {
    for (int x = 0; x < ref.width; ++x) {
      const double z = ideal(x + offset, y);
      if (!(z > 0) || reference_missing(ref, x, y)) continue;
      const double l = lightness(ref, x, y);
      n += 1;
      sx += z;
      sy += l;
      sxx += z * z;
      syy += l * l;
      sxy += z * l;
    }
  }
  if (n < 2) return 0;
  const double cov = sxy / n - (sx / n) * (sy / n);
  const double vx = sxx / n - (sx / n) * (sx / n), vy = syy / n - (sy / n) * (sy / n);
  return vx > 0 && vy > 0 ? cov / std::sqrt(vx * vy) : 0;
}

}  // namespace

SensorFitResult fit_sensor_model(const SensorFitOptions& opt) {
  PPRNET_CHECK(!opt.gt_file.empty(), "sensor fit: no ground-truth file given (--gt)");
  PPRNET_CHECK(!opt.objects.empty(), "sensor fit: no object given (--object or --mesh)");
  PPRNET_CHECK(!opt.reference_png.empty(), "sensor fit: no reference picture given (--reference)");
  PPRNET_CHECK(!opt.baselines_m.empty() && !opt.angles_deg.empty() && !opt.windows_px.empty() &&
                   !opt.supports.empty() && !opt.tolerances_m.empty(),
               "sensor fit: a search grid is empty");
  PPRNET_CHECK(opt.rounds >= 1, "sensor fit: rounds {} must be ≥ 1", opt.rounds);
  const Camera& cam = opt.camera;
  cam.validate("sensor fit camera");

  // The reference pictures.
  const ImageRGB8 ref = io::read_png_rgba(opt.reference_png);
  PPRNET_CHECK(ref.width <= cam.width && ref.height == cam.height,
               "{}: picture {}x{} does not fit the camera image {}x{} (same height, at most as "
               "wide)",
               opt.reference_png, ref.width, ref.height, cam.width, cam.height);
  ImageRGB8 ref_gt;
  if (!opt.reference_gt_png.empty()) {
    ref_gt = io::read_png_rgba(opt.reference_gt_png);
    PPRNET_CHECK(ref_gt.width == ref.width && ref_gt.height == ref.height,
                 "{}: picture {}x{} differs in size from {} ({}x{})", opt.reference_gt_png,
                 ref_gt.width, ref_gt.height, opt.reference_png, ref.width, ref.height);
  }

  // The scene, rendered once (ideal depth + normals).
  const std::vector<GtInstance> gt = io::read_ground_truth(opt.gt_file);
  render::Renderer renderer;
  std::vector<int> handles;
  for (size_t i = 0; i < opt.objects.size(); ++i)
    handles.push_back(
        renderer.add_mesh(resolve_object(opt.objects[i], static_cast<int>(i)).part.mesh));
  if (opt.backdrop == Backdrop::kFloor) renderer.set_bin(render::make_quad(2.0, 2.0));
  if (opt.backdrop == Backdrop::kTote) renderer.set_bin(sim::tote_mesh(sim::ToteOptions{}));
  for (size_t i = 0; i < gt.size(); ++i) {
    const int cls = gt[i].class_id < 0 ? 0 : gt[i].class_id;
    PPRNET_CHECK(cls < static_cast<int>(handles.size()),
                 "{}: entry {} has class {}, but only {} object(s) were given", opt.gt_file, i, cls,
                 handles.size());
    renderer.add_instance(handles[cls], gt[i].T_world_obj, static_cast<int>(i) + 1);
  }
  render::RenderOptions ro;
  ro.compute_occlusion = false;
  ro.compute_normals = true;
  const render::RenderResult rr = renderer.render(cam, ro);

  SensorFitResult res;
  res.reference_width = ref.width;
  res.reference_height = ref.height;
  const ImageRGB8& align_pic = ref_gt.empty() ? ref : ref_gt;
  double best_corr = -2;
  for (int off = 0; off <= cam.width - ref.width; ++off) {
    const double c = alignment_correlation(align_pic, rr.depth, off);
    res.alignment_correlation.push_back(c);
    if (c > best_corr) {
      best_corr = c;
      res.column_offset = off;
    }
  }
  for (int x = 0; x < cam.width; ++x)
    if (x < res.column_offset || x >= res.column_offset + ref.width)
      res.missing_columns.push_back(x);

  const int w = ref.width, h = ref.height, off = res.column_offset;
  const double npix = static_cast<double>(w) * h;
  int64_t ref_missing = 0, ideal_missing = 0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      ref_missing += reference_missing(ref, x, y);
      ideal_missing += !(rr.depth(x + off, y) > 0);
    }
  }
  res.reference_missing_fraction = ref_missing / npix;
  res.ideal_missing_fraction = ideal_missing / npix;

  auto evaluate = [&](const render::SensorModelOptions& so, DepthImage* keep) {
    SensorFitCandidate c;
    c.sensor = so;
    c.baseline_length_m = std::hypot(so.baseline_m.x(), so.baseline_m.y());
    c.baseline_angle_deg = std::atan2(so.baseline_m.y(), so.baseline_m.x()) * 180.0 / M_PI;
    if (c.baseline_angle_deg < 0) c.baseline_angle_deg += 360;
    Image<uint8_t> lit;
    if (so.model == render::SensorKind::kStructuredLight)
      lit = renderer.lit_mask(cam, rr.depth, rr.normals, render::sensor_emitters(so),
                              so.shadow_epsilon_m);
    DepthImage noisy = render::apply_sensor_model(rr.depth, rr.normals, cam, so, lit);
    int64_t ours = 0, both = 0, either = 0;
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const bool a = !(noisy(x + off, y) > 0), b = reference_missing(ref, x, y);
        ours += a;
        both += a && b;
        either += a || b;
      }
    }
    c.missing_fraction = ours / npix;
    c.iou = either > 0 ? static_cast<double>(both) / either : 1.0;
    c.score = c.iou - std::abs(c.missing_fraction - res.reference_missing_fraction);
    if (keep) *keep = std::move(noisy);
    return c;
  };

  render::SensorModelOptions band;  // today's defaults
  res.band = evaluate(band, nullptr);

  render::SensorModelOptions cur = opt.base;
  cur.model = render::SensorKind::kStructuredLight;
  cur.seed = 0;
  const int64_t per_round =
      static_cast<int64_t>(opt.baselines_m.size() * opt.angles_deg.size()) +
      static_cast<int64_t>(opt.windows_px.size() * opt.supports.size() * opt.tolerances_m.size());
  Progress progress("sensor fit", per_round * opt.rounds, "candidates");
  progress.set_enabled(opt.progress);
  res.best = evaluate(cur, nullptr);
  res.candidates.push_back(res.best);
  auto consider = [&](const render::SensorModelOptions& so) {
    SensorFitCandidate c = evaluate(so, nullptr);
    res.candidates.push_back(c);
    if (c.score > res.best.score) res.best = c;
    progress.tick(
        1, fmt::format("best IoU {:.3f}, missing {:.1f}% (reference {:.1f}%)", res.best.iou,
                       100 * res.best.missing_fraction, 100 * res.reference_missing_fraction));
  };
  for (int round = 0; round < opt.rounds; ++round) {
    cur = res.best.sensor;
    for (double L : opt.baselines_m) {
      for (double a : opt.angles_deg) {
        render::SensorModelOptions so = cur;
        so.baseline_m = Vec3(L * std::cos(a * M_PI / 180.0), L * std::sin(a * M_PI / 180.0),
                             cur.baseline_m.z());
        consider(so);
      }
    }
    cur = res.best.sensor;
    for (int win : opt.windows_px) {
      for (double s : opt.supports) {
        for (double t : opt.tolerances_m) {
          render::SensorModelOptions so = cur;
          so.window_px = win;
          so.window_support = s;
          so.window_tol_m = t;
          consider(so);
        }
      }
    }
  }
  progress.finish();

  if (!opt.picture_png.empty()) {
    DepthImage noisy;
    evaluate(res.best.sensor, &noisy);
    ImageRGB8 pic(w, h, 3, 0);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const bool a = !(noisy(x + off, y) > 0), b = reference_missing(ref, x, y);
        uint8_t* p = &pic.data[(static_cast<size_t>(y) * w + x) * 3];
        const uint8_t rgb[4][3] = {{40, 40, 40}, {230, 60, 50}, {60, 140, 240}, {255, 255, 255}};
        const int k = (a ? 1 : 0) + (b ? 2 : 0);  // 1 ours only, 2 theirs only, 3 both
        p[0] = rgb[k][0];
        p[1] = rgb[k][1];
        p[2] = rgb[k][2];
      }
    }
    io::write_png_rgb(opt.picture_png, pic);
  }
  return res;
}

json sensor_fit_json(const SensorFitResult& r) {
  auto cand = [](const SensorFitCandidate& c) {
    return json{{"sensor", sensor_options_json(c.sensor)},
                {"baseline_length_m", c.baseline_length_m},
                {"baseline_angle_deg", c.baseline_angle_deg},
                {"missing_fraction", c.missing_fraction},
                {"iou", c.iou},
                {"score", c.score}};
  };
  json cands = json::array();
  for (const auto& c : r.candidates) cands.push_back(cand(c));
  return {{"reference",
           {{"width", r.reference_width},
            {"height", r.reference_height},
            {"missing_fraction", r.reference_missing_fraction}}},
          {"alignment",
           {{"column_offset", r.column_offset},
            {"correlation", r.alignment_correlation},
            {"missing_columns", r.missing_columns}}},
          {"ideal_missing_fraction", r.ideal_missing_fraction},
          {"band", cand(r.band)},
          {"best", cand(r.best)},
          {"candidates", cands}};
}

}  // namespace pprnet::data
