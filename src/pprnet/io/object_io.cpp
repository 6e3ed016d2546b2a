#include "pprnet/io/object_io.h"

#include "pprnet/core/error.h"
#include "pprnet/core/log.h"
#include "pprnet/io/json_io.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>

namespace pprnet::io {

namespace fs = std::filesystem;
using nlohmann::json;

ObjectDescription object_from_json(const json& j, const std::string& base_dir,
                                   const std::string& where) {
  PPRNET_CHECK(j.is_object(), "{}: an object description must be a JSON object", where);
  ObjectDescription d;
  const json& name = field(j, "name", where);
  PPRNET_CHECK(name.is_string() && !name.get<std::string>().empty(),
               "{}: \"name\" must be a non-empty string", where);
  d.name = name.get<std::string>();
  if (j.contains("class_id")) {
    const json& c = j["class_id"];
    PPRNET_CHECK(c.is_number_integer() && c.get<long long>() >= 0 && c.get<long long>() < 1 << 20,
                 "{}: \"class_id\" must be a non-negative integer (got {})", where, describe(c));
    d.class_id = c.get<int>();
  }
  const json& mesh = field(j, "mesh", where);
  PPRNET_CHECK(mesh.is_string() && !mesh.get<std::string>().empty(),
               "{}: \"mesh\" must be a non-empty path", where);
  fs::path p = mesh.get<std::string>();
  if (p.is_relative() && !base_dir.empty()) p = fs::path(base_dir) / p;
  d.mesh_path = p.lexically_normal().string();
  if (j.contains("units")) {
    PPRNET_CHECK(j["units"].is_string(), "{}: \"units\" must be \"m\" or \"mm\"", where);
    d.units = j["units"].get<std::string>();
    PPRNET_CHECK(d.units == "m" || d.units == "mm",
                 "{}: \"units\" must be \"m\" or \"mm\" (got \"{}\")", where, d.units);
  }
  if (j.contains("symmetry")) {
    try {
      json sym = j["symmetry"];
      // "list:FILE.json" with a relative path: relative to this file's folder.
      if (sym.is_string() && sym.get<std::string>().rfind("list:", 0) == 0 && !base_dir.empty()) {
        const fs::path list = sym.get<std::string>().substr(5);
        if (list.is_relative()) sym = "list:" + (fs::path(base_dir) / list).string();
      }
      d.symmetry = symmetry_from_json(sym, where + ": symmetry");
    } catch (const Error& e) {
      const std::string msg = e.what();
      fail("{}", msg.rfind(where, 0) == 0 ? msg : where + ": symmetry: " + msg);
    }
  }
  return d;
}

json object_to_json(const ObjectDescription& d, const std::string& base_dir) {
  json j;
  j["name"] = d.name;
  j["class_id"] = d.class_id;
  std::string mesh = d.mesh_path;
  if (!base_dir.empty()) {
    std::error_code ec;
    const fs::path rel = fs::proximate(d.mesh_path, base_dir, ec);
    if (!ec && !rel.empty() && *rel.begin() != "..") mesh = rel.string();
  }
  j["mesh"] = mesh;
  j["units"] = d.units;
  j["symmetry"] = symmetry_to_json(d.symmetry);
  return j;
}

ObjectDescription read_object_description(const std::string& path) {
  const std::string dir = fs::path(path).parent_path().string();
  return object_from_json(read_json_file(path), dir.empty() ? "." : dir, path);
}

void write_object_description(const std::string& path, const ObjectDescription& d) {
  std::string dir = fs::path(path).parent_path().string();
  write_json_file(path, object_to_json(d, dir.empty() ? "." : dir));
}

// ---------------------------------------------------------------------------

PoseUtils make_poseutils(const TriangleMesh& mesh, const Symmetry& symmetry,
                         const PoseUtilsOptions& options) {
  PPRNET_CHECK(options.threshold_fraction > 0, "poseutils: threshold_fraction must be positive");
  const SurfaceProperties p = compute_surface_properties(mesh);
  PPRNET_CHECK(p.centroid.norm() <= 1e-6 * p.diameter,
               "poseutils: the surface centroid ({:.6g}, {:.6g}, {:.6g}) is not at the origin; "
               "express the mesh in its canonical frame first (load_object does)",
               p.centroid.x(), p.centroid.y(), p.centroid.z());
  PoseUtils u;
  u.Rref2i = Mat3::Identity();
  u.tref2i = Vec3::Zero();
  u.distance_threshold = options.threshold_fraction * p.diameter;
  if (symmetry.is_revolution()) {
    PPRNET_CHECK(std::abs(std::abs(symmetry.axis.normalized().z()) - 1) < 1e-9,
                 "poseutils: the revolution axis ({:.6g}, {:.6g}, {:.6g}) must be z; express the "
                 "mesh in its canonical frame first (load_object does)",
                 symmetry.axis.x(), symmetry.axis.y(), symmetry.axis.z());
    u.type = PoseUtils::Type::Revolution;
    u.lambda = revolution_lambda(p.Lambda);
    u.rotoreflection = symmetry.flip;
  } else {
    u.type = PoseUtils::Type::Affine;
    u.Lambda = p.Lambda;
    u.G = symmetry.group;
  }
  return u;
}

PoseUtils make_inertial_poseutils(const TriangleMesh& mesh, const Symmetry& symmetry,
                                  const PoseUtilsOptions& options) {
  PPRNET_CHECK(options.threshold_fraction > 0, "poseutils: threshold_fraction must be positive");
  const SurfaceProperties p = compute_surface_properties(mesh);
  PoseUtils u;
  u.Rref2i = p.Rref2i;
  u.tref2i = p.tref2i;
  u.distance_threshold = options.threshold_fraction * p.diameter;
  if (symmetry.is_revolution()) {
    // The inertial axis closest to the symmetry axis becomes z: cyclic
    // reordering of the rows keeps det +1.
    const Vec3 a = p.Rref2i * symmetry.axis.normalized();
    int k = 0;
    for (int i = 1; i < 3; ++i)
      if (std::abs(a[i]) > std::abs(a[k])) k = i;
    PPRNET_CHECK(std::abs(a[k]) > 1 - 1e-3,
                 "poseutils: the revolution axis ({:.4g}, {:.4g}, {:.4g}) is not an inertial axis "
                 "of the mesh",
                 symmetry.axis.x(), symmetry.axis.y(), symmetry.axis.z());
    Mat3 R;
    Vec3 L;
    for (int r = 0; r < 3; ++r) {
      const int src = (k + 1 + r) % 3;  // rows k+1, k+2, k: the axis last
      R.row(r) = p.Rref2i.row(src);
      L[r] = p.Lambda_inertial(src, src);
    }
    u.Rref2i = R;
    u.tref2i = -(R * p.centroid);
    u.type = PoseUtils::Type::Revolution;
    u.lambda = revolution_lambda(Mat3(L.asDiagonal()));
    u.rotoreflection = symmetry.flip;
  } else {
    u.type = PoseUtils::Type::Affine;
    u.Lambda = p.Lambda_inertial;
    u.G.clear();
    for (const Mat3& g : symmetry.group)
      u.G.push_back(project_to_rotation(p.Rref2i * g * p.Rref2i.transpose()));
  }
  return u;
}

Pose canonical_frame(const SurfaceProperties& fp, const Symmetry& symmetry) {
  Mat3 R_canonical_file = Mat3::Identity();
  if (symmetry.is_revolution())
    R_canonical_file =
        Quat::FromTwoVectors(symmetry.axis.normalized(), Vec3::UnitZ()).toRotationMatrix();
  // x_canonical = R (x_file − c)  ⇔  x_file = Rᵀ x_canonical + c.
  return Pose{R_canonical_file.transpose(), fp.centroid};
}

ObjectModel make_object_model(const ObjectDescription& d, const ObjectLoadOptions& options) {
  ObjectModel m;
  m.description = d;
  MeshLoadOptions lo;
  lo.units = d.units;
  const TriangleMesh file_mesh = load_mesh(d.mesh_path, lo, &m.load_report);
  const SurfaceProperties fp = compute_surface_properties(file_mesh);
  m.T_file_canonical = canonical_frame(fp, d.symmetry);
  m.mesh = file_mesh.transformed(m.T_file_canonical.inverse());
  m.symmetry = d.symmetry.conjugated(m.T_file_canonical.R.transpose());
  if (m.symmetry.is_revolution()) m.symmetry.axis = Vec3::UnitZ();  // exact
  m.properties = compute_surface_properties(m.mesh);
  // Remove the round-off of the change of frame from the centroid.
  if (m.properties.centroid.norm() > 0) {
    m.mesh = m.mesh.transformed({Mat3::Identity(), -m.properties.centroid});
    m.T_file_canonical = m.T_file_canonical * Pose{Mat3::Identity(), m.properties.centroid};
    m.properties = compute_surface_properties(m.mesh);
  }
  if (options.check_symmetry && d.symmetry.kind != Symmetry::Kind::None) {
    m.symmetry_check = pprnet::check_symmetry(m.mesh, m.symmetry, options.symmetry_check);
    PPRNET_CHECK(m.symmetry_check.ok,
                 "object \"{}\" ({}): the claimed symmetry {} does not hold: {}", d.name,
                 d.mesh_path, to_string(d.symmetry), m.symmetry_check.message);
  } else {
    m.symmetry_check.ok = true;
    m.symmetry_check.diameter = m.properties.diameter;
    m.symmetry_check.message = options.check_symmetry ? "no symmetry to check" : "not checked";
  }
  // make_poseutils' centroid precondition holds up to round-off.
  m.poseutils = make_poseutils(m.mesh, m.symmetry, options.poseutils);
  return m;
}

ObjectModel load_object(const std::string& json_path, const ObjectLoadOptions& options) {
  return make_object_model(read_object_description(json_path), options);
}

}  // namespace pprnet::io
