#include "pprnet/geometry/camera.h"

#include "pprnet/core/error.h"
#include "pprnet/geometry/image.h"

#include <cmath>

namespace pprnet {

void Camera::validate(const std::string& where) const {
  PPRNET_CHECK(width > 0 && height > 0, "{}: image size {}x{} must be positive", where, width,
               height);
  PPRNET_CHECK(width <= kMaxImageSide && height <= kMaxImageSide &&
                   static_cast<int64_t>(width) * height <= kMaxImagePixels,
               "{}: image size {}x{} exceeds the limit ({} pixels a side, {} in all)", where, width,
               height, kMaxImageSide, kMaxImagePixels);
  PPRNET_CHECK(std::isfinite(fu) && std::isfinite(fv) && fu > 0 && fv > 0,
               "{}: focal lengths fu={} fv={} must be positive", where, fu, fv);
  PPRNET_CHECK(fu >= kMinFocal && fu <= kMaxFocal && fv >= kMinFocal && fv <= kMaxFocal,
               "{}: focal lengths fu={} fv={} outside [{:g}, {:g}] pixels", where, fu, fv,
               kMinFocal, kMaxFocal);
  PPRNET_CHECK(std::isfinite(cu) && std::isfinite(cv), "{}: principal point cu={} cv={} not finite",
               where, cu, cv);
  PPRNET_CHECK(std::abs(cu) <= kMaxPrincipalPoint && std::abs(cv) <= kMaxPrincipalPoint,
               "{}: principal point cu={} cv={} beyond ±{:g} pixels", where, cu, cv,
               kMaxPrincipalPoint);
  PPRNET_CHECK(std::isfinite(clip_start) && std::isfinite(clip_end) && clip_start > 0 &&
                   clip_start < clip_end,
               "{}: clip range [{}, {}] must satisfy 0 < clip_start < clip_end", where, clip_start,
               clip_end);
  PPRNET_CHECK(clip_end <= kMaxCameraDistance, "{}: clip_end {} beyond {:g} m", where, clip_end,
               kMaxCameraDistance);
  PPRNET_CHECK(T_world_cam.t.allFinite(), "{}: camera location not finite", where);
  PPRNET_CHECK(T_world_cam.t.cwiseAbs().maxCoeff() <= kMaxCameraDistance,
               "{}: camera location ({}, {}, {}) beyond {:g} m", where, T_world_cam.t.x(),
               T_world_cam.t.y(), T_world_cam.t.z(), kMaxCameraDistance);
  PPRNET_CHECK(is_rotation(T_world_cam.R, 1e-6), "{}: camera rotation is not a rotation", where);
}

Camera default_camera() {
  Camera c;
  c.width = 506;
  c.height = 474;
  c.fu = c.fv = 850.0;
  c.cu = (c.width - 1) / 2.0;
  c.cv = (c.height - 1) / 2.0;
  c.clip_start = 0.8;
  c.clip_end = 1.6;
  c.T_world_cam.R = Quat(0, 1, 0, 0).toRotationMatrix();
  c.T_world_cam.t = Vec3(0, 0, 1.4);
  return c;
}

}  // namespace pprnet
