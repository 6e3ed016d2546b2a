#include "pprnet/io/mesh_io.h"

#include "pprnet/core/error.h"
#include "pprnet/core/log.h"
#include "pprnet/geometry/mesh_properties.h"
#include "pprnet/io/json_io.h"
#include "pprnet/io/mesh_formats.h"

#include <assimp/config.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <assimp/Importer.hpp>

#include <array>
#include <cctype>
#include <limits>
#include <sstream>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <unordered_map>

namespace pprnet::io {

namespace fs = std::filesystem;

double unit_scale(const std::string& units) {
  if (units == "m") return 1.0;
  if (units == "mm") return 1e-3;
  fail("unknown mesh units \"{}\" (expected m or mm)", units);
}

void analyse_edges(const TriangleMesh& mesh, MeshLoadReport& report) {
  // Undirected edge -> (uses, net direction count).
  struct Use {
    int count = 0;
    int forward = 0;
  };
  std::unordered_map<uint64_t, Use> edges;
  edges.reserve(mesh.triangles.size() * 2);
  for (const auto& f : mesh.triangles) {
    for (int e = 0; e < 3; ++e) {
      const uint32_t a = static_cast<uint32_t>(f[e]), b = static_cast<uint32_t>(f[(e + 1) % 3]);
      const uint64_t key = a < b ? (uint64_t(a) << 32 | b) : (uint64_t(b) << 32 | a);
      Use& u = edges[key];
      ++u.count;
      u.forward += a < b ? 1 : -1;
    }
  }
  report.boundary_edges = report.non_manifold_edges = report.inconsistent_edges = 0;
  for (const auto& [key, u] : edges) {
    if (u.count == 1) ++report.boundary_edges;
    if (u.count > 2) ++report.non_manifold_edges;
    if (u.count == 2 && u.forward != 0) ++report.inconsistent_edges;
  }
  report.watertight = report.boundary_edges == 0 && report.non_manifold_edges == 0;
}

namespace {

void warn(MeshLoadReport& r, std::string message) {
  log::warn("{}", message);
  r.warnings.push_back(std::move(message));
}

}  // namespace

namespace {

std::string lower_extension(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

void gather_node(const aiScene* scene, const aiNode* node, const aiMatrix4x4& parent, int depth,
                 RawMesh& raw, const std::string& path) {
  PPRNET_CHECK(depth < 1000, "mesh {}: node hierarchy deeper than 1000 levels", path);
  const aiMatrix4x4 T = parent * node->mTransformation;
  for (unsigned k = 0; k < node->mNumMeshes; ++k) {
    PPRNET_CHECK(node->mMeshes[k] < scene->mNumMeshes, "mesh {}: a node refers to mesh {} of {}",
                 path, node->mMeshes[k], scene->mNumMeshes);
    const aiMesh* m = scene->mMeshes[node->mMeshes[k]];
    PPRNET_CHECK(m && (m->mNumVertices == 0 || m->mVertices), "mesh {}: mesh {} has no vertices",
                 path, node->mMeshes[k]);
    const size_t off = raw.vertices.size();
    PPRNET_CHECK(off + m->mNumVertices < static_cast<size_t>(std::numeric_limits<int>::max()),
                 "mesh {}: too many vertices", path);
    for (unsigned v = 0; v < m->mNumVertices; ++v) {
      const aiVector3D p = T * m->mVertices[v];
      raw.vertices.emplace_back(p.x, p.y, p.z);
    }
    std::vector<int> polygon;
    for (unsigned f = 0; f < m->mNumFaces; ++f) {
      const aiFace& face = m->mFaces[f];
      polygon.clear();
      for (unsigned i = 0; i < face.mNumIndices; ++i) {
        PPRNET_CHECK(face.mIndices[i] < m->mNumVertices,
                     "mesh {}: face {} of mesh {} refers to vertex {} of {}", path, f,
                     node->mMeshes[k], face.mIndices[i], m->mNumVertices);
        polygon.push_back(static_cast<int>(off + face.mIndices[i]));
      }
      add_polygon(raw, polygon);
    }
  }
  for (unsigned c = 0; c < node->mNumChildren; ++c)
    if (node->mChildren[c]) gather_node(scene, node->mChildren[c], T, depth + 1, raw, path);
}

// Formats pprnet does not read itself: Assimp's importer with its structure
// validation and no post-processing (its post-processing steps crash on
// malformed input); node transforms, triangulation and welding are done here.
RawMesh read_with_assimp(const std::string& path) {
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile(path, aiProcess_ValidateDataStructure);
  PPRNET_CHECK(scene != nullptr, "mesh {}: cannot parse: {}", path, importer.GetErrorString());
  RawMesh raw;
  if (scene->mRootNode) {
    gather_node(scene, scene->mRootNode, aiMatrix4x4(), 0, raw, path);
  } else {
    aiNode all;  // no hierarchy: every mesh once, untransformed
    std::vector<unsigned> ids(scene->mNumMeshes);
    for (unsigned k = 0; k < scene->mNumMeshes; ++k) ids[k] = k;
    all.mNumMeshes = scene->mNumMeshes;
    all.mMeshes = ids.data();
    gather_node(scene, &all, aiMatrix4x4(), 0, raw, path);
    all.mNumMeshes = 0;
    all.mMeshes = nullptr;
  }
  return raw;
}

std::string read_mesh_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  PPRNET_CHECK(in.good(), "mesh {}: cannot open for reading", path);
  std::ostringstream s;
  s << in.rdbuf();
  PPRNET_CHECK(!in.bad(), "mesh {}: read error", path);
  return s.str();
}

bool own_format(const std::string& ext) { return ext == ".ply" || ext == ".obj" || ext == ".stl"; }

RawMesh parse_own_format(const std::string& bytes, const std::string& ext,
                         const std::string& where) {
  if (ext == ".ply") return parse_ply_mesh(bytes, where);
  if (ext == ".obj") return parse_obj_mesh(bytes, where);
  if (ext == ".stl") return parse_stl_mesh(bytes, where);
  fail("{}: unknown mesh format '{}'", where, ext);
}

TriangleMesh finish_mesh(RawMesh raw, const std::string& path, const MeshLoadOptions& options,
                         MeshLoadReport& report, MeshLoadReport* report_out);

}  // namespace

TriangleMesh load_mesh(const std::string& path, const MeshLoadOptions& options,
                       MeshLoadReport* report_out) {
  MeshLoadReport report;
  report.path = path;
  report.scale_to_metres = unit_scale(options.units);
  std::error_code ec;
  PPRNET_CHECK(fs::exists(path, ec), "mesh {}: no such file", path);
  PPRNET_CHECK(fs::is_regular_file(path, ec), "mesh {}: not a regular file", path);
  {
    std::ifstream probe(path, std::ios::binary);
    PPRNET_CHECK(probe.good(), "mesh {}: cannot open for reading", path);
    PPRNET_CHECK(probe.peek() != std::ifstream::traits_type::eof(), "mesh {}: the file is empty",
                 path);
  }
  const std::string ext = lower_extension(path);
  RawMesh raw = own_format(ext) ? parse_own_format(read_mesh_bytes(path), ext, "mesh " + path)
                                : read_with_assimp(path);
  return finish_mesh(std::move(raw), path, options, report, report_out);
}

TriangleMesh load_mesh_from_memory(const std::string& bytes, const std::string& format,
                                   const std::string& where, const MeshLoadOptions& options,
                                   MeshLoadReport* report_out) {
  MeshLoadReport report;
  report.path = where;
  report.scale_to_metres = unit_scale(options.units);
  std::string ext = "." + format;
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  PPRNET_CHECK(own_format(ext), "mesh {}: format '{}' is not one of ply, obj, stl", where, format);
  PPRNET_CHECK(!bytes.empty(), "mesh {}: the file is empty", where);
  return finish_mesh(parse_own_format(bytes, ext, "mesh " + where), where, options, report,
                     report_out);
}

namespace {

TriangleMesh finish_mesh(RawMesh raw_in, const std::string& path, const MeshLoadOptions& options,
                         MeshLoadReport& report, MeshLoadReport* report_out) {
  report.ignored_primitives = raw_in.ignored_primitives;
  TriangleMesh raw;
  raw.triangles = std::move(raw_in.triangles);
  raw.vertices.reserve(raw_in.vertices.size());
  for (size_t v = 0; v < raw_in.vertices.size(); ++v) {
    const Vec3& x = raw_in.vertices[v];
    PPRNET_CHECK(x.allFinite(), "mesh {}: vertex {} is not finite ({}, {}, {})", path, v, x.x(),
                 x.y(), x.z());
    const Vec3 m = x * report.scale_to_metres;
    PPRNET_CHECK(m.cwiseAbs().maxCoeff() <= kMaxMeshCoordinate,
                 "mesh {}: vertex {} ({:.6g}, {:.6g}, {:.6g}) is more than {:g} m from the origin "
                 "(wrong units or a corrupt file)",
                 path, v, x.x(), x.y(), x.z(), kMaxMeshCoordinate);
    raw.vertices.push_back(m);
  }
  PPRNET_CHECK(!raw.triangles.empty(), "mesh {}: no triangles ({} vertices, {} points/lines)", path,
               raw.vertices.size(), report.ignored_primitives);

  // Weld exactly equal positions (across the file's meshes) and drop
  // unreferenced vertices, keeping first-use order.
  TriangleMesh mesh;
  {
    std::map<std::array<double, 3>, int> index;
    std::vector<int> remap(raw.vertices.size(), -1);
    for (auto& f : raw.triangles) {
      Vec3i g;
      for (int k = 0; k < 3; ++k) {
        PPRNET_CHECK(f[k] >= 0 && f[k] < static_cast<int>(raw.vertices.size()),
                     "mesh {}: a face refers to vertex {} of {}", path, f[k], raw.vertices.size());
        int& r = remap[f[k]];
        if (r < 0) {
          const Vec3& x = raw.vertices[f[k]];
          auto [it, inserted] =
              index.emplace(std::array<double, 3>{x.x(), x.y(), x.z()}, int(mesh.vertices.size()));
          if (inserted) mesh.vertices.push_back(x);
          r = it->second;
        }
        g[k] = r;
      }
      mesh.triangles.push_back(g);
    }
  }
  report.vertices = mesh.vertices.size();
  report.triangles = mesh.triangles.size();

  SurfaceProperties props;
  try {
    props = compute_surface_properties(mesh);
  } catch (const Error& e) {
    fail("mesh {}: {}", path, e.what());
  }
  report.zero_area_triangles = static_cast<size_t>(props.zero_area_triangles);
  report.diameter = props.diameter;

  analyse_edges(mesh, report);
  if (!report.watertight)
    warn(report, fmt::format("mesh {}: the surface is not closed: {} boundary edges, {} "
                             "non-manifold edges (an edge should be shared by exactly two "
                             "triangles)",
                             path, report.boundary_edges, report.non_manifold_edges));
  if (report.inconsistent_edges > 0)
    warn(report, fmt::format("mesh {}: {} edges where neighbouring triangles are wound the same "
                             "way (inconsistent orientation)",
                             path, report.inconsistent_edges));
  if (report.zero_area_triangles > 0)
    warn(report, fmt::format("mesh {}: {} zero-area triangles", path, report.zero_area_triangles));
  if (report.diameter > options.warn_diameter_above)
    warn(report, fmt::format("mesh {}: diameter {:.4g} m looks like millimetres; pass --units mm",
                             path, report.diameter));
  if (report.diameter < options.warn_diameter_below)
    warn(report, fmt::format("mesh {}: diameter {:.4g} m is under {} mm; {}", path, report.diameter,
                             options.warn_diameter_below * 1e3,
                             options.units == "mm" ? "is the file in metres? pass --units m"
                                                   : "check the units"));
  if (report_out) *report_out = std::move(report);
  return mesh;
}

}  // namespace

void write_mesh_ply(const std::string& path, const TriangleMesh& mesh,
                    const PlyWriteOptions& options) {
  const int nv = static_cast<int>(mesh.vertices.size());
  for (size_t t = 0; t < mesh.triangles.size(); ++t)
    PPRNET_CHECK(mesh.triangles[t].minCoeff() >= 0 && mesh.triangles[t].maxCoeff() < nv,
                 "write {}: triangle {} refers to a vertex out of range [0, {})", path, t, nv);
  const char* type = options.double_precision ? "double" : "float";
  std::string out = fmt::format(
      "ply\nformat {} 1.0\ncomment pprnet, metres\nelement vertex {}\nproperty {} x\nproperty {} "
      "y\nproperty {} z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
      options.binary ? "binary_big_endian" : "ascii", mesh.vertices.size(), type, type, type,
      mesh.triangles.size());
  if (options.binary) {
    // Big-endian on purpose: Assimp's PLY reader skips whitespace bytes
    // right after "end_header\n", which corrupts a little-endian file whose
    // first data byte happens to be 0x09–0x0d or 0x20 (a common low
    // mantissa byte). A big-endian first byte is sign + exponent, whitespace
    // only for |x| < 1e-18 m, which the first coordinate is flushed from.
    static_assert(sizeof(float) == 4 && sizeof(double) == 8 && sizeof(int32_t) == 4);
    auto put_be = [&out](const void* p, size_t n) {
      const char* c = static_cast<const char*>(p);
      for (size_t k = 0; k < n; ++k) out.push_back(c[n - 1 - k]);
    };
    const uint16_t probe = 1;
    uint8_t little = 0;
    std::memcpy(&little, &probe, 1);
    PPRNET_CHECK(little == 1, "write {}: PLY writing expects a little-endian machine", path);
    bool first = true;
    for (const auto& v : mesh.vertices) {
      for (int k = 0; k < 3; ++k) {
        double x = v[k];
        if (first && std::abs(x) < 1e-18) x = 0;
        first = false;
        if (options.double_precision) {
          put_be(&x, 8);
        } else {
          const float f = static_cast<float>(x);
          put_be(&f, 4);
        }
      }
    }
    for (const auto& f : mesh.triangles) {
      out.push_back(3);
      for (int k = 0; k < 3; ++k) {
        const int32_t i = f[k];
        put_be(&i, 4);
      }
    }
  } else {
    for (const auto& v : mesh.vertices)
      out += options.double_precision
                 ? fmt::format("{:.17g} {:.17g} {:.17g}\n", v.x(), v.y(), v.z())
                 : fmt::format("{:.9g} {:.9g} {:.9g}\n", v.x(), v.y(), v.z());
    for (const auto& f : mesh.triangles) out += fmt::format("3 {} {} {}\n", f[0], f[1], f[2]);
  }
  write_file_atomic(path, out);
}

}  // namespace pprnet::io
