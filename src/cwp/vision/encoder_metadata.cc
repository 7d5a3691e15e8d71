#include "cwp/vision/encoder_metadata.h"

#include <limits>

#include "cwp/core/error.h"
#include "cwp/core/input_limits.h"
#include "cwp/core/json_strict.h"

namespace cwp {
using json = nlohmann::json;

const OptionsTable<EncoderOptions>& EncoderOptionsTable() {
  static const OptionsTable<EncoderOptions> t = [] {
    OptionsTable<EncoderOptions> t("encoder");
    t.Field("input_width", &EncoderOptions::input_width, "image width the encoder takes [px]",
            JsonRange::Closed(16, 1024));
    t.Field("input_height", &EncoderOptions::input_height, "image height [px]",
            JsonRange::Closed(16, 1024));
    t.Field("width_multiplier", &EncoderOptions::width_multiplier,
            "ResNet-18 channel multiplier (1: the paper's full width)",
            JsonRange::OpenClosed(0, 4));
    t.Field("latent_dim", &EncoderOptions::latent_dim, "dimension of the latent code s(I)",
            JsonRange::Closed(1, 1024));
    // phi's size is capped whatever a file claims (docs/inputs.md).
    t.Field("position_hidden", &EncoderOptions::position_hidden, "phi's hidden width",
            JsonRange::Closed(1, kMaxNetworkWidth));
    t.Field("position_layers", &EncoderOptions::position_layers, "phi's layers",
            JsonRange::Closed(2, kMaxNetworkLayers));
    return t;
  }();
  return t;
}

const OptionsTable<EncoderTrainOptions>& EncoderTrainingTable() {
  static const OptionsTable<EncoderTrainOptions> t = [] {
    using O = EncoderTrainOptions;
    OptionsTable<O> t("encoder training");
    t.Field("epochs", &O::epochs, "passes over the training frames", JsonRange::Closed(1, 100000));
    t.Field("batch_size", &O::batch_size, "samples per step", JsonRange::Closed(4, 65536));
    t.Field("near_fraction", &O::near_fraction, "share of each batch drawn near an anchor in time",
            JsonRange::ClosedOpen(0, 1));
    t.Field("near_window_frames", &O::near_window_frames, "how near, in frames",
            JsonRange::Closed(1, 1000000));
    t.Field("learning_rate", &O::learning_rate, "Adam's learning rate",
            JsonRange::OpenClosed(0, 10));
    t.Field("weight_decay", &O::weight_decay, "Adam's weight decay", JsonRange::Closed(0, 1));
    t.Field("final_learning_rate_fraction", &O::final_learning_rate_fraction,
            "cosine decay to this fraction of the learning rate", JsonRange::OpenClosed(0, 1));
    t.Field("validation_fraction", &O::validation_fraction, "share of the trajectories held out",
            JsonRange::Open(0, 1));
    t.Field("frame_stride", &O::frame_stride, "use every k-th frame",
            JsonRange::Closed(1, 1000000));
    t.Field("augment_brightness", &O::augment_brightness,
            "uniform brightness offset in [-b, b] [gray levels]", JsonRange::Closed(0, 255));
    t.Field("augment_contrast", &O::augment_contrast, "contrast gain in [1 - c, 1 + c]",
            JsonRange::ClosedOpen(0, 1));
    t.Field("augment_noise", &O::augment_noise,
            "Gaussian noise std uniform in [0, n] [gray levels]", JsonRange::Closed(0, 255));
    t.Field("augment_erase_probability", &O::augment_erase_probability,
            "probability of one erased rectangle", JsonRange::Closed(0, 1));
    t.Field("seed", &O::seed, "seed of the initialization, the batches and the augmentations");
    return t;
  }();
  return t;
}

json EncoderTrainOptionsJson(const EncoderTrainOptions& o) {
  json j = EncoderTrainingTable().Write(o);
  j["encoder"] = EncoderOptionsTable().Write(o.encoder);
  return j;
}

EncoderTrainOptions EncoderTrainOptionsFromConfig(const json& config, const std::string& file) {
  EncoderTrainOptions o;
  const JsonObject top(config, file, "");
  EncoderOptionsTable().Read(top.Sub("encoder"), &o.encoder);
  EncoderTrainingTable().Read(top.Sub("training"), &o);
  top.Finish();
  return o;
}

void EncoderOptions::Validate() const { EncoderOptionsTable().Check(*this); }

namespace {

// Every field is required; types and ranges are checked before any network is
// built from them, so a corrupt file cannot make libtorch allocate.
EncoderOptions OptionsFromJson(const json& j, const std::string& file) {
  const JsonObject in(j, file, "options");
  for (const char* key : {"input_width", "input_height", "width_multiplier", "latent_dim",
                          "position_hidden", "position_layers"})
    CWP_THROW_IF(!in.Has(key), in.Name(key), " is missing");
  EncoderOptions o;
  EncoderOptionsTable().Read(in, &o);
  try {
    o.Validate();
  } catch (const Error& e) {
    throw Error(file + ": " + e.what());
  }
  return o;
}

// A checkpoint's epoch record; a loss written as null (NaN) reads as NaN.
EncoderEpochStats EpochFromJson(const JsonObject& j) {
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  EncoderEpochStats e;
  e.epoch = j.Int("epoch", 0, 1, 100000);
  e.train_loss = j.Num("train_loss", kNaN);
  e.train_phi = j.Num("train_phi", kNaN);
  e.train_psi = j.Num("train_psi", kNaN);
  e.train_cross = j.Num("train_cross", kNaN);
  e.val_loss = j.Num("val_loss", kNaN);
  e.val_phi = j.Num("val_phi", kNaN);
  e.val_psi = j.Num("val_psi", kNaN);
  e.val_cross = j.Num("val_cross", kNaN);
  e.learning_rate = j.Num("learning_rate", kNaN);
  e.wall_s = j.Num("wall_s", kNaN);
  j.Finish();
  return e;
}

}  // namespace

EncoderMetadata ParseEncoderMetadata(std::string_view text, const std::string& file) {
  const json j = ParseJsonStrict(text, file);
  CWP_THROW_IF(!j.is_object(), file, ": not a cwp encoder (not a JSON object)");
  const JsonObject top(j, file, "");
  const std::string format = top.Str("format", "");
  CWP_THROW_IF(format != "cwp-encoder", file, ": not a cwp encoder (format '", format, "')");
  CWP_THROW_IF(!top.Has("options"), top.Name("options"), " is missing");
  EncoderMetadata m;
  m.options = OptionsFromJson(top.Raw("options"), file);
  m.checksum = top.Str("checksum", "");
  return m;
}

EncoderCheckpointMetadata ParseEncoderCheckpointMetadata(std::string_view text,
                                                         const std::string& file, int max_epoch) {
  const json j = ParseJsonStrict(text, file);
  CWP_THROW_IF(!j.is_object(), file, ": not an encoder checkpoint");
  const JsonObject meta(j, file, "");
  CWP_THROW_IF(meta.Str("format", "") != "cwp-encoder-checkpoint", file,
               ": not an encoder checkpoint");
  EncoderCheckpointMetadata m;
  if (meta.Has("options")) m.options = meta.Raw("options");
  m.data = meta.Str("data", "");
  m.checksum = meta.Str("checksum", "");
  // The epoch and history are checked before the weights are loaded: an epoch
  // past the configured ones would make the remaining step count negative.
  CWP_THROW_IF(!meta.Has("epoch"), meta.Name("epoch"), " is missing");
  m.epoch = static_cast<int>(meta.Int("epoch", 0, 0, max_epoch));
  CWP_THROW_IF(!meta.Has("history"), meta.Name("history"), " is missing");
  const json& history = meta.Raw("history");
  CWP_THROW_IF(!history.is_array() || static_cast<int>(history.size()) != m.epoch,
               meta.Name("history"), " must be an array of ", m.epoch,
               " epochs (one per epoch done), got ",
               history.is_array() ? std::to_string(history.size()) + " entries"
                                  : std::string(history.type_name()));
  for (std::size_t i = 0; i < history.size(); ++i) {
    m.history.push_back(
        EpochFromJson(JsonObject(history[i], file, "history[" + std::to_string(i) + "]")));
    CWP_THROW_IF(m.history.back().epoch != static_cast<int>(i) + 1, file, ": history[", i,
                 "].epoch must be ", i + 1, ", got ", m.history.back().epoch);
  }
  return m;
}

nlohmann::json EncoderHistoryJson(const std::vector<EncoderEpochStats>& history) {
  nlohmann::json j = nlohmann::json::array();
  for (const auto& e : history)
    j.push_back({{"epoch", e.epoch},
                 {"train_loss", e.train_loss},
                 {"train_phi", e.train_phi},
                 {"train_psi", e.train_psi},
                 {"train_cross", e.train_cross},
                 {"val_loss", e.val_loss},
                 {"val_phi", e.val_phi},
                 {"val_psi", e.val_psi},
                 {"val_cross", e.val_cross},
                 {"learning_rate", e.learning_rate},
                 {"wall_s", e.wall_s}});
  return j;
}

}  // namespace cwp
