#include "pprnet/model/checkpoint.h"

#include "pprnet/core/error.h"
#include "pprnet/io/json_io.h"

#include <cstring>
#include <fstream>
#include <iterator>
#include <sstream>

namespace pprnet::model {

namespace {
constexpr const char* kFormat = "pprnet-checkpoint";
constexpr int64_t kVersion = 1;

std::string read_string(torch::serialize::InputArchive& ar, const char* key,
                        const std::string& path) {
  c10::IValue v;
  if (!ar.try_read(key, v) || !v.isString())
    fail("checkpoint {}: missing or invalid entry '{}'", path, key);
  return v.toStringRef();
}

// The checksum footer after the zip archive (which zip readers, LibTorch's
// included, skip: they find the archive from its end record's offsets).
constexpr char kFooterMagic[8] = {'P', 'P', 'R', 'N', 'S', 'U', 'M', '1'};
constexpr size_t kFooterSize = 24;  // magic, payload length (u64 LE), FNV-1a-64 (u64 LE)

uint64_t fnv1a64(const char* data, size_t n) {
  uint64_t h = 0xcbf29ce484222325ull;
  for (size_t i = 0; i < n; ++i) {
    h ^= static_cast<uint8_t>(data[i]);
    h *= 0x100000001b3ull;
  }
  return h;
}

void put_u64(std::string& s, uint64_t v) {
  for (int i = 0; i < 8; ++i) s.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
uint64_t get_u64(const char* p) {
  uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | static_cast<uint8_t>(p[i]);
  return v;
}

/// The archive bytes of a checkpoint file, the checksum verified. A file
/// without the footer (written before checksums) must end with the zip end
/// record; it loads unverified.
std::string verified_payload(std::string bytes, const std::string& path) {
  const size_t n = bytes.size();
  if (n >= kFooterSize && std::memcmp(bytes.data() + n - kFooterSize, kFooterMagic, 8) == 0) {
    const char* f = bytes.data() + n - kFooterSize;
    const uint64_t len = get_u64(f + 8), sum = get_u64(f + 16);
    if (len != n - kFooterSize)
      fail("checkpoint {}: truncated or corrupt (the checksum footer says {} bytes, the file "
           "holds {})",
           path, len, n - kFooterSize);
    const uint64_t actual = fnv1a64(bytes.data(), n - kFooterSize);
    if (actual != sum)
      fail("checkpoint {}: corrupt: checksum mismatch (FNV-1a-64 {:016x}, footer {:016x})", path,
           actual, sum);
    bytes.resize(n - kFooterSize);
    return bytes;
  }
  // Legacy: the zip end-of-central-directory record (no comment) closes the file.
  static const char eocd[4] = {'P', 'K', 5, 6};
  if (n < 22 || std::memcmp(bytes.data() + n - 22, eocd, 4) != 0 || bytes[n - 2] != 0 ||
      bytes[n - 1] != 0)
    fail("checkpoint {}: truncated or corrupt (neither a checksum footer nor a zip end record "
         "at the end of the file)",
         path);
  return bytes;
}

/// Opens and parses the archive; every failure names the file.
void open_archive(const std::string& path, torch::serialize::InputArchive& ar) {
  std::ifstream f(path, std::ios::binary);
  if (!f) fail("checkpoint {}: cannot open the file", path);
  std::string bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (f.bad()) fail("checkpoint {}: read error", path);
  std::istringstream buf(verified_payload(std::move(bytes), path));
  try {
    ar.load_from(buf);
  } catch (const std::exception& e) {
    std::string what = e.what();
    if (auto nl = what.find('\n'); nl != std::string::npos) what.resize(nl);
    fail("checkpoint {}: not a readable checkpoint (truncated or corrupt?): {}", path, what);
  }
  c10::IValue fmt_v;
  if (!ar.try_read("format", fmt_v) || !fmt_v.isString() || fmt_v.toStringRef() != kFormat)
    fail("checkpoint {}: not a pprnet checkpoint (no format tag '{}')", path, kFormat);
  c10::IValue ver;
  if (!ar.try_read("version", ver) || !ver.isInt() || ver.toInt() != kVersion)
    fail("checkpoint {}: unsupported checkpoint version (expected {})", path, kVersion);
}

NetConfig config_of(torch::serialize::InputArchive& ar, const std::string& path) {
  const std::string text = read_string(ar, "config", path);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    fail("checkpoint {}: the saved config is not valid JSON ({})", path, e.what());
  }
  return net_config_from_json(j, "checkpoint " + path + ": config");
}

/// Copies every parameter and buffer of `module` from `ar`; `prefix` is the
/// dotted path for messages. With `fresh` null a missing tensor or another
/// shape is an error naming it; otherwise such tensors keep their values and
/// their dotted names are appended to `fresh`.
void load_tensors(torch::nn::Module& module, torch::serialize::InputArchive& ar,
                  const std::string& prefix, const std::string& path,
                  std::vector<std::string>* fresh = nullptr, bool widen_inputs = false) {
  torch::NoGradGuard no_grad;
  // widen_inputs: the network reads more input channels than the file's
  // (point features added); the layers that read them, under sa0 and fp0,
  // differ from the file only in dim 1 (input columns), the new ones last.
  auto widened = [&](const torch::Tensor& src, const torch::Tensor& dst) {
    if (!widen_inputs || src.dim() != dst.dim() || src.dim() < 2) return false;
    if (prefix.rfind("sa0.", 0) != 0 && prefix.rfind("fp0.", 0) != 0) return false;
    for (int64_t d = 0; d < src.dim(); ++d)
      if (d != 1 && src.size(d) != dst.size(d)) return false;
    return src.size(1) < dst.size(1);
  };
  auto load_one = [&](const std::string& name, torch::Tensor& dst, bool is_buffer) {
    torch::Tensor src;
    const bool found = ar.try_read(name, src, is_buffer);
    if (found && src.sizes() == dst.sizes()) {
      dst.copy_(src);
    } else if (found && widened(src, dst)) {
      dst.zero_();
      dst.narrow(1, 0, src.size(1)).copy_(src);
    } else if (fresh) {
      fresh->push_back(prefix + name);
    } else if (!found) {
      fail("checkpoint {}: tensor '{}{}' is missing", path, prefix, name);
    } else {
      fail("checkpoint {}: tensor '{}{}' has shape {} in the file, {} in the network", path, prefix,
           name, c10::str(src.sizes()), c10::str(dst.sizes()));
    }
  };
  for (auto& p : module.named_parameters(/*recurse=*/false)) load_one(p.key(), p.value(), false);
  for (auto& b : module.named_buffers(/*recurse=*/false)) load_one(b.key(), b.value(), true);
  for (auto& child : module.named_children()) {
    torch::serialize::InputArchive sub;
    if (ar.try_read(child.key(), sub)) {
      load_tensors(*child.value(), sub, prefix + child.key() + ".", path, fresh, widen_inputs);
    } else if (fresh) {
      for (auto& p : child.value()->named_parameters())
        fresh->push_back(prefix + child.key() + "." + p.key());
    } else {
      fail("checkpoint {}: module '{}{}' is missing", path, prefix, child.key());
    }
  }
}

/// for_init: leave out num_classes, npoints, confidence_head and the point
/// features (what init_matching_weights may change; it checks the features).
std::string config_difference(const NetConfig& a, const NetConfig& b, bool for_init = false) {
  const nlohmann::json ja = to_json(a), jb = to_json(b);
  std::string diff;
  for (auto it = ja.begin(); it != ja.end(); ++it) {
    if (it.key() == "preset" || it.key() == "bn_momentum") continue;  // not architecture
    if (for_init && (it.key() == "num_classes" || it.key() == "npoints" ||
                     it.key() == "confidence_head" || it.key() == "input_feature_dims" ||
                     it.key() == "point_features" || it.key() == "normal_neighbours"))
      continue;
    if (!jb.contains(it.key()) || jb[it.key()] != it.value()) {
      if (!diff.empty()) diff += ", ";
      diff += fmt::format("{} (file {}, network {})", it.key(), it.value().dump(),
                          jb.contains(it.key()) ? jb[it.key()].dump() : "absent");
    }
  }
  return diff;
}
}  // namespace

void save_checkpoint(const std::string& path, PPRNet& net, const torch::optim::Optimizer* optimizer,
                     int64_t step, const nlohmann::json& meta) {
  PPRNET_CHECK(!net.is_empty(), "save_checkpoint {}: the network is empty", path);
  torch::serialize::OutputArchive ar;
  ar.write("format", c10::IValue(std::string(kFormat)));
  ar.write("version", c10::IValue(kVersion));
  ar.write("config", c10::IValue(to_json(net->config()).dump()));
  ar.write("step", c10::IValue(step));
  ar.write("meta", c10::IValue(meta.dump()));
  torch::serialize::OutputArchive model_ar;
  net->save(model_ar);
  ar.write("model", model_ar);
  if (optimizer) {
    torch::serialize::OutputArchive opt_ar;
    optimizer->save(opt_ar);
    ar.write("optimizer", opt_ar);
  }
  std::ostringstream out;
  try {
    ar.save_to(out);
  } catch (const std::exception& e) {
    fail("checkpoint {}: cannot serialise: {}", path, e.what());
  }
  std::string bytes = out.str();
  const uint64_t sum = fnv1a64(bytes.data(), bytes.size());
  const uint64_t len = bytes.size();
  bytes.append(kFooterMagic, 8);
  put_u64(bytes, len);
  put_u64(bytes, sum);
  io::write_file_atomic(path, bytes);
}

void export_weights(const std::string& in, const std::string& out) {
  LoadedModel m = load_model(in);
  nlohmann::json meta = m.meta.is_object() ? m.meta : nlohmann::json::object();
  meta["weights_only"] = true;
  save_checkpoint(out, m.net, nullptr, m.step, meta);
}

std::vector<std::string> init_matching_weights(const std::string& path, PPRNet& net) {
  PPRNET_CHECK(!net.is_empty(), "init_matching_weights {}: the network is empty", path);
  torch::serialize::InputArchive ar;
  open_archive(path, ar);
  const NetConfig saved = config_of(ar, path);
  const std::string diff = config_difference(saved, net->config(), /*for_init=*/true);
  if (!diff.empty())
    fail("checkpoint {}: its network differs from this one in more than the number of classes "
         "and points and the confidence head: {}",
         path, diff);
  const NetConfig& mine = net->config();
  const bool widen = saved.input_feature_dims == 0 && mine.input_feature_dims > 0;
  PPRNET_CHECK(widen || (saved.input_feature_dims == mine.input_feature_dims &&
                         saved.point_features == mine.point_features),
               "checkpoint {}: its network reads point features \"{}\" ({} channels), this one "
               "\"{}\" ({}); a network can only add features to one without any",
               path, saved.point_features, saved.input_feature_dims, mine.point_features,
               mine.input_feature_dims);
  torch::serialize::InputArchive model_ar;
  if (!ar.try_read("model", model_ar)) fail("checkpoint {}: no 'model' entry", path);
  std::vector<std::string> fresh;
  load_tensors(*net, model_ar, "", path, &fresh, widen);
  return fresh;
}

NetConfig read_checkpoint_config(const std::string& path) {
  torch::serialize::InputArchive ar;
  open_archive(path, ar);
  return config_of(ar, path);
}

namespace {
int64_t load_into(torch::serialize::InputArchive& ar, const std::string& path, PPRNet& net,
                  torch::optim::Optimizer* optimizer, bool* has_optimizer, nlohmann::json* meta) {
  torch::serialize::InputArchive model_ar;
  if (!ar.try_read("model", model_ar)) fail("checkpoint {}: no 'model' entry", path);
  load_tensors(*net, model_ar, "", path);
  torch::serialize::InputArchive opt_ar;
  const bool has_opt = ar.try_read("optimizer", opt_ar);
  if (has_optimizer) *has_optimizer = has_opt;
  if (optimizer) {
    if (!has_opt) fail("checkpoint {}: holds no optimiser state", path);
    try {
      optimizer->load(opt_ar);
    } catch (const std::exception& e) {
      std::string what = e.what();
      if (auto nl = what.find('\n'); nl != std::string::npos) what.resize(nl);
      fail("checkpoint {}: the optimiser state does not fit this optimiser: {}", path, what);
    }
  }
  c10::IValue step;
  if (!ar.try_read("step", step) || !step.isInt()) fail("checkpoint {}: no 'step' entry", path);
  if (meta) {
    const std::string text = read_string(ar, "meta", path);
    try {
      *meta = nlohmann::json::parse(text);
    } catch (const nlohmann::json::exception& e) {
      fail("checkpoint {}: 'meta' is not valid JSON ({})", path, e.what());
    }
  }
  return step.toInt();
}
}  // namespace

LoadedModel load_model(const std::string& path) {
  torch::serialize::InputArchive ar;
  open_archive(path, ar);
  LoadedModel m;
  m.net = PPRNet(config_of(ar, path));
  m.step = load_into(ar, path, m.net, nullptr, &m.has_optimizer, &m.meta);
  return m;
}

int64_t load_checkpoint(const std::string& path, PPRNet& net, torch::optim::Optimizer* optimizer) {
  PPRNET_CHECK(!net.is_empty(), "load_checkpoint {}: the network is empty", path);
  torch::serialize::InputArchive ar;
  open_archive(path, ar);
  const NetConfig saved = config_of(ar, path);
  const std::string diff = config_difference(saved, net->config());
  if (!diff.empty()) fail("checkpoint {}: its config differs from the network's: {}", path, diff);
  return load_into(ar, path, net, optimizer, nullptr, nullptr);
}

}  // namespace pprnet::model
