#include "cwp/vision/encoder_metadata.h"

#include <limits>

#include "cwp/core/error.h"
#include "cwp/core/input_limits.h"
#include "cwp/core/json_strict.h"

namespace cwp {
using json = nlohmann::json;

void EncoderOptions::Validate() const {
  CWP_THROW_IF(input_width < 16 || input_height < 16 || input_width > 1024 || input_height > 1024,
               "encoder: input size must be between 16x16 and 1024x1024 px, got ", input_width, "x",
               input_height);
  CWP_THROW_IF(!(width_multiplier > 0 && width_multiplier <= 4),
               "encoder: width_multiplier must be in (0, 4], got ", width_multiplier);
  CWP_THROW_IF(latent_dim < 1 || latent_dim > 1024,
               "encoder: latent_dim must be in [1, 1024], got ", latent_dim);
  // phi is position_layers dense layers of position_hidden units; the caps bound
  // its weights whatever a file claims (docs/inputs.md).
  CWP_THROW_IF(position_hidden < 1 || position_hidden > kMaxNetworkWidth,
               "encoder: position_hidden must be in [1, ", kMaxNetworkWidth, "], got ",
               position_hidden);
  CWP_THROW_IF(position_layers < 2 || position_layers > kMaxNetworkLayers,
               "encoder: position_layers must be in [2, ", kMaxNetworkLayers, "], got ",
               position_layers);
}

namespace {

// Every field is required; types and ranges are checked before any network is
// built from them, so a corrupt file cannot make libtorch allocate.
EncoderOptions OptionsFromJson(const json& j, const std::string& file) {
  const JsonObject in(j, file, "options");
  for (const char* key : {"input_width", "input_height", "width_multiplier", "latent_dim",
                          "position_hidden", "position_layers"})
    CWP_THROW_IF(!in.Has(key), in.Name(key), " is missing");
  EncoderOptions o;
  o.input_width = in.Int("input_width", 0, 16, 1024);
  o.input_height = in.Int("input_height", 0, 16, 1024);
  o.width_multiplier = in.Num("width_multiplier", 0, JsonRange::OpenClosed(0, 4));
  o.latent_dim = in.Int("latent_dim", 0, 1, 1024);
  o.position_hidden = in.Int("position_hidden", 0, 1, kMaxNetworkWidth);
  o.position_layers = in.Int("position_layers", 0, 2, kMaxNetworkLayers);
  in.Finish();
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

json EncoderOptionsJsonObject(const EncoderOptions& o) {
  return {{"input_width", o.input_width},           {"input_height", o.input_height},
          {"width_multiplier", o.width_multiplier}, {"latent_dim", o.latent_dim},
          {"position_hidden", o.position_hidden},   {"position_layers", o.position_layers}};
}

std::string EncoderOptionsToJson(const EncoderOptions& o) {
  return EncoderOptionsJsonObject(o).dump();
}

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

}  // namespace cwp
