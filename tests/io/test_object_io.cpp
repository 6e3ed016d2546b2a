#include "pprnet/core/error.h"
#include "pprnet/geometry/mesh_properties.h"
#include "pprnet/io/json_io.h"
#include "pprnet/io/mesh_io.h"
#include "pprnet/io/object_info.h"
#include "pprnet/io/object_io.h"
#include "pprnet/io/poseutils_io.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

namespace pprnet::io {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const std::string kData = PPRNET_SHARED_DATA_DIR;

// Closed n-gon prism about `axis` through `centre` (vertex 0 at angle 0 in
// the plane spanned by `u`, axis × u).
TriangleMesh prism(int n, double r, double h, const Vec3& centre, const Vec3& axis, const Vec3& u) {
  const Vec3 a = axis.normalized(), x = (u - u.dot(a) * a).normalized(), y = a.cross(x);
  TriangleMesh m;
  for (int ring = 0; ring < 2; ++ring)
    for (int k = 0; k < n; ++k) {
      const double t = 2 * M_PI * k / n;
      m.vertices.push_back(centre + r * (std::cos(t) * x + std::sin(t) * y) +
                           (ring ? 0.5 : -0.5) * h * a);
    }
  m.vertices.push_back(centre - 0.5 * h * a);
  m.vertices.push_back(centre + 0.5 * h * a);
  const int cb = 2 * n, ct = 2 * n + 1;
  for (int k = 0; k < n; ++k) {
    const int p = k, q = (k + 1) % n;
    m.triangles.emplace_back(p, q, n + q);
    m.triangles.emplace_back(p, n + q, n + p);
    m.triangles.emplace_back(cb, q, p);
    m.triangles.emplace_back(ct, n + p, n + q);
  }
  return m;
}

class ObjectIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(::testing::TempDir()) /
           ("pprnet_object_io_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "meshes");
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string write_json(const std::string& name, const json& j) {
    const std::string p = (dir_ / name).string();
    std::ofstream(p) << j.dump(2);
    return p;
  }
  fs::path dir_;
};

TEST_F(ObjectIoTest, DescriptionRoundTripWithRelativeMeshPath) {
  ObjectDescription d;
  d.name = "hex nut";
  d.class_id = 3;
  d.mesh_path = (dir_ / "meshes" / "nut.ply").string();
  d.units = "mm";
  d.symmetry = Symmetry::dihedral(6);
  const std::string path = (dir_ / "nut.json").string();
  write_object_description(path, d);
  const json j = read_json_file(path);
  EXPECT_EQ(j["mesh"], "meshes/nut.ply");
  EXPECT_EQ(j["symmetry"], "dihedral:6:z");
  const ObjectDescription back = read_object_description(path);
  EXPECT_EQ(back.name, d.name);
  EXPECT_EQ(back.class_id, 3);
  EXPECT_EQ(fs::path(back.mesh_path), fs::path(d.mesh_path).lexically_normal());
  EXPECT_EQ(back.units, "mm");
  EXPECT_TRUE(same_symmetry(back.symmetry, d.symmetry));
  // An explicit group without a string form is written as a list.
  d.symmetry = Symmetry::from_generators(
      {axis_angle(Vec3::UnitZ(), M_PI / 2), axis_angle(Vec3::UnitX(), M_PI / 2)});
  write_object_description(path, d);
  EXPECT_TRUE(read_json_file(path)["symmetry"].is_array());
  EXPECT_EQ(read_object_description(path).symmetry.order(), 24);
  // "list:FILE" relative to the description's folder.
  {
    const json list = symmetry_to_json(d.symmetry);
    std::ofstream(dir_ / "meshes" / "group.json") << list.dump();
  }
  write_json("listed.json",
             {{"name", "a"}, {"mesh", "a.ply"}, {"symmetry", "list:meshes/group.json"}});
  EXPECT_EQ(read_object_description((dir_ / "listed.json").string()).symmetry.order(), 24);
}

TEST_F(ObjectIoTest, BadDescriptionsNameTheField) {
  auto message = [&](const json& j) -> std::string {
    const std::string p = write_json("bad.json", j);
    try {
      read_object_description(p);
    } catch (const Error& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_NE(message({{"mesh", "a.ply"}}).find("name"), std::string::npos);
  EXPECT_NE(message({{"name", "a"}}).find("mesh"), std::string::npos);
  EXPECT_NE(message({{"name", "a"}, {"mesh", "a.ply"}, {"units", "cm"}}).find("units"),
            std::string::npos);
  EXPECT_NE(message({{"name", "a"}, {"mesh", "a.ply"}, {"class_id", -1}}).find("class_id"),
            std::string::npos);
  const std::string sym = message({{"name", "a"}, {"mesh", "a.ply"}, {"symmetry", "cyclic:0"}});
  EXPECT_NE(sym.find("symmetry"), std::string::npos) << sym;
  EXPECT_NE(sym.find("bad.json"), std::string::npos) << sym;
  // A list that is not a group.
  const json not_group = json::array(
      {json::array({json::array({0, -1, 0}), json::array({1, 0, 0}), json::array({0, 0, 1})})});
  const std::string ng = message({{"name", "a"}, {"mesh", "a.ply"}, {"symmetry", not_group}});
  EXPECT_NE(ng.find("identity"), std::string::npos) << ng;
  EXPECT_THROW(read_object_description((dir_ / "missing.json").string()), Error);
}

TEST_F(ObjectIoTest, LoadObjectMovesToTheCanonicalFrame) {
  // A hexagonal prism whose axis is along (1, 1, 0) through (0.3, -0.2, 0.1).
  const Vec3 centre(0.3, -0.2, 0.1), axis = Vec3(1, 1, 0).normalized();
  for (const char* spec : {"revolution-flip:1,1,0", "dihedral:6:1,1,0"}) {
    const bool rev = std::string(spec).rfind("revolution", 0) == 0;
    // A 64-gon passes for a body of revolution; the hexagon for dihedral 6.
    const TriangleMesh file_mesh = prism(rev ? 64 : 6, 0.04, 0.02, centre, axis, Vec3::UnitZ());
    write_mesh_ply((dir_ / "meshes" / "hex.ply").string(), file_mesh, {true, true});
    json j = {{"name", "hex"}, {"class_id", 1}, {"mesh", "meshes/hex.ply"}, {"symmetry", spec}};
    const std::string path = write_json("hex.json", j);
    const ObjectModel m = load_object(path);
    EXPECT_TRUE(m.symmetry_check.ok) << m.symmetry_check.message;
    EXPECT_LT(m.properties.centroid.norm(), 1e-12);
    // x_file = T · x_canonical for every vertex (loading may reorder them;
    // Assimp reads in single precision).
    ASSERT_EQ(m.mesh.num_vertices(), file_mesh.num_vertices());
    for (const auto& v : m.mesh.vertices) {
      double best = 1e9;
      for (const auto& w : file_mesh.vertices)
        best = std::min(best, (m.T_file_canonical * v - w).norm());
      EXPECT_LT(best, 1e-7);
    }
    EXPECT_LT((m.T_file_canonical.t - centre).norm(), 1e-7);
    EXPECT_EQ(m.poseutils.Rref2i, Mat3::Identity());
    EXPECT_EQ(m.poseutils.tref2i, Vec3::Zero());
    EXPECT_NEAR(m.poseutils.distance_threshold, 0.1 * m.properties.diameter, 1e-12);
    if (rev) {
      EXPECT_LT((m.T_file_canonical.R * Vec3::UnitZ() - axis).norm(), 1e-9);
      EXPECT_EQ(m.poseutils.type, PoseUtils::Type::Revolution);
      EXPECT_TRUE(m.poseutils.rotoreflection);
      EXPECT_NEAR(m.poseutils.lambda, revolution_lambda(m.properties.Lambda), 1e-15);
    } else {
      EXPECT_EQ(m.T_file_canonical.R, Mat3::Identity());
      EXPECT_EQ(m.poseutils.type, PoseUtils::Type::Affine);
      EXPECT_EQ(m.poseutils.G.size(), 12u);
      // Λ² is the covariance in the canonical frame, G its symmetry group:
      // g Λ² gᵀ = Λ² for every element.
      const Mat3 C = m.poseutils.Lambda * m.poseutils.Lambda;
      for (const Mat3& g : m.poseutils.G) EXPECT_LT((g * C * g.transpose() - C).norm(), 1e-9);
    }
  }
}

TEST_F(ObjectIoTest, WrongSymmetryIsRejectedNamingTheWorstElement) {
  const TriangleMesh file_mesh =
      prism(6, 0.04, 0.02, Vec3(0, 0, 0.05), Vec3::UnitZ(), Vec3::UnitX());
  write_mesh_ply((dir_ / "meshes" / "hex.ply").string(), file_mesh);
  const std::string path = write_json(
      "hex.json", {{"name", "hex"}, {"mesh", "meshes/hex.ply"}, {"symmetry", "cyclic:4:z"}});
  try {
    load_object(path);
    FAIL() << "cyclic:4 accepted on a hexagonal prism";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("cyclic:4:z"), std::string::npos) << msg;
    EXPECT_NE(msg.find("does NOT"), std::string::npos) << msg;
    EXPECT_NE(msg.find("worst element"), std::string::npos) << msg;
  }
  // Unchecked, it loads.
  ObjectLoadOptions opt;
  opt.check_symmetry = false;
  EXPECT_NO_THROW(load_object(path, opt));
}

TEST(PoseUtilsMaking, PreconditionsAreChecked) {
  const TriangleMesh m = prism(5, 0.05, 0.02, Vec3(0.1, 0, 0), Vec3::UnitZ(), Vec3::UnitX());
  EXPECT_THROW(make_poseutils(m, Symmetry::none()), Error);  // centroid not at the origin
  const TriangleMesh c = prism(5, 0.05, 0.02, Vec3::Zero(), Vec3::UnitX(), Vec3::UnitY());
  EXPECT_THROW(make_poseutils(c, Symmetry::revolution(Vec3::UnitX())), Error);  // axis not z
  EXPECT_NO_THROW(make_poseutils(c, Symmetry::cyclic(5, Vec3::UnitX())));
}

TEST(PoseUtilsMaking, InertialPoseutilsReproduceTheBunnyFile) {
  const std::string mesh_path = kData + "/meshes/SileaneBunny.obj";
  const std::string pu_path = kData + "/sileane-bunny-sample/poseutils.json";
  if (!fs::exists(mesh_path) || !fs::exists(pu_path)) GTEST_SKIP() << "no " << mesh_path;
  const PoseUtils official = read_poseutils(pu_path);
  const PoseUtils u = make_inertial_poseutils(load_mesh(mesh_path), Symmetry::none());
  EXPECT_EQ(u.type, PoseUtils::Type::Affine);
  EXPECT_LT((u.Lambda - official.Lambda).cwiseAbs().maxCoeff(), 1e-4) << u.Lambda;
  EXPECT_LT((u.Rref2i - official.Rref2i).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_LT((u.tref2i - official.tref2i).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_NEAR(u.distance_threshold, official.distance_threshold, 1e-4);
  ASSERT_EQ(u.G.size(), 1u);
}

TEST(PoseUtilsMaking, InertialRevolutionPutsTheAxisLast) {
  // A long cylinder along x: its axis is the largest-eigenvalue axis.
  const TriangleMesh c = prism(64, 0.01, 0.2, Vec3(0.01, 0.02, 0), Vec3::UnitX(), Vec3::UnitY());
  const PoseUtils u = make_inertial_poseutils(c, Symmetry::revolution(Vec3::UnitX(), true));
  EXPECT_EQ(u.type, PoseUtils::Type::Revolution);
  EXPECT_TRUE(is_rotation(u.Rref2i, 1e-9));
  EXPECT_NEAR(std::abs((u.Rref2i * Vec3::UnitX()).z()), 1, 1e-9);
  const SurfaceProperties p = compute_surface_properties(c);
  EXPECT_NEAR(u.lambda, std::sqrt(p.eigenvalues[0] / 2 + p.eigenvalues[1] / 2 + p.eigenvalues[2]),
              1e-9);
  EXPECT_THROW(make_inertial_poseutils(c, Symmetry::revolution(Vec3(1, 1, 0))), Error);
}

TEST_F(ObjectIoTest, DescribeMeshDetectsAndChecksSymmetry) {
  // A pentagonal prism off the origin, axis along the file's y.
  const std::string mesh = (dir_ / "meshes" / "penta.ply").string();
  write_mesh_ply(mesh, prism(5, 0.05, 0.03, Vec3(0.2, 0.1, -0.3), Vec3::UnitY(), Vec3::UnitZ()));
  ObjectInfoOptions o;
  o.detect_symmetry = true;
  const ObjectInfo info = describe_object(mesh, o);
  EXPECT_EQ(info.symmetry_source, "detected");
  EXPECT_EQ(info.symmetry.order(), 10) << to_string(info.symmetry);
  EXPECT_TRUE(info.symmetry_check.ok) << info.symmetry_check.message;
  EXPECT_NEAR(std::abs(info.symmetry.axis.y()), 1, 1e-3);
  const json j = object_info_to_json(info);
  for (const char* key :
       {"Lambda", "Rref2i", "tref2i", "diameter", "distance_threshold", "area", "watertight",
        "vertices", "triangles", "centroid", "symmetry", "poseutils"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_EQ(j["symmetry"]["order"], 10);
  EXPECT_TRUE(j["symmetry"]["check"]["ok"].get<bool>());
  EXPECT_EQ(j["poseutils"]["G"].size(), 10u);
  EXPECT_TRUE(j["watertight"].get<bool>());
  EXPECT_FALSE(object_info_text(info).empty());
  // A wrong symmetry is reported, not thrown, for a mesh file.
  o.detect_symmetry = false;
  o.symmetry = parse_symmetry("cyclic:4:y");
  const ObjectInfo wrong = describe_object(mesh, o);
  EXPECT_FALSE(wrong.symmetry_check.ok);
  EXPECT_FALSE(object_info_to_json(wrong)["symmetry"]["check"]["ok"].get<bool>());
}

// An object description naming a mesh file is described in the canonical
// frame (centroid at the origin, inertial axes): `lambda` are Λ's inertial
// eigenvalues, `threshold` the distance threshold expected.
void expect_canonical_description(const std::string& mesh_path, const Vec3& lambda,
                                  double threshold, double tol) {
  SCOPED_TRACE(mesh_path);
  const fs::path dir = fs::path(::testing::TempDir()) / "pprnet_object_info_canonical";
  fs::create_directories(dir);
  ObjectDescription d;
  d.name = "part";
  d.mesh_path = mesh_path;
  write_object_description((dir / "part.json").string(), d);
  const ObjectInfo info = describe_object((dir / "part.json").string());
  EXPECT_TRUE(info.is_description);
  EXPECT_EQ(info.poseutils_frame, "canonical");
  EXPECT_EQ(info.poseutils.Rref2i, Mat3::Identity());
  EXPECT_LT(info.properties.centroid.norm(), 1e-9);
  for (int i = 0; i < 3; ++i)
    EXPECT_NEAR(info.properties.Lambda_inertial(i, i), lambda[i], tol) << "Lambda " << i;
  EXPECT_NEAR(info.poseutils.distance_threshold, threshold, tol);
  fs::remove_all(dir);
}

TEST(ObjectInfo, MeshDescriptionInTheCanonicalFrame) {
  // An OBJ file of an irregular part, off the origin and tilted: Λ's
  // eigenvalues and the threshold are those of the mesh in its file frame.
  TriangleMesh m = prism(7, 0.04, 0.03, Vec3::Zero(), Vec3::UnitZ(), Vec3::UnitX());
  const Mat3 R = Quat(0.9, 0.2, -0.3, 0.1).normalized().toRotationMatrix();
  for (auto& v : m.vertices) v = R * Vec3(v.x() * 1.3, v.y() * 0.6, v.z()) + Vec3(0.3, -0.2, 0.1);
  const fs::path obj = fs::path(::testing::TempDir()) / "pprnet_object_info_part.obj";
  {
    std::ofstream out(obj);
    out.precision(17);
    for (const auto& v : m.vertices) out << "v " << v.x() << " " << v.y() << " " << v.z() << "\n";
    for (const auto& t : m.triangles)
      out << "f " << t[0] + 1 << " " << t[1] + 1 << " " << t[2] + 1 << "\n";
  }
  const SurfaceProperties p = compute_surface_properties(load_mesh(obj.string()));
  expect_canonical_description(obj.string(), p.Lambda_inertial.diagonal(), p.distance_threshold,
                               1e-9);
  fs::remove(obj);
  // The Siléane bunny (where present): the official file's Λ and threshold.
  const std::string mesh_path = kData + "/meshes/SileaneBunny.obj";
  if (!fs::exists(mesh_path)) return;
  expect_canonical_description(mesh_path, Vec3(0.0263663, 0.0338224, 0.0484393), 0.023435524, 1e-4);
}

}  // namespace
}  // namespace pprnet::io
