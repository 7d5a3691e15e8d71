#pragma once
// The JSON metadata of a trained encoder, without libtorch, so that it can be
// validated (and fuzzed) on its own:
//  - encoder.json, beside encoder.pt (ImageEncoder::Save writes it, Load reads it
//    before the weights): {"format": "cwp-encoder", "options": {...},
//    "sha256": {"encoder.pt": ...}, "content_sha256": ..., ...} (the hashes
//    are checked by ImageEncoder::Load, json_seal.h);
//  - checkpoint.json, beside checkpoint-EPOCH.pt (TrainEncoder writes it after every
//    epoch and reads it to resume): {"format": "cwp-encoder-checkpoint",
//    "epoch": E, "options": training options, "data": data fingerprint,
//    "weights": the checkpoint-E.pt it names, "sha256": of that file,
//    "history": E epoch records}.
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "cwp/vision/encoder.h"

namespace cwp {

/// encoder.json, validated.
struct EncoderMetadata {
  EncoderOptions options;  ///< passed EncoderOptions::Validate()
  std::string checksum;    ///< "checksum" of files written before SHA-256 ("" when absent)
};

/// Parses the text of encoder.json by the strict rules of json_strict.h. Throws
/// cwp::Error naming `file` when it is not JSON, not an object, not format
/// "cwp-encoder", or an option is missing, of the wrong type or out of range.
EncoderMetadata ParseEncoderMetadata(std::string_view text, const std::string& file);

/// checkpoint.json, validated.
struct EncoderCheckpointMetadata {
  nlohmann::json options;  ///< training options the checkpoint was made with (null when absent)
  std::string data;        ///< fingerprint of the training data ("" when absent)
  std::string checksum;    ///< "checksum" of files written before SHA-256 ("" when absent)
  int epoch = 0;           ///< epochs done, >= 0
  std::vector<EncoderEpochStats> history;  ///< one record per epoch done
};

/// Parses the text of checkpoint.json by the strict rules of json_strict.h.
/// Throws cwp::Error naming `file` when it is not JSON, not format
/// "cwp-encoder-checkpoint" ("not an encoder checkpoint"), or its epoch (in
/// [0, max_epoch]: the epochs configured) or history are missing, of the wrong
/// type, or disagree (E records numbered 1..E for epoch E).
/// The training history as the checkpoint and encoder_report.json record it
/// (one object per epoch: losses, learning rate, wall time), read back by
/// ParseEncoderCheckpointMetadata.
nlohmann::json EncoderHistoryJson(const std::vector<EncoderEpochStats>& history);

EncoderCheckpointMetadata ParseEncoderCheckpointMetadata(std::string_view text,
                                                         const std::string& file, int max_epoch);

}  // namespace cwp
