#include "pprnet/render/sensor_model.h"

#include "pprnet/core/error.h"

#include <algorithm>
#include <cmath>

namespace pprnet::render {
namespace {

// Counter-based random numbers: SplitMix64 finaliser over (seed, pixel,
// stream), so every pixel's draws are independent of evaluation order.
inline uint64_t mix64(uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
inline double uniform01(uint64_t seed, uint64_t pixel, uint64_t stream) {
  const uint64_t h = mix64(mix64(seed ^ (stream * 0xD1B54A32D192ED03ull)) + pixel);
  return (static_cast<double>(h >> 11) + 0.5) * (1.0 / 9007199254740992.0);  // (0, 1)
}
enum Stream : uint64_t { kGrazing = 1, kEdge = 2, kNoise1 = 3, kNoise2 = 4 };

}  // namespace

const char* sensor_kind_name(SensorKind k) {
  return k == SensorKind::kBand ? "band" : "structured-light";
}

SensorModelOptions structured_light_sensor() {
  SensorModelOptions o;
  o.model = SensorKind::kStructuredLight;
  // Fitted to Siléane's noisy depth of bunny_3_080 (docs/rendering.md,
  // `pprnet sensor fit`): missing 16.8 % (Siléane 16.6 %), mask IoU 0.512.
  o.baseline_m = Vec3(0.2, 0.0, 0.0);
  o.window_px = 7;
  o.window_support = 0.5;
  o.window_tol_m = 0.008;
  return o;
}

std::vector<Vec3> sensor_emitters(const SensorModelOptions& o) {
  if (o.model != SensorKind::kStructuredLight) return {};
  std::vector<Vec3> e{o.baseline_m};
  if (o.use_second_camera) e.push_back(o.second_camera_m);
  return e;
}

void validate_sensor_options(const SensorModelOptions& o) {
  PPRNET_CHECK(o.sigma_a_m >= 0 && o.sigma_b_per_m >= 0,
               "sensor model: sigma_a_m {} / sigma_b_per_m {} must be ≥ 0", o.sigma_a_m,
               o.sigma_b_per_m);
  PPRNET_CHECK(o.grazing_start_deg >= 0 && o.grazing_start_deg < 90,
               "sensor model: grazing_start_deg {} outside [0, 90)", o.grazing_start_deg);
  PPRNET_CHECK(o.grazing_power >= 0, "sensor model: grazing_power {} must be ≥ 0", o.grazing_power);
  PPRNET_CHECK(o.edge_band_px >= 0 && o.edge_dropout_prob >= 0 && o.edge_dropout_prob <= 1,
               "sensor model: edge_band_px {} / edge_dropout_prob {} out of range", o.edge_band_px,
               o.edge_dropout_prob);
  PPRNET_CHECK(o.shadow_side == 1 || o.shadow_side == -1,
               "sensor model: shadow_side must be +1 or -1, got {}", o.shadow_side);
  if (o.model == SensorKind::kStructuredLight) {
    PPRNET_CHECK(o.baseline_m.allFinite() && o.baseline_m.norm() > 0,
                 "sensor model: baseline_m ({}, {}, {}) must be finite and non-zero",
                 o.baseline_m.x(), o.baseline_m.y(), o.baseline_m.z());
    PPRNET_CHECK(!o.use_second_camera || o.second_camera_m.allFinite(),
                 "sensor model: second_camera_m must be finite");
    PPRNET_CHECK(o.window_px >= 1 && o.window_px % 2 == 1 && o.window_px <= 101,
                 "sensor model: window_px {} must be odd, in 1…101", o.window_px);
    PPRNET_CHECK(o.window_support >= 0 && o.window_support <= 1,
                 "sensor model: window_support {} outside [0, 1]", o.window_support);
    PPRNET_CHECK(o.window_tol_m > 0 && std::isfinite(o.window_tol_m),
                 "sensor model: window_tol_m {} must be > 0", o.window_tol_m);
    PPRNET_CHECK(o.shadow_epsilon_m >= 0 && o.shadow_epsilon_m < 0.1,
                 "sensor model: shadow_epsilon_m {} outside [0, 0.1)", o.shadow_epsilon_m);
  }
}

namespace {

// Grazing dropout: true when the pixel is dropped for angle acos(c) (c = |cos|).
inline bool grazing_drop(double c, double cos_start, const SensorModelOptions& o, uint64_t pix) {
  if (c >= cos_start) return false;
  const double theta = std::acos(std::min(c, 1.0)) * 180.0 / M_PI;
  const double p =
      std::pow(std::clamp((theta - o.grazing_start_deg) / (90.0 - o.grazing_start_deg), 0.0, 1.0),
               o.grazing_power);
  return uniform01(o.seed, pix, kGrazing) < p;
}

inline double noisy_value(double z, uint64_t pix, const Camera& cam, const SensorModelOptions& o) {
  double zn = z;
  const double sigma = depth_noise_sigma(z, o);
  if (sigma > 0) {
    const double u1 = uniform01(o.seed, pix, kNoise1), u2 = uniform01(o.seed, pix, kNoise2);
    zn += sigma * std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
  }
  if (o.quantize) {
    zn = io::decode_depth(io::encode_depth(zn, cam.clip_start, cam.clip_end), cam.clip_start,
                          cam.clip_end);
  }
  return zn > 0 ? zn : 0.0;
}

DepthImage apply_structured_light(const DepthImage& ideal, const Image<float>& normals,
                                  const Camera& cam, const SensorModelOptions& o,
                                  const Image<uint8_t>& lit) {
  const int W = cam.width, H = cam.height;
  const bool have_normals = !normals.empty();
  const double cos_start = std::cos(o.grazing_start_deg * M_PI / 180.0);
  const std::vector<Vec3> emitters = sensor_emitters(o);
  // Steps 1–2: lit and not grazing.
  std::vector<uint8_t> ok(static_cast<size_t>(W) * H, 0);
#pragma omp parallel for schedule(static)
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const size_t pix = static_cast<size_t>(y) * W + x;
      const double z = ideal.data[pix];
      if (!(z > 0)) continue;
      if (!lit.empty() && !lit.data[pix]) continue;
      if (have_normals) {
        const float* n = &normals.data[pix * 3];
        const double nn = std::abs(n[0]) + std::abs(n[1]) + std::abs(n[2]);
        if (nn > 0) {
          const Vec3 nv(n[0], n[1], n[2]);
          const Vec3 p = cam.ray_direction(x, y) * z;
          double c = std::abs(p.normalized().dot(nv));
          for (const Vec3& e : emitters) c = std::min(c, std::abs((e - p).normalized().dot(nv)));
          if (grazing_drop(c, cos_start, o, pix)) continue;
        }
      }
      ok[pix] = 1;
    }
  }
  // Step 3: matching window; steps 4–5: noise, quantisation.
  DepthImage out(W, H, 1, 0.0f);
  const int r = o.window_px / 2;
#pragma omp parallel for schedule(static)
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const size_t pix = static_cast<size_t>(y) * W + x;
      if (!ok[pix]) continue;
      const double z = ideal.data[pix];
      if (r > 0) {
        // Count supporting pixels; stop as soon as the outcome is known.
        const int x0 = std::max(0, x - r), x1 = std::min(W - 1, x + r);
        const int y0 = std::max(0, y - r), y1 = std::min(H - 1, y + r);
        const int total = (x1 - x0 + 1) * (y1 - y0 + 1);
        const int need = static_cast<int>(std::ceil(o.window_support * total - 1e-9));
        const float zf = static_cast<float>(z), tol = static_cast<float>(o.window_tol_m);
        int support = 0, failed = 0;
        bool decided = support >= need;
        for (int yy = y0; yy <= y1 && !decided; ++yy) {
          const size_t row = static_cast<size_t>(yy) * W;
          for (int xx = x0; xx <= x1; ++xx) {
            if (ok[row + xx] && std::abs(ideal.data[row + xx] - zf) <= tol) {
              if (++support >= need) break;
            } else if (++failed > total - need) {
              break;
            }
          }
          decided = support >= need || failed > total - need;
        }
        if (support < need) continue;
      }
      out.data[pix] = static_cast<float>(noisy_value(z, pix, cam, o));
    }
  }
  return out;
}

}  // namespace

DepthImage apply_sensor_model(const DepthImage& ideal, const Image<float>& normals,
                              const Camera& cam, const SensorModelOptions& o,
                              const Image<uint8_t>& lit) {
  PPRNET_CHECK(ideal.width == cam.width && ideal.height == cam.height && ideal.channels == 1,
               "apply_sensor_model: depth image {}x{}x{} does not match the camera's {}x{}",
               ideal.width, ideal.height, ideal.channels, cam.width, cam.height);
  const bool have_normals = !normals.empty();
  PPRNET_CHECK(!have_normals || (normals.width == cam.width && normals.height == cam.height &&
                                 normals.channels == 3),
               "apply_sensor_model: normal image {}x{}x{} does not match the camera's {}x{}x3",
               normals.width, normals.height, normals.channels, cam.width, cam.height);
  validate_sensor_options(o);
  if (o.model == SensorKind::kStructuredLight) {
    PPRNET_CHECK(
        lit.empty() || (lit.width == cam.width && lit.height == cam.height && lit.channels == 1),
        "apply_sensor_model: lit mask {}x{}x{} does not match the camera's {}x{}", lit.width,
        lit.height, lit.channels, cam.width, cam.height);
    return apply_structured_light(ideal, normals, cam, o, lit);
  }
  const int W = cam.width, H = cam.height;
  DepthImage out(W, H, 1, 0.0f);
  const double cos_start = std::cos(o.grazing_start_deg * M_PI / 180.0);
  const double span = 90.0 - o.grazing_start_deg;

#pragma omp parallel for schedule(static)
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const size_t pix = static_cast<size_t>(y) * W + x;
      const double z = ideal.data[pix];
      if (!(z > 0)) continue;
      // 1. grazing angle
      if (have_normals) {
        const float* n = &normals.data[pix * 3];
        Vec3 d((x - cam.cu) / cam.fu, (y - cam.cv) / cam.fv, 1.0);
        d.normalize();
        const double c = std::abs(d.x() * n[0] + d.y() * n[1] + d.z() * n[2]);
        const double nn = std::abs(n[0]) + std::abs(n[1]) + std::abs(n[2]);
        if (nn > 0 && c < cos_start) {
          const double theta = std::acos(std::min(c, 1.0)) * 180.0 / M_PI;
          const double p =
              std::pow(std::clamp((theta - o.grazing_start_deg) / span, 0.0, 1.0), o.grazing_power);
          if (uniform01(o.seed, pix, kGrazing) < p) continue;
        }
      }
      // 2. shadow band behind depth edges
      if (o.edge_band_px > 0 && o.edge_dropout_prob > 0) {
        bool shadow = false;
        for (int k = 1; k <= o.edge_band_px && !shadow; ++k) {
          const int xn = x - k * o.shadow_side;
          if (xn < 0 || xn >= W) break;
          const double zn = ideal.data[static_cast<size_t>(y) * W + xn];
          if (zn > 0 && z - zn > o.edge_jump_m) shadow = true;
        }
        if (shadow && uniform01(o.seed, pix, kEdge) < o.edge_dropout_prob) continue;
      }
      // 3.–4. noise (Box–Muller) and quantisation
      out.data[pix] = static_cast<float>(noisy_value(z, pix, cam, o));
    }
  }
  return out;
}

}  // namespace pprnet::render
