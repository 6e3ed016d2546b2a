// apps/pprnet/crop_cli.h — the crop options every command that reads scenes
// shares (predict, baseline ppf, bench predict): what the user has to remove
// the bin (data/scene_crop.h).
//
//   --crop empty-bin|bin-box|none|oracle-segmentation
//   --empty-bin FILE   one capture of the empty bin (implies empty-bin)
//   --bin-box BOX      x0,y0,z0,x1,y1,z1 world metres (implies bin-box)
//   --empty-bin-margin M, --empty-bin-sigmas K, --empty-bin-median R
#pragma once

#include "pprnet/core/error.h"
#include "pprnet/data/scene_crop.h"

#include <CLI/CLI.hpp>

#include <string>

namespace pprnet::cli {

struct CropCli {
  std::string crop;  ///< "" = the command's default
  std::string empty_bin, bin_box;
  double margin = data::CropSpec{}.reference_margin;
  double sigmas = data::CropSpec{}.reference_sigmas;
  int median_radius = data::CropSpec{}.reference_median_radius;
};

inline void add_crop_options(CLI::App* cmd, CropCli& c, const std::string& default_text) {
  cmd->add_option("--crop", c.crop,
                  "Bin removal: empty-bin | bin-box | none | oracle-segmentation (ground truth, "
                  "ablations only); default: " + default_text);
  cmd->add_option("--empty-bin", c.empty_bin,
                  "Depth PNG of the empty bin from the same camera (implies --crop empty-bin)");
  cmd->add_option("--bin-box", c.bin_box,
                  "Keep points in x0,y0,z0,x1,y1,z1 (world, metres; implies --crop bin-box)");
  cmd->add_option("--empty-bin-margin", c.margin,
                  "empty-bin: least margin (m) by which a kept pixel is nearer than the empty bin")
      ->capture_default_str();
  cmd->add_option("--empty-bin-sigmas", c.sigmas,
                  "empty-bin: margin = max(least, this x the noise measured on the capture)")
      ->capture_default_str();
  cmd->add_option("--empty-bin-median", c.median_radius,
                  "empty-bin: median-filter radius of the empty-bin image (pixels)")
      ->capture_default_str();
}

/// The spec the options name; `fallback` when neither --crop nor a file/box
/// is given. Contradictions (e.g. --crop none with --bin-box) are errors.
inline data::CropSpec crop_spec(const CropCli& c, cloud::CropKind fallback) {
  data::CropSpec s;
  s.reference_margin = c.margin;
  s.reference_sigmas = c.sigmas;
  s.reference_median_radius = c.median_radius;
  s.kind = fallback;
  if (!c.crop.empty()) s.kind = cloud::parse_crop_kind(c.crop);
  else if (!c.empty_bin.empty()) s.kind = cloud::CropKind::EmptyBin;
  else if (!c.bin_box.empty()) s.kind = cloud::CropKind::BinBox;
  PPRNET_CHECK(c.empty_bin.empty() || c.bin_box.empty(), "give --empty-bin or --bin-box, not both");
  PPRNET_CHECK(c.empty_bin.empty() || s.kind == cloud::CropKind::EmptyBin,
               "--empty-bin goes with --crop empty-bin, not {}", cloud::to_string(s.kind));
  PPRNET_CHECK(c.bin_box.empty() || s.kind == cloud::CropKind::BinBox,
               "--bin-box goes with --crop bin-box, not {}", cloud::to_string(s.kind));
  s.empty_bin_file = c.empty_bin;
  if (!c.bin_box.empty()) s.box_world = data::parse_box(c.bin_box);
  return s;
}

}  // namespace pprnet::cli
