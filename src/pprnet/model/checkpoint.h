// pprnet/model/checkpoint.h — self-describing model checkpoints.
//
// One file (LibTorch's zip archive format) holding:
//   "format"     = "pprnet-checkpoint", "version" = 1
//   "config"     the NetConfig as JSON text: load_model rebuilds the network
//   "model"      parameters and buffers, nested per submodule (the layout of
//                torch::nn::Module::save, so torch::load(net, path) also works)
//   "optimizer"  (optional) the optimiser state (torch::optim::Optimizer::save)
//   "step"       training step (int)
//   "meta"       free JSON text (epoch, loss, data description…)
// After the archive, a 24-byte footer: "PPRNSUM1", the archive's length and
// its FNV-1a-64 (u64 little-endian each); loading verifies it and names a
// corrupt or truncated file. Zip readers skip the footer (torch::load and
// Python's zipfile still read the file). Files written before the footer
// existed (no footer, the zip end record last) load unverified.
// Writes are atomic (serialised in memory, then io::write_file_atomic).
// Errors (pprnet::Error) name the file, and for a mismatch the tensor.
#pragma once

#include "pprnet/model/checkpoint_config.h"
#include "pprnet/model/net_config.h"
#include "pprnet/model/pprnet_net.h"

#include <torch/torch.h>
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace pprnet::model {

/// Saves `net` (+ `optimizer` when not null) to `path`.
void save_checkpoint(const std::string& path, PPRNet& net,
                     const torch::optim::Optimizer* optimizer = nullptr, int64_t step = 0,
                     const nlohmann::json& meta = nlohmann::json::object());

/// A network rebuilt from a checkpoint's own config.
struct LoadedModel {
  PPRNet net{nullptr};
  int64_t step = 0;
  nlohmann::json meta;
  bool has_optimizer = false;
};
/// Rebuilds the network from the saved config and loads its weights (the
/// network is in train mode like any new module; call ->eval() for inference).
LoadedModel load_model(const std::string& path);

/// Loads weights (and, when `optimizer` is not null, the optimiser state)
/// into an existing network. Throws pprnet::Error when the saved config
/// differs from net->config() (naming the fields), when a tensor is missing
/// or has another shape (naming it), or when the optimiser state is absent.
/// Returns the saved step.
int64_t load_checkpoint(const std::string& path, PPRNet& net,
                        torch::optim::Optimizer* optimizer = nullptr);

/// Initialises a network from another one's weights where the two differ
/// only in the number of classes (a mixed-bin model started from a
/// single-part one), in the points per cloud (npoints, which no weight
/// depends on) or in the confidence head (added or dropped): every tensor
/// whose name and shape agree is copied, the others — the semantic head, a
/// new confidence head, and the first layer of each pose head, whose input
/// grows by the class scores — keep their fresh initialisation. A network
/// that adds point features (NetConfig::point_features) to one without
/// any: its two layers that read them (the first of sa0's MLP and of
/// fp0's) take the file's weights in their leading input columns and zeros
/// in the new ones, so it computes what the file's network computes until
/// training moves them (not "fresh"). Throws pprnet::Error when the configs
/// differ in anything else (naming the fields), or when the file has
/// point features this network lacks. Returns the names left fresh.
std::vector<std::string> init_matching_weights(const std::string& path, PPRNet& net);

/// Writes the network of checkpoint `in` without its optimiser state to
/// `out` (atomically; `out` may equal `in`): a model to ship or deploy,
/// about a third of a training checkpoint's size (Adam keeps two moments
/// per weight). Step and meta are kept; meta gains "weights_only": true.
/// Such a file predicts, evaluates and starts a training (--init-from) but
/// cannot --resume one. Throws pprnet::Error naming the file.
void export_weights(const std::string& in, const std::string& out);

// read_checkpoint_config (only the saved config): pprnet/model/checkpoint_config.h.

}  // namespace pprnet::model
