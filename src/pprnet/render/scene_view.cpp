#include "pprnet/render/scene_view.h"

#include "pprnet/core/error.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <unordered_map>

namespace pprnet::render {
namespace {

using draw::depth_colour;
using draw::draw_text;
using draw::fill_rect;
using draw::instance_colour;
using draw::mix;
using draw::Rgb;
using draw::scale_rgb;
using draw::text_height;
using draw::text_width;

const Rgb kNoDepth = {38, 38, 42};
const Rgb kPanel = {20, 20, 24};
const Rgb kText = {235, 235, 235};
const Rgb kDimText = {150, 150, 150};

struct Box {
  int x, y, w, h;
  bool overlaps(const Box& o) const {
    return x < o.x + o.w && o.x < x + w && y < o.y + o.h && o.y < y + h;
  }
};

}  // namespace

ImageRGB8 draw_scene_view(const DepthImage& depth, const Image16& seg,
                          const std::vector<GtInstance>& gt, const SceneViewOptions& o) {
  PPRNET_CHECK(depth.width > 0 && depth.height > 0 && depth.channels == 1,
               "draw_scene_view: depth image {}x{}x{} is empty or not one channel", depth.width,
               depth.height, depth.channels);
  const bool have_seg = !seg.empty();
  PPRNET_CHECK(
      !have_seg || (seg.width == depth.width && seg.height == depth.height && seg.channels == 1),
      "draw_scene_view: segmentation {}x{} does not match depth {}x{}", seg.width, seg.height,
      depth.width, depth.height);
  PPRNET_CHECK(o.scale >= 1 && o.scale <= 8, "draw_scene_view: scale {} outside 1…8", o.scale);
  PPRNET_CHECK(o.text_scale >= 1 && o.text_scale <= 8, "draw_scene_view: text_scale {} outside 1…8",
               o.text_scale);
  const int W = depth.width, H = depth.height, S = o.scale;

  // Depth range.
  double znear = o.depth_near, zfar = o.depth_far;
  if (!(znear > 0 && zfar > znear)) {
    std::vector<float> valid;
    for (float z : depth.data) {
      if (z > 0 && std::isfinite(z)) valid.push_back(z);
    }
    if (valid.empty()) {
      znear = 0;
      zfar = 1;
    } else {
      const size_t lo = valid.size() / 100, hi = valid.size() - 1 - valid.size() / 100;
      std::nth_element(valid.begin(), valid.begin() + lo, valid.end());
      znear = valid[lo];
      std::nth_element(valid.begin(), valid.begin() + hi, valid.end());
      zfar = valid[hi];
      if (!(zfar > znear)) zfar = znear + 1e-3;
    }
  }

  // Instances: gt index by segmentation id; visible pixel centroids.
  std::unordered_map<int, size_t> gt_of;
  for (size_t i = 0; i < gt.size(); ++i) gt_of[gt[i].segmentation_id] = i;
  struct Region {
    double sx = 0, sy = 0;
    int64_t n = 0;
  };
  std::unordered_map<int, Region> regions;
  if (have_seg) {
    for (int y = 0; y < H; ++y) {
      for (int x = 0; x < W; ++x) {
        const int id = seg(x, y);
        if (id == 0) continue;
        Region& r = regions[id];
        r.sx += x;
        r.sy += y;
        ++r.n;
      }
    }
  }
  auto colour_of = [&](int id, bool* to_find) {
    const auto it = gt_of.find(id);
    if (it == gt_of.end()) {
      *to_find = true;
      return Rgb{255, 255, 255};
    }
    *to_find = gt[it->second].occlusion_rate <= o.find_max_occlusion;
    const Rgb c = instance_colour(static_cast<int>(it->second));
    return *to_find ? c : mix(c, Rgb{110, 110, 110}, 0.6);
  };

  // Canvas.
  const int ts = S >= 2 ? 2 : 1;  // title/legend glyph scale
  const int title_h = text_height(ts) + 8 * ts;
  const int bar_w = 16 * ts, panel_w = bar_w + text_width("0.000 M", ts) + 14 * ts;
  ImageRGB8 img(W * S + panel_w, H * S + title_h, 3, 0);
  fill_rect(img, 0, 0, img.width, img.height, kPanel);

  // Depth colours (dimmed a little so outlines stand out), no-depth grey.
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const float z = depth(x, y);
      const Rgb c = z > 0 ? scale_rgb(depth_colour((z - znear) / (zfar - znear)), 0.85) : kNoDepth;
      fill_rect(img, x * S, title_h + y * S, S, S, c);
    }
  }
  // Outlines: a pixel with a 4-neighbour of another id is a boundary pixel;
  // instance side in the instance's colour, bin/background side black (a
  // halo). Instances to be found get a line twice as thick (inward).
  if (have_seg) {
    std::vector<uint8_t> boundary(static_cast<size_t>(W) * H, 0);
    for (int y = 0; y < H; ++y) {
      for (int x = 0; x < W; ++x) {
        const int id = seg(x, y);
        boundary[static_cast<size_t>(y) * W + x] =
            (x > 0 && seg(x - 1, y) != id) || (x + 1 < W && seg(x + 1, y) != id) ||
            (y > 0 && seg(x, y - 1) != id) || (y + 1 < H && seg(x, y + 1) != id);
      }
    }
    auto is_boundary = [&](int x, int y) {
      return x >= 0 && y >= 0 && x < W && y < H && boundary[static_cast<size_t>(y) * W + x];
    };
    for (int y = 0; y < H; ++y) {
      for (int x = 0; x < W; ++x) {
        const int id = seg(x, y);
        bool to_find = false;
        const Rgb c = id == 0 ? Rgb{0, 0, 0} : colour_of(id, &to_find);
        bool paint = is_boundary(x, y);
        if (!paint && id != 0 && to_find) {
          paint = is_boundary(x - 1, y) || is_boundary(x + 1, y) || is_boundary(x, y - 1) ||
                  is_boundary(x, y + 1);
        }
        if (paint) fill_rect(img, x * S, title_h + y * S, S, S, c);
      }
    }
  }
  // Labels: "id rate" on a dark box at the visible centroid; nudged down
  // (then up) when it would overlap an earlier label.
  if (have_seg && o.labels) {
    std::vector<std::pair<int, Region>> order(regions.begin(), regions.end());
    std::sort(order.begin(), order.end(),
              [](const auto& a, const auto& b) { return a.second.n > b.second.n; });
    std::vector<Box> placed;
    const int th = text_height(o.text_scale), pad = o.text_scale;
    for (const auto& [id, r] : order) {
      const auto it = gt_of.find(id);
      const std::string text = it == gt_of.end()
                                   ? fmt::format("{} ?", id)
                                   : fmt::format("{} {:.2f}", id, gt[it->second].occlusion_rate);
      const int tw = text_width(text, o.text_scale);
      const int cx = static_cast<int>(std::lround(r.sx / r.n * S + S / 2.0));
      const int cy = title_h + static_cast<int>(std::lround(r.sy / r.n * S + S / 2.0));
      Box b{cx - tw / 2 - pad, cy - th / 2 - pad, tw + 2 * pad, th + 2 * pad};
      b.x = std::clamp(b.x, 0, W * S - b.w);
      b.y = std::clamp(b.y, title_h, title_h + H * S - b.h);
      const int y0 = b.y;
      for (int attempt = 1; attempt < 12; ++attempt) {
        const bool clash =
            std::any_of(placed.begin(), placed.end(), [&](const Box& p) { return p.overlaps(b); });
        if (!clash) break;
        const int step = (attempt + 1) / 2 * (b.h + 1) * (attempt % 2 ? 1 : -1);
        b.y = std::clamp(y0 + step, title_h, title_h + H * S - b.h);
      }
      placed.push_back(b);
      bool to_find = false;
      const Rgb c = colour_of(id, &to_find);
      fill_rect(img, b.x, b.y, b.w, b.h, Rgb{0, 0, 0});
      // Instance colour, lightened for contrast on the black box.
      draw_text(img, b.x + pad, b.y + pad, text,
                to_find ? mix(c, Rgb{255, 255, 255}, 0.35) : kDimText, o.text_scale);
    }
  }

  // Title strip.
  int to_find = 0, in_view = 0;
  for (const auto& g : gt) {
    in_view += regions.count(g.segmentation_id) > 0;
    to_find += g.occlusion_rate <= o.find_max_occlusion;
  }
  std::string title = o.title.empty() ? "" : o.title + "   ";
  title += fmt::format("{} INSTANCES, {} VISIBLE, {} TO FIND (RATE <= {:.2f}, THICK OUTLINE)",
                       gt.size(), in_view, to_find, o.find_max_occlusion);
  if (o.labels && have_seg) title += "  LABELS: ID RATE";
  // Shrink the title rather than cut it.
  const int title_scale = text_width(title, ts) + 8 * ts <= img.width ? ts : 1;
  draw_text(img, 4 * ts, 4 * ts + (text_height(ts) - text_height(title_scale)) / 2, title, kText,
            title_scale);

  // Colour bar: near (top) to far (bottom), ticks every fifth.
  const int bx = W * S + 6 * ts, by0 = title_h + text_height(ts) + 10 * ts;
  const int by1 = title_h + H * S - text_height(ts) - 10 * ts;
  draw_text(img, bx, title_h + 2 * ts, "NEAR", kText, ts);
  draw_text(img, bx, by1 + 6 * ts, "FAR", kText, ts);
  for (int y = by0; y <= by1; ++y) {
    const double t = static_cast<double>(y - by0) / std::max(1, by1 - by0);
    fill_rect(img, bx, y, bar_w, 1, depth_colour(t));
  }
  for (int k = 0; k <= 5; ++k) {
    const double t = k / 5.0;
    const int y = by0 + static_cast<int>(std::lround(t * (by1 - by0)));
    fill_rect(img, bx + bar_w, y, 3 * ts, ts, kText);
    draw_text(img, bx + bar_w + 5 * ts, y - text_height(ts) / 2,
              fmt::format("{:.3f} M", znear + t * (zfar - znear)), kText, ts);
  }
  return img;
}

}  // namespace pprnet::render
