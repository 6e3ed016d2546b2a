// pprnet/render/sensor_model.h — depth sensor models applied to an ideal
// depth image (see docs/rendering.md, "Sensor model" and "Structured-light
// sensor model").
//
// Two models (SensorModelOptions::model):
//
// kStructuredLight — a camera plus a projector (and optionally a second
// camera) at `baseline_m` from it. Per pixel with ideal depth z > 0:
//  1. Lit: the surface point must be visible from the projector (and the
//     second camera): `lit` is Renderer::lit_mask of the emitters
//     sensor_emitters(opts) (empty `lit`: every pixel counts as lit).
//  2. Grazing dropout, w.r.t. the camera ray and w.r.t. the projector ray
//     (same ramp as below, the larger of the two angles).
//  3. Matching window: of the window_px × window_px pixels around it (those
//     inside the image), at least a fraction window_support must have
//     survived 1–2 with an ideal depth within window_tol_m of the centre's;
//     otherwise the pixel is dropped (stereo matching fails on too little
//     support: thin parts tear, edges and shadow borders erode).
//  4–5. Noise and quantisation as below.
//
// kBand — the older image-space model. Steps, in order, per pixel with
// ideal depth z > 0:
//  1. Grazing-angle dropout: θ = angle between the viewing ray and the surface
//     normal; for θ > grazing_start_deg the pixel is dropped with probability
//     ((θ − grazing_start_deg) / (90° − grazing_start_deg))^grazing_power.
//  2. Edge (shadow) dropout: a pixel within edge_band_px pixels (along the
//     image row, on the side given by shadow_side) of a depth jump larger
//     than edge_jump_m is dropped with probability edge_dropout_prob when it
//     lies on the far side of the jump — the band a projector offset from the
//     camera cannot light.
//  3. Depth noise: z += N(0, σ(z)), σ(z) = sigma_a_m + sigma_b_per_m · z²
//     (metres; structured light's error grows with the square of distance).
//  4. Quantisation: z is snapped to the 16-bit encoding of the camera's clip
//     range (optional); depths outside [clip_start, clip_end) become no depth.
// Dropped pixels have depth 0. The result depends only on the inputs and the
// seed (counter-based random numbers per pixel: identical for any thread count).
#pragma once

#include "pprnet/geometry/types.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/png_io.h"

#include <cstdint>
#include <string>
#include <vector>

namespace pprnet::render {

enum class SensorKind {
  kBand,             ///< image-space shadow band at depth edges (the older model)
  kStructuredLight,  ///< projector shadows by ray casting + matching window
};
/// "band" / "structured-light".
const char* sensor_kind_name(SensorKind k);

struct SensorModelOptions {
  /// Which model. The struct's defaults are the band model's (backward
  /// compatible); structured_light_sensor() gives the fitted structured-light
  /// model that generation uses by default.
  SensorKind model = SensorKind::kBand;
  double sigma_a_m = 0.0003;        ///< noise std at z = 0, metres
  double sigma_b_per_m = 0.0008;    ///< σ(z) = a + b·z²: at 1.3 m, σ ≈ 1.65 mm
  double grazing_start_deg = 70.0;  ///< no grazing dropout below this angle
  double grazing_power = 2.0;       ///< shape of the dropout ramp up to 90°
  double edge_jump_m = 0.01;        ///< a depth step at least this large is an edge
  int edge_band_px = 2;             ///< width of the shadow band, pixels (0: off)
  double edge_dropout_prob = 0.7;   ///< drop probability inside the band
  int shadow_side = +1;             ///< +1: band on the +u side of near surfaces; −1: −u
  bool quantize = true;             ///< snap to the 16-bit encoding (clip range of the camera)
  uint64_t seed = 0;                ///< same seed + same input → same output

  // --- kStructuredLight only ---
  /// Projector position in the camera frame (x right, y down, z forward), metres.
  Vec3 baseline_m = Vec3(0.1, 0.0, 0.0);
  /// Also require visibility from a second camera at second_camera_m (stereo).
  bool use_second_camera = false;
  Vec3 second_camera_m = Vec3(-0.1, 0.0, 0.0);  ///< camera frame, metres
  int window_px = 5;                            ///< matching window side (odd; 1: no window step)
  double window_support = 0.5;  ///< fraction of the window that must support the centre, [0, 1]
  double window_tol_m = 0.004;  ///< support: valid and |z − z_centre| ≤ this, metres
  /// Shadow rays start this far from the surface point (along the normal
  /// where known, and as tnear) so that a surface does not shadow itself.
  double shadow_epsilon_m = 0.0005;
};

/// The structured-light model with the parameters fitted to Siléane's noisy
/// depth of bunny_3_080 (docs/rendering.md; `pprnet sensor fit`): the
/// default sensor of generation and rendering.
SensorModelOptions structured_light_sensor();

/// The emitters whose light or view a pixel needs (camera frame, metres):
/// the projector, plus the second camera when used; empty for kBand.
std::vector<Vec3> sensor_emitters(const SensorModelOptions& opts);

/// Throws pprnet::Error naming the field when an option is out of range.
void validate_sensor_options(const SensorModelOptions& opts);

/// Applies the model to `ideal` (metres, 0 = no depth). `normals` is
/// RenderResult::normals ([H][W][3], camera frame); when empty, grazing-angle
/// dropout is skipped. `lit` ([H][W], 1 = lit; Renderer::lit_mask) is used
/// by kStructuredLight only; empty: every pixel lit. Throws pprnet::Error
/// when sizes disagree with the camera or an option is out of range.
DepthImage apply_sensor_model(const DepthImage& ideal, const Image<float>& normals,
                              const Camera& camera, const SensorModelOptions& opts = {},
                              const Image<uint8_t>& lit = {});

/// σ(z) of the model, metres.
inline double depth_noise_sigma(double z, const SensorModelOptions& o) {
  return o.sigma_a_m + o.sigma_b_per_m * z * z;
}

}  // namespace pprnet::render
