// apps/pprnet/object_cli.h — the classes a command is given on its command
// line (--part NAME..., --object FILE.json..., --mesh FILE with --units,
// --symmetry, --poseutils), in that order, as data::ObjectSpec (shared by
// generate, render and sensor fit).
#pragma once

#include "pprnet/data/object_source.h"

#include <string>
#include <vector>

namespace pprnet::cli {

inline void append_object_specs(const std::vector<std::string>& parts,
                                const std::vector<std::string>& object_files,
                                const std::string& mesh, const std::string& units,
                                const std::string& symmetry, const std::string& poseutils,
                                std::vector<data::ObjectSpec>& out) {
  for (const auto& p : parts) out.push_back(data::ObjectSpec::part(p));
  for (const auto& f : object_files) out.push_back(data::ObjectSpec::object_file(f));
  if (!mesh.empty()) {
    data::ObjectSpec m = data::ObjectSpec::mesh(mesh, units, symmetry);
    m.poseutils_file = poseutils;
    out.push_back(m);
  }
}

}  // namespace pprnet::cli
