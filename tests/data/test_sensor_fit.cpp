// data::fit_sensor_model recovers the parameters that made a synthetic
// reference picture (same scene, known sensor, one column cut off).
#include "pprnet/data/sensor_fit.h"

#include "pprnet/core/error.h"
#include "pprnet/io/scene_io.h"
#include "pprnet/render/primitives.h"
#include "pprnet/render/renderer.h"
#include "pprnet/sim/parts.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <random>

using namespace pprnet;
namespace fs = std::filesystem;

namespace {

// Lightness grows with depth (like viridis); no depth = white.
ImageRGB8 picture(const DepthImage& d, int first_col, double z0, double z1) {
  ImageRGB8 p(d.width - first_col, d.height, 3, 255);
  for (int y = 0; y < d.height; ++y) {
    for (int x = first_col; x < d.width; ++x) {
      const double z = d(x, y);
      if (!(z > 0)) continue;
      const uint8_t g =
          static_cast<uint8_t>(std::clamp(20 + 200 * (z - z0) / (z1 - z0), 0.0, 230.0));
      for (int c = 0; c < 3; ++c) p(x - first_col, y, c) = g;
    }
  }
  return p;
}

}  // namespace

TEST(SensorFit, RecoversKnownParametersAndAlignment) {
  const fs::path dir =
      fs::temp_directory_path() / ("pprnet_test_sensor_fit_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const data::ObjectSpec part = data::ObjectSpec::part("hex_nut");
  const TriangleMesh mesh = data::resolve_object(part).part.mesh;

  // A heap of parts on a floor at z = 0.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.15, 0.15), h(0.01, 0.08), a(-M_PI, M_PI);
  std::vector<GtInstance> gt;
  for (int i = 0; i < 25; ++i) {
    GtInstance g;
    g.T_world_obj.R =
        (Eigen::AngleAxisd(a(rng), Vec3::UnitZ()) * Eigen::AngleAxisd(a(rng) / 3, Vec3::UnitX()))
            .toRotationMatrix();
    g.T_world_obj.t = Vec3(u(rng), u(rng), h(rng));
    g.segmentation_id = i + 1;
    gt.push_back(g);
  }
  const std::string gt_file = (dir / "scene.json").string();
  io::write_ground_truth(gt_file, gt);

  Camera cam = default_camera();
  cam.width = 160;
  cam.height = 120;
  cam.fu = cam.fv = 300;
  cam.cu = 79.5;
  cam.cv = 59.5;
  render::Renderer r;
  const int m = r.add_mesh(mesh);
  r.set_bin(render::make_quad(2.0, 2.0));
  for (const auto& g : gt) r.add_instance(m, g.T_world_obj, g.segmentation_id);
  render::RenderOptions ro;
  ro.compute_normals = true;
  ro.compute_occlusion = false;
  const render::RenderResult rr = r.render(cam, ro);

  render::SensorModelOptions truth = render::structured_light_sensor();
  truth.baseline_m = Vec3(0, 0.2, 0);  // 0.2 m at 90°
  truth.window_px = 5;
  truth.window_support = 0.5;
  truth.window_tol_m = 0.004;
  truth.seed = 0;
  const Image<uint8_t> lit =
      r.lit_mask(cam, rr.depth, rr.normals, render::sensor_emitters(truth), truth.shadow_epsilon_m);
  const DepthImage noisy = render::apply_sensor_model(rr.depth, rr.normals, cam, truth, lit);
  // The reference lacks our column 0 (as Siléane's 505-wide pictures).
  const std::string ref = (dir / "ref.png").string(), ref_gt = (dir / "ref_gt.png").string();
  io::write_png_rgb(ref, picture(noisy, 1, 1.2, 1.4));
  io::write_png_rgb(ref_gt, picture(rr.depth, 1, 1.2, 1.4));

  data::SensorFitOptions o;
  o.gt_file = gt_file;
  o.objects = {part};
  o.camera = cam;
  o.reference_png = ref;
  o.reference_gt_png = ref_gt;
  o.baselines_m = {0.1, 0.2};
  o.angles_deg = {0, 90, 180};
  o.windows_px = {1, 5};
  o.supports = {0.3, 0.5};
  o.tolerances_m = {0.004};
  o.rounds = 1;
  o.base = truth;
  o.base.baseline_m = Vec3(0.1, 0, 0);
  o.base.window_px = 1;
  o.progress = false;
  o.picture_png = (dir / "masks.png").string();
  const data::SensorFitResult res = data::fit_sensor_model(o);
  EXPECT_EQ(res.column_offset, 1);
  ASSERT_EQ(res.missing_columns.size(), 1u);
  EXPECT_EQ(res.missing_columns[0], 0);
  EXPECT_GT(res.reference_missing_fraction, 0.01);
  EXPECT_NEAR(res.best.iou, 1.0, 1e-12);
  EXPECT_NEAR(res.best.missing_fraction, res.reference_missing_fraction, 1e-12);
  EXPECT_NEAR(res.best.baseline_length_m, 0.2, 1e-9);
  EXPECT_NEAR(res.best.baseline_angle_deg, 90, 1e-6);
  EXPECT_EQ(res.best.sensor.window_px, 5);
  EXPECT_DOUBLE_EQ(res.best.sensor.window_support, 0.5);
  EXPECT_LT(res.band.iou, res.best.iou);
  EXPECT_EQ(io::read_png_rgb(o.picture_png).width, cam.width - 1);

  // A reference wider than the camera is refused, naming the file.
  io::write_png_rgb(ref, ImageRGB8(cam.width + 1, cam.height, 3, 0));
  try {
    data::fit_sensor_model(o);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("ref.png"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}
