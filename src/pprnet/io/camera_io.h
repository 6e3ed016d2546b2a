// pprnet/io/camera_io.h — Siléane's camera_params.txt file and the camera
// as JSON (SPEC §5); the Camera type and its frame conventions are
// geometry's (geometry/camera.h).
//
// camera_params.txt: one "key<TAB>values" line per key (any run of spaces or
// tabs separates the fields), keys width, height, fu, fv, cu, cv, clip_start,
// clip_end, location (x y z, metres), rotation (w x y z unit quaternion);
// location/rotation are T_world_cam. Unknown keys are ignored.
#pragma once

#include "pprnet/geometry/camera.h"

#include <nlohmann/json_fwd.hpp>

#include <string>

namespace pprnet {
namespace io {

/// Reads camera_params.txt; throws pprnet::Error naming the file and the key
/// (file missing, missing key, bad or non-finite number — numbers are whole
/// decimal tokens, nothing trailing —, a control character, wrong value count,
/// invalid camera per Camera::validate). The quaternion is normalised.
Camera read_camera_params(const std::string& path);
/// Parses the text of a camera_params.txt; `where` names it in errors.
Camera parse_camera_params(const std::string& text, const std::string& where);
/// The file text (full double precision, round-trips exactly).
std::string camera_params_to_string(const Camera& cam);
/// Atomic write of camera_params_to_string(cam).
void write_camera_params(const std::string& path, const Camera& cam);

/// The camera as a JSON object: width, height, fu, fv, cu, cv, clip_start,
/// clip_end (numbers), location [x, y, z] (metres) and rotation [w, x, y, z]
/// (T_world_cam), all required like the file's keys, checked like the file
/// (Camera::validate); `where` names the object in errors.
Camera camera_from_json(const nlohmann::json& j, const std::string& where);
nlohmann::json camera_to_json(const Camera& cam);

}  // namespace io
}  // namespace pprnet
