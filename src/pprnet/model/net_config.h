// pprnet/model/net_config.h — the PPR-Net architecture as data (torch-free).
//
// A NetConfig fully describes a network: it is saved with every checkpoint
// (as JSON) and a model is rebuilt from it. Three presets:
//   - "paper": PointNet++ MSG exactly as SPEC §2.2 (16384 points);
//   - "fast":  a narrower SSG network on 4096 points for CPU training
//              (see docs/model.md for the measurements behind it);
//   - "wide":  the fast network with every layer twice as wide.
//
// Units: the network works internally in "net units" = metres × input_scale
// (input_scale = 1000: millimetres, like the reference implementation).
// Radii below are in net units (mm). The model's inputs and outputs are in
// metres (see pprnet_net.h).
#pragma once

#include <nlohmann/json_fwd.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace pprnet::model {

/// One set-abstraction level: `npoint` centres by furthest point sampling,
/// then for each scale s a ball query (radius[s], nsample[s]) and a shared
/// MLP mlps[s] (output widths; the input width is implied: 3 relative xyz +
/// the previous level's channels). Single-scale grouping = one scale.
struct SALevel {
  int64_t npoint = 0;
  std::vector<double> radius;              ///< net units (mm), one per scale
  std::vector<int64_t> nsample;            ///< one per scale
  std::vector<std::vector<int64_t>> mlps;  ///< one width list per scale
  /// Output channels: sum over scales of the last width.
  int64_t out_channels() const;
};

/// The whole network.
struct NetConfig {
  std::string preset = "custom";   ///< "paper", "fast", "wide" or "custom" (informational)
  int64_t npoints = 16384;         ///< points per cloud the network is meant for
  int64_t input_feature_dims = 0;  ///< extra per-point input channels (0 = xyz only)
  /// What those channels are, for the programs that feed the network
  /// (train, predict): "" — none, or features a caller supplies itself (the
  /// tests); "normals" — each point's unit surface normal, camera frame,
  /// estimated on the whole cropped cloud before resampling
  /// (cloud/normals.h; input_feature_dims 3). `train --point-features
  /// normals` sets it; with --init-from a network without them grows its
  /// two input layers (sa0's and fp0's first) by zero columns, so that it
  /// starts as the network it continues (init_matching_weights).
  std::string point_features;
  /// With "normals": the neighbours each normal is estimated from
  /// (cloud::NormalOptions::k, 64 since it was measured; a file with
  /// normals and without the field was trained with 16).
  int64_t normal_neighbours = 0;
  int64_t num_classes = 1;         ///< Nc; the semantic head exists only when Nc > 1
  double input_scale = 1000.0;     ///< net units per metre (1000 = mm, as the reference)
  std::vector<SALevel> sa;         ///< coarse-to-fine order of construction (fine first)
  /// Feature-propagation MLP widths, one entry per SA level, listed from the
  /// finest (fp[0] produces the per-point feature) to the coarsest (fp.back()
  /// interpolates the last SA level onto the one before). fp[0].back() is the
  /// per-point feature width fed to the heads.
  std::vector<std::vector<int64_t>> fp;
  /// Heads: hidden widths; the last layer (linear, no BN) is added to these.
  std::vector<int64_t> semantic_head{128, 128};     ///< → Nc logits
  std::vector<int64_t> translation_head{128, 128};  ///< → 3 (offset)
  std::vector<int64_t> rotation_head{128, 128};     ///< → rotation_output_dims()
  /// What the rotation head regresses (pprnet_net.h, rotation_from_params):
  ///   "euler" — 3 Euler angles, the paper's output (the default; every
  ///             model trained before this option existed);
  ///   "6d"    — two 3-vectors, Gram–Schmidt-orthonormalised into the first
  ///             two columns of R (Zhou et al., CVPR 2019: continuous);
  ///   "quat"  — a quaternion (w, x, y, z), normalised.
  /// The loss is the same symmetry-aware distance on the resulting matrices.
  /// Euler stays the default on measurement: docs/model.md, "Rotation-output
  /// ablation" (6D −0.11 validation AP at equal time, quaternion level).
  std::string rotation_output = "euler";
  std::vector<int64_t> visibility_head{64, 64};     ///< → 1
  /// The PPR-Net++ confidence head's hidden widths (Zeng et al., T-ASE
  /// 2021): → 1 logit per point, "is this point's pose vote good?". Its
  /// input is the other heads' input plus their detached outputs (offset,
  /// rotation parameters, visibility). Empty = no confidence head (every
  /// model trained before it existed; the presets). kConfidenceHeadWidths
  /// is what `train --confidence-head` adds.
  std::vector<int64_t> confidence_head{};
  double bn_momentum = 0.5;  ///< initial BN momentum (PyTorch convention), reference 0.5
  double bn_eps = 1e-5;

  bool has_confidence_head() const { return !confidence_head.empty(); }
  /// Width of the rotation head's last layer: 3 (euler), 6 (6d), 4 (quat).
  int64_t rotation_output_dims() const;
  /// Per-point feature width produced by the backbone (fp[0].back()).
  int64_t feature_dim() const;
  /// Throws pprnet::Error naming the first inconsistent field.
  void validate() const;
};

/// The confidence head `train --confidence-head` adds (the reference's widths).
inline const std::vector<int64_t> kConfidenceHeadWidths{64, 64};

/// "paper" — MSG, SPEC §2.2.
NetConfig paper_preset(int64_t num_classes = 1);
/// "fast" — SSG on 4096 points, narrower layers (docs/model.md).
NetConfig fast_preset(int64_t num_classes = 1);
/// "wide" — the fast network with every layer twice as wide (4× its MACs).
NetConfig wide_preset(int64_t num_classes = 1);
/// By name ("paper" | "fast" | "wide"); throws pprnet::Error listing the known names.
NetConfig preset_by_name(const std::string& name, int64_t num_classes = 1);
std::vector<std::string> preset_names();
/// The point features NetConfig::point_features accepts ("" = none).
std::vector<std::string> point_feature_names();
/// Input channels a point_features value needs (normals: 3; "": 0).
int64_t point_feature_dims(const std::string& point_features);
/// The rotation outputs NetConfig::rotation_output accepts.
std::vector<std::string> rotation_output_names();

nlohmann::json to_json(const NetConfig& c);
/// Parses (and validates) a config; `where` names the source in errors.
NetConfig net_config_from_json(const nlohmann::json& j, const std::string& where = "net config");

/// Inputs the confidence head takes beside the other heads' input: the
/// detached offset (3), rotation parameters and visibility (1).
int64_t confidence_extra_inputs(const NetConfig& c);

/// Whether an MLP whose input is gathered from other points — a set
/// abstraction's grouped neighbourhood (3 + feature channels), a feature
/// propagation's interpolated features — runs its first layer before the
/// gathering (layers.h, FirstLayerOrder::Auto): where the gathered input has
/// at least as many channels as that layer's output, so gathering the
/// outputs moves no more data than gathering the inputs.
bool projects_before_gather(int64_t gathered_channels, const std::vector<int64_t>& mlp);

/// Multiply-accumulate counts of the network's 1x1 convolutions (all layers
/// of SA, FP and heads) for one cloud of `npoints` points, batch 1. BN, ReLU,
/// pooling and point operators are not counted.
struct MacCount {
  double sa = 0, fp = 0, heads = 0;
  double total() const { return sa + fp + heads; }
};
/// Nominal: every SA layer once per neighbour slot (centres × nsample), the
/// network as the paper defines it (the figure the throughput goals use).
/// AsRun: what pprnet executes — project-first SA scales
/// (projects_before_gather) run their first layer once per input point plus
/// 3 channels per centre; project-first FP levels run the interpolated
/// features' part of their first layer once per known (coarse) point.
enum class MacMode { Nominal, AsRun };
MacCount count_macs(const NetConfig& c, int64_t npoints, MacMode mode = MacMode::Nominal);

}  // namespace pprnet::model
