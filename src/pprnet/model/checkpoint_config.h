// pprnet/model/checkpoint_config.h — a checkpoint's network config, without
// torch in the header: for the commands that only look at a model file
// (pprnet fit picks its preset from an --init-from checkpoint) and must not
// pay the ~18 s a torch/torch.h include costs to compile. Implemented in
// checkpoint.cpp, which reads the archive (pprnet/model/checkpoint.h).
#pragma once

#include "pprnet/model/net_config.h"

#include <string>

namespace pprnet::model {

/// Only the saved config (cheap: no weights are copied). Throws
/// pprnet::Error naming the file when it is not a readable checkpoint.
NetConfig read_checkpoint_config(const std::string& path);

}  // namespace pprnet::model
