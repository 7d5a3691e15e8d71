#include "cwp/vision/encoder_metadata.h"

#include <cmath>
#include <limits>

#include "cwp/core/error.h"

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
  CWP_THROW_IF(position_hidden < 1 || position_layers < 2,
               "encoder: position_hidden must be >= 1 and position_layers >= 2, got ",
               position_hidden, " and ", position_layers);
}

namespace {

// The string value of `key` of object `j`, or `fallback` when absent; a value of
// another type is an error (json::value would throw json::type_error).
std::string StringOr(const json& j, const char* key, const std::string& fallback,
                     const std::string& file) {
  const auto it = j.find(key);
  if (it == j.end()) return fallback;
  CWP_THROW_IF(!it->is_string(), file, ": '", key, "' must be a string, got ", it->type_name());
  return it->get<std::string>();
}

// An int: a JSON integer, or a number with an integral value, in int's range
// (json::get<int> converts a float out of range with undefined behaviour).
int IntOf(const json& v, const char* key, const std::string& what) {
  CWP_THROW_IF(!v.is_number(), what, key, " must be an integer, got ", v.type_name());
  const double d = v.get<double>();
  const bool integral = v.is_number_integer() || std::floor(d) == d;
  CWP_THROW_IF(!integral || !(d >= std::numeric_limits<int>::min()) ||
                   !(d <= std::numeric_limits<int>::max()),
               what, key, " must be an integer in int's range, got ", v.dump());
  if (v.is_number_unsigned()) return static_cast<int>(v.get<std::uint64_t>());
  if (v.is_number_integer()) return static_cast<int>(v.get<std::int64_t>());
  return static_cast<int>(d);
}

double NumberOf(const json& v, const char* key, const std::string& what) {
  CWP_THROW_IF(!v.is_number(), what, key, " must be a number, got ", v.type_name());
  return v.get<double>();
}

const json& At(const json& j, const char* key, const std::string& what) {
  const auto it = j.find(key);
  CWP_THROW_IF(it == j.end(), what, "missing '", key, "'");
  return *it;
}

EncoderOptions OptionsFromJson(const json& j, const std::string& file) {
  const std::string what = file + ": bad encoder options (";
  EncoderOptions o;
  try {
    CWP_THROW_IF(!j.is_object(), "options must be an object, got ", j.type_name());
    o.input_width = IntOf(At(j, "input_width", ""), "input_width", "");
    o.input_height = IntOf(At(j, "input_height", ""), "input_height", "");
    o.width_multiplier = NumberOf(At(j, "width_multiplier", ""), "width_multiplier", "");
    o.latent_dim = IntOf(At(j, "latent_dim", ""), "latent_dim", "");
    o.position_hidden = IntOf(At(j, "position_hidden", ""), "position_hidden", "");
    o.position_layers = IntOf(At(j, "position_layers", ""), "position_layers", "");
  } catch (const Error& e) {
    throw Error(what + e.what() + ")");
  }
  try {
    o.Validate();
  } catch (const Error& e) {
    throw Error(file + ": " + e.what());
  }
  return o;
}

EncoderEpochStats EpochFromJson(const json& j, const std::string& what) {
  CWP_THROW_IF(!j.is_object(), what, "must be an object, got ", j.type_name());
  EncoderEpochStats e;
  e.epoch = IntOf(At(j, "epoch", what), "epoch", what);
  auto num = [&](const char* key) { return NumberOf(At(j, key, what), key, what); };
  e.train_loss = num("train_loss");
  e.train_phi = num("train_phi");
  e.train_psi = num("train_psi");
  e.train_cross = num("train_cross");
  e.val_loss = num("val_loss");
  e.val_phi = num("val_phi");
  e.val_psi = num("val_psi");
  e.val_cross = num("val_cross");
  e.learning_rate = num("learning_rate");
  e.wall_s = num("wall_s");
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
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception&) {  // parse_error, or out_of_range for a number like 1e400
    throw Error(file + ": invalid JSON");
  }
  CWP_THROW_IF(!j.is_object(), file, ": not a cwp encoder (not a JSON object)");
  const std::string format = StringOr(j, "format", "", file);
  CWP_THROW_IF(format != "cwp-encoder", file, ": not a cwp encoder (format '", format, "')");
  EncoderMetadata m;
  const auto options = j.find("options");
  m.options = OptionsFromJson(options == j.end() ? json::object() : *options, file);
  m.checksum = StringOr(j, "checksum", "", file);
  return m;
}

EncoderCheckpointMetadata ParseEncoderCheckpointMetadata(std::string_view text,
                                                         const std::string& file) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception&) {
    throw Error(file + ": invalid JSON (corrupted checkpoint)");
  }
  CWP_THROW_IF(!j.is_object() || StringOr(j, "format", "", file) != "cwp-encoder-checkpoint", file,
               ": not an encoder checkpoint");
  EncoderCheckpointMetadata m;
  const auto options = j.find("options");
  if (options != j.end()) m.options = *options;
  m.data = StringOr(j, "data", "", file);
  m.checksum = StringOr(j, "checksum", "", file);
  const std::string what = file + ": ";
  m.epoch = IntOf(At(j, "epoch", what), "epoch", what);
  CWP_THROW_IF(m.epoch < 0, file, ": epoch must be >= 0, got ", m.epoch);
  const json& history = At(j, "history", what);
  CWP_THROW_IF(!history.is_array(), file, ": history must be an array, got ", history.type_name());
  CWP_THROW_IF(history.size() != static_cast<std::size_t>(m.epoch), file, ": history has ",
               history.size(), " epochs for epoch ", m.epoch);
  for (std::size_t k = 0; k < history.size(); ++k)
    m.history.push_back(EpochFromJson(history[k], what + "history[" + std::to_string(k) + "] "));
  return m;
}

}  // namespace cwp
