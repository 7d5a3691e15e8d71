#include "cwp/vision/encoder_metadata.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <initializer_list>
#include <string>

#include "cwp/core/error.h"

namespace cwp {
namespace {

using ::testing::HasSubstr;

constexpr const char* kOptions =
    R"({"input_width": 64, "input_height": 48, "width_multiplier": 0.375, "latent_dim": 32,
        "position_hidden": 128, "position_layers": 4})";

std::string Encoder(const std::string& options, const std::string& more = "") {
  return R"({"format": "cwp-encoder", "checksum": "00ff", "options": )" + options + more + "}";
}

std::string Checkpoint(const std::string& epoch, const std::string& history) {
  return R"({"format": "cwp-encoder-checkpoint", "options": {"epochs": 2}, "data": "d1",
             "checksum": "c1", "epoch": )" +
         epoch + R"(, "history": )" + history + "}";
}

// A JSON array of epoch records, one per entry of `epochs`.
std::string History(std::initializer_list<int> epochs) {
  std::string out = "[";
  for (const int k : epochs) {
    if (out.size() > 1) out += ", ";
    out += R"({"epoch": )";
    out += std::to_string(k);
    out += R"(, "train_loss": 1, "train_phi": 0.1, "train_psi": 0.2, "train_cross": 0.3,
             "val_loss": 2, "val_phi": 0.4, "val_psi": 0.5, "val_cross": 0.6,
             "learning_rate": 0.001, "wall_s": 3.5})";
  }
  return out + "]";
}

template <typename F>
std::string ErrorOf(F f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(accepted)";
}

std::string EncoderError(const std::string& text) {
  return ErrorOf([&] { ParseEncoderMetadata(text, "dir/encoder.json"); });
}

std::string CheckpointError(const std::string& text) {
  return ErrorOf([&] { ParseEncoderCheckpointMetadata(text, "dir/checkpoint.json", 100); });
}

TEST(EncoderMetadata, ReadsWhatSaveWrites) {
  EncoderOptions o;
  o.latent_dim = 16;
  const std::string text = Encoder(EncoderOptionsTable().Write(o).dump());
  const EncoderMetadata m = ParseEncoderMetadata(text, "encoder.json");
  EXPECT_EQ(m.options.latent_dim, 16);
  EXPECT_EQ(m.options.input_width, o.input_width);
  EXPECT_EQ(m.options.width_multiplier, o.width_multiplier);
  EXPECT_EQ(m.checksum, "00ff");
}

// The options of kOptions with input_width replaced by `width`.
std::string WithWidth(const std::string& width) {
  std::string o = kOptions;
  const std::string key = R"("input_width": 64)";
  return o.replace(o.find(key), key.size(), R"("input_width": )" + width);
}

// Wrong types, repeated keys and numbers out of range are a cwp::Error naming
// the file and the key (the strict rules of json_strict.h), never a
// json::type_error nor, for a float read as int, undefined behaviour.
TEST(EncoderMetadata, RefusesMalformedFilesNamingThem) {
  EXPECT_THAT(EncoderError("{"), HasSubstr("dir/encoder.json: invalid JSON: parse error"));
  EXPECT_EQ(EncoderError(R"({"format": 1e400})"),
            "dir/encoder.json: invalid JSON: number overflow parsing '1e400'");
  EXPECT_EQ(EncoderError("[1, 2]"), "dir/encoder.json: not a cwp encoder (not a JSON object)");
  EXPECT_EQ(EncoderError(R"({"format": 7})"), "dir/encoder.json: format must be a string, got 7");
  EXPECT_EQ(EncoderError(R"({"format": "cwp-policy-2"})"),
            "dir/encoder.json: not a cwp encoder (format 'cwp-policy-2')");
  EXPECT_EQ(EncoderError(Encoder(kOptions, R"(, "checksum": [1])")),
            "dir/encoder.json: duplicate key 'checksum'");
  EXPECT_EQ(EncoderError(Encoder("[]")), "dir/encoder.json: options must be a JSON object, got []");
  EXPECT_EQ(EncoderError(Encoder(R"({"input_width": 64})")),
            "dir/encoder.json: options.input_height is missing");
  EXPECT_THAT(EncoderError(Encoder(WithWidth("1e300"))),
              HasSubstr("dir/encoder.json: options.input_width must be an integer"));
  EXPECT_THAT(EncoderError(Encoder(WithWidth("64.5"))),
              HasSubstr("dir/encoder.json: options.input_width must be an integer"));
  EXPECT_THAT(EncoderError(Encoder(WithWidth(R"("64")"))),
              HasSubstr("dir/encoder.json: options.input_width must be an integer"));
  EXPECT_THAT(EncoderError(Encoder(WithWidth("8"))),
              HasSubstr("dir/encoder.json: options.input_width must be in [16, 1024], got 8"));
}

TEST(EncoderCheckpointMetadata, ReadsWhatTrainingWrites) {
  const EncoderCheckpointMetadata m =
      ParseEncoderCheckpointMetadata(Checkpoint("2", History({1, 2})), "checkpoint.json", 100);
  EXPECT_EQ(m.epoch, 2);
  ASSERT_EQ(m.history.size(), 2u);
  EXPECT_EQ(m.history[1].epoch, 2);
  EXPECT_EQ(m.history[1].val_cross, 0.6);
  EXPECT_EQ(m.history[0].wall_s, 3.5);
  EXPECT_EQ(m.options, nlohmann::json::parse(R"({"epochs": 2})"));
  EXPECT_EQ(m.data, "d1");
  EXPECT_EQ(m.checksum, "c1");
}

TEST(EncoderCheckpointMetadata, RefusesMalformedFilesNamingThem) {
  EXPECT_THAT(CheckpointError("not json"),
              HasSubstr("dir/checkpoint.json: invalid JSON: parse error"));
  EXPECT_EQ(CheckpointError("3"), "dir/checkpoint.json: not an encoder checkpoint");
  EXPECT_EQ(CheckpointError(R"({"format": "cwp-encoder"})"),
            "dir/checkpoint.json: not an encoder checkpoint");
  EXPECT_EQ(CheckpointError(R"({"format": "cwp-encoder-checkpoint", "history": []})"),
            "dir/checkpoint.json: epoch is missing");
  EXPECT_EQ(CheckpointError(Checkpoint(R"("1")", "[]")),
            "dir/checkpoint.json: epoch must be an integer, got \"1\"");
  EXPECT_EQ(CheckpointError(Checkpoint("-1", "[]")),
            "dir/checkpoint.json: epoch must be in [0, 100], got -1");
  EXPECT_EQ(CheckpointError(Checkpoint("101", "[]")),
            "dir/checkpoint.json: epoch must be in [0, 100], got 101");
  EXPECT_EQ(CheckpointError(Checkpoint("1", "{}")),
            "dir/checkpoint.json: history must be an array of 1 epochs (one per epoch done), got "
            "object");
  EXPECT_EQ(CheckpointError(Checkpoint("2", History({1}))),
            "dir/checkpoint.json: history must be an array of 2 epochs (one per epoch done), got 1 "
            "entries");
  EXPECT_EQ(CheckpointError(Checkpoint("1", "[3]")),
            "dir/checkpoint.json: history[0] must be a JSON object, got 3");
  EXPECT_EQ(CheckpointError(Checkpoint("2", History({1, 3}))),
            "dir/checkpoint.json: history[1].epoch must be 2, got 3");
  // A loss written as null (NaN) or absent reads as NaN; an unknown key is refused.
  EXPECT_EQ(CheckpointError(Checkpoint("1", R"([{"epoch": 1}])")), "(accepted)");
  EXPECT_THAT(CheckpointError(Checkpoint("1", R"([{"epoch": 1, "loss": 2}])")), HasSubstr("loss"));
}

}  // namespace
}  // namespace cwp
