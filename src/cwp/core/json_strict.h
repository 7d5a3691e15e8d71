#pragma once
// Strict JSON: the one way cwp reads a JSON file (configs, encoder.json,
// checkpoint.json, network metadata, reports). Rules (docs/inputs.md):
//  - a file larger than kMaxJsonFileBytes is refused before it is read;
//  - a key repeated within one object is an error (RFC 8259 leaves it open;
//    nlohmann would keep the last one silently), as is nesting deeper than
//    kMaxJsonDepth;
//  - an integer field takes only a JSON integer that fits the field's range:
//    64.7, 3.0, true and "3" are refused, and 4294967297 is not wrapped to 1;
//  - a number field takes a finite JSON number (integers too) within its range;
//  - a bool takes only true/false, a string only a string.
// Every error is a cwp::Error on one line naming the file and the key path, e.g.
//   config.json: tello.safety.max_speed_m_s must be in (0, 5], got 1e+308
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "cwp/core/error.h"
#include "cwp/core/input_limits.h"

namespace cwp {

/// Parses `text`. cwp::Error "SOURCE: invalid JSON: ..." on a syntax error,
/// "SOURCE: duplicate key 'a.b'" when a key repeats in one object,
/// "SOURCE: nested deeper than 64 levels at 'a.b'" past kMaxJsonDepth.
nlohmann::json ParseJsonStrict(std::string_view text, const std::string& source);
/// The text of `path`; a file larger than `max_bytes` is refused (cwp::Error
/// naming its size) before it is read.
std::string ReadJsonText(const std::filesystem::path& path,
                         std::uintmax_t max_bytes = kMaxJsonFileBytes);
/// Reads `path` and parses it with ParseJsonStrict. A file larger than
/// `max_bytes` is refused (cwp::Error naming its size) before it is read.
nlohmann::json ReadJsonFile(const std::filesystem::path& path,
                            std::uintmax_t max_bytes = kMaxJsonFileBytes);

/// An interval of allowed values; printed as "(0, 5]", "[1, inf)".
struct JsonRange {
  double lo = -std::numeric_limits<double>::infinity();
  double hi = std::numeric_limits<double>::infinity();
  bool lo_open = false;
  bool hi_open = false;

  static JsonRange Closed(double lo, double hi) { return {lo, hi, false, false}; }
  /// (lo, hi]
  static JsonRange OpenClosed(double lo, double hi) { return {lo, hi, true, false}; }
  /// [lo, hi)
  static JsonRange ClosedOpen(double lo, double hi) { return {lo, hi, false, true}; }
  static JsonRange Open(double lo, double hi) { return {lo, hi, true, true}; }
  bool Contains(double v) const;
  std::string ToString() const;
};

/// `value` (named `name`, e.g. "config.json: a.b") as a finite number in `range`.
double JsonNumber(const nlohmann::json& value, const std::string& name,
                  const JsonRange& range = {});
/// `value` as a JSON integer in [lo, hi]; a float, bool or string is refused.
std::int64_t JsonInteger(const nlohmann::json& value, const std::string& name,
                         std::int64_t lo = std::numeric_limits<std::int64_t>::min(),
                         std::int64_t hi = std::numeric_limits<std::int64_t>::max());
/// `value` as a JSON integer in [0, 2^64 - 1] (seeds, checksums).
std::uint64_t JsonUnsigned(const nlohmann::json& value, const std::string& name);
bool JsonBool(const nlohmann::json& value, const std::string& name);
std::string JsonString(const nlohmann::json& value, const std::string& name);

/// `value` as a T (an integer type, a floating type, bool or std::string) with the
/// rules above; integers must fit T.
template <typename T>
T JsonAs(const nlohmann::json& value, const std::string& name) {
  if constexpr (std::is_same_v<T, bool>) {
    return JsonBool(value, name);
  } else if constexpr (std::is_same_v<T, std::string>) {
    return JsonString(value, name);
  } else if constexpr (std::is_integral_v<T> && std::is_unsigned_v<T> && sizeof(T) == 8) {
    return static_cast<T>(JsonUnsigned(value, name));
  } else if constexpr (std::is_integral_v<T>) {
    return static_cast<T>(
        JsonInteger(value, name, std::numeric_limits<T>::min(), std::numeric_limits<T>::max()));
  } else {
    static_assert(std::is_floating_point_v<T>, "JsonAs: unsupported type");
    return static_cast<T>(JsonNumber(value, name));
  }
}

/// One JSON object of a file, read key by key. Every getter takes the value
/// when the key is present (else `fallback`) and checks its type and range;
/// Finish() then refuses the keys no getter asked for. Names in errors are
/// "FILE: WHERE.KEY" (FILE omitted when empty).
class JsonObject {
 public:
  /// `j` must be an object (cwp::Error "FILE: WHERE must be a JSON object");
  /// null stands for an absent section and reads as {}.
  JsonObject(const nlohmann::json& j, std::string file, std::string where);

  bool Has(const char* key) const { return j_->contains(key); }
  /// "FILE: WHERE.KEY", the prefix of this object's error messages.
  std::string Name(const std::string& key) const;
  /// Marks `key` as read and returns its value (null when absent).
  const nlohmann::json& Raw(const char* key) const;

  int Int(const char* key, int fallback, int lo = std::numeric_limits<int>::min(),
          int hi = std::numeric_limits<int>::max()) const;
  std::int64_t Int64(const char* key, std::int64_t fallback, std::int64_t lo,
                     std::int64_t hi) const;
  std::uint64_t Unsigned(const char* key, std::uint64_t fallback) const;
  double Num(const char* key, double fallback, const JsonRange& range = {}) const;
  bool Bool(const char* key, bool fallback) const;
  std::string Str(const char* key, const std::string& fallback) const;
  /// A string that must be one of `choices`.
  std::string Choice(const char* key, const std::string& fallback,
                     const std::vector<std::string>& choices) const;
  /// An array of exactly three numbers, each in `range`.
  Eigen::Vector3d Vec3(const char* key, const Eigen::Vector3d& fallback,
                       const JsonRange& range = {}) const;
  /// An array of exactly three integers, each in [lo, hi].
  Eigen::Vector3i Vec3i(const char* key, const Eigen::Vector3i& fallback, int lo, int hi) const;
  /// The sub-object `key` ({} when absent).
  JsonObject Sub(const char* key) const;

  /// Refuses keys not in `allowed` (cwp::Error "FILE: unknown key 'WHERE.KEY'").
  void Keys(const std::vector<std::string>& allowed) const;
  /// Refuses keys that no getter (or Raw) has asked for.
  void Finish() const;

  const nlohmann::json& object() const { return *j_; }

 private:
  [[noreturn]] void Fail(const std::string& key, const std::string& what) const;

  const nlohmann::json* j_;
  std::string file_, where_;
  mutable std::set<std::string> seen_;
};

}  // namespace cwp
