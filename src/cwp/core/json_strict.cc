#include "cwp/core/json_strict.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <system_error>

#include "cwp/core/file_util.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

// The parser callback's view of where it is: one frame per open object or array.
struct Frame {
  bool array = false;
  std::set<std::string> keys;
  std::string key;        // the key being read (objects)
  std::size_t index = 0;  // the element being read (arrays)
};

// "a.b[2].c": the open frames, then `last` (a key of the innermost object).
std::string PathOf(const std::vector<Frame>& stack, const std::string& last) {
  std::string path;
  for (std::size_t i = 0; i + 1 < stack.size(); ++i) {
    if (stack[i].array)
      path += "[" + std::to_string(stack[i].index) + "]";
    else
      path += (path.empty() ? "" : ".") + stack[i].key;
  }
  return path + (path.empty() ? "" : ".") + last;
}

std::string Got(const json& v) {
  std::string s = v.dump();
  if (s.size() > 40) s = s.substr(0, 37) + "...";
  return s;
}

}  // namespace

json ParseJsonStrict(std::string_view text, const std::string& source) {
  std::vector<Frame> stack;
  // Marks the element of an enclosing array as complete.
  auto next_element = [&stack] {
    if (!stack.empty() && stack.back().array) ++stack.back().index;
  };
  const json::parser_callback_t check = [&](int /*depth*/, json::parse_event_t event,
                                            json& parsed) {
    switch (event) {
      case json::parse_event_t::object_start:
      case json::parse_event_t::array_start:
        CWP_THROW_IF(static_cast<int>(stack.size()) >= kMaxJsonDepth, source,
                     ": nested deeper than ", kMaxJsonDepth, " levels at '", PathOf(stack, ""),
                     "'");
        stack.push_back({event == json::parse_event_t::array_start, {}, {}, 0});
        break;
      case json::parse_event_t::key: {
        std::string key = parsed.get<std::string>();
        CWP_THROW_IF(!stack.back().keys.insert(key).second, source, ": duplicate key '",
                     PathOf(stack, key), "'");
        stack.back().key = std::move(key);
        break;
      }
      case json::parse_event_t::object_end:
      case json::parse_event_t::array_end:
        stack.pop_back();
        next_element();
        break;
      case json::parse_event_t::value:
        next_element();
        break;
    }
    return true;
  };
  try {
    return json::parse(text.begin(), text.end(), check);
  } catch (const json::exception& e) {
    // nlohmann's message is "[json.exception.parse_error.101] parse error at line 1, ...".
    const std::string what = e.what();
    const std::size_t cut = what.find("] ");
    throw Error(source +
                ": invalid JSON: " + (cut == std::string::npos ? what : what.substr(cut + 2)));
  }
}

std::string ReadJsonText(const fs::path& path, std::uintmax_t max_bytes) {
  std::error_code ec;
  const std::uintmax_t size = fs::file_size(path, ec);
  CWP_THROW_IF(ec, path.string(), ": cannot read (", ec.message(), ")");
  CWP_THROW_IF(size > max_bytes, path.string(), ": ", size, " bytes is larger than the ", max_bytes,
               "-byte limit of a JSON file");
  return ReadFile(path);
}

json ReadJsonFile(const fs::path& path, std::uintmax_t max_bytes) {
  return ParseJsonStrict(ReadJsonText(path, max_bytes), path.string());
}

bool JsonRange::Contains(double v) const {
  return (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
}

std::string JsonRange::ToString() const {
  std::ostringstream out;
  out << (lo_open || std::isinf(lo) ? '(' : '[') << lo << ", " << hi
      << (hi_open || std::isinf(hi) ? ')' : ']');
  return out.str();
}

double JsonNumber(const json& value, const std::string& name, const JsonRange& range) {
  CWP_THROW_IF(!value.is_number(), name, " must be a number, got ", Got(value));
  const double v = value.get<double>();
  CWP_THROW_IF(!std::isfinite(v), name, " must be finite, got ", Got(value));
  CWP_THROW_IF(!range.Contains(v), name, " must be in ", range.ToString(), ", got ", Got(value));
  return v;
}

std::int64_t JsonInteger(const json& value, const std::string& name, std::int64_t lo,
                         std::int64_t hi) {
  CWP_THROW_IF(!value.is_number_integer(), name, " must be an integer, got ", Got(value));
  // nlohmann stores every non-negative integer as unsigned; one above 2^63 - 1
  // fits no signed field.
  bool fits = false;
  if (value.is_number_unsigned()) {
    const std::uint64_t u = value.get<std::uint64_t>();
    fits = hi >= 0 && u <= static_cast<std::uint64_t>(hi) &&
           (lo <= 0 || u >= static_cast<std::uint64_t>(lo));
  } else {
    const std::int64_t s = value.get<std::int64_t>();
    fits = s >= lo && s <= hi;
  }
  CWP_THROW_IF(!fits, name, " must be in [", lo, ", ", hi, "], got ", Got(value));
  return value.get<std::int64_t>();
}

std::uint64_t JsonUnsigned(const json& value, const std::string& name) {
  CWP_THROW_IF(!value.is_number_integer(), name, " must be an integer, got ", Got(value));
  CWP_THROW_IF(!value.is_number_unsigned() && value.get<std::int64_t>() < 0, name,
               " must be >= 0, got ", Got(value));
  return value.get<std::uint64_t>();
}

bool JsonBool(const json& value, const std::string& name) {
  CWP_THROW_IF(!value.is_boolean(), name, " must be true or false, got ", Got(value));
  return value.get<bool>();
}

std::string JsonString(const json& value, const std::string& name) {
  CWP_THROW_IF(!value.is_string(), name, " must be a string, got ", Got(value));
  return value.get<std::string>();
}

// ------------------------------------------------------------------ JsonObject

JsonObject::JsonObject(const json& j, std::string file, std::string where)
    : j_(&j), file_(std::move(file)), where_(std::move(where)) {
  static const json kEmpty = json::object();
  if (j.is_null()) j_ = &kEmpty;
  CWP_THROW_IF(!j_->is_object(), file_.empty() ? "" : file_ + ": ",
               where_.empty() ? "the top level" : where_, " must be a JSON object, got ", Got(j));
}

std::string JsonObject::Name(const std::string& key) const {
  return (file_.empty() ? "" : file_ + ": ") + where_ + (where_.empty() ? "" : ".") + key;
}

void JsonObject::Fail(const std::string& key, const std::string& what) const {
  throw Error(Name(key) + " " + what);
}

const json& JsonObject::Raw(const char* key) const {
  static const json kNull;
  seen_.insert(key);
  return j_->contains(key) ? j_->at(key) : kNull;
}

int JsonObject::Int(const char* key, int fallback, int lo, int hi) const {
  return static_cast<int>(Int64(key, fallback, lo, hi));
}

std::int64_t JsonObject::Int64(const char* key, std::int64_t fallback, std::int64_t lo,
                               std::int64_t hi) const {
  const json& v = Raw(key);
  return v.is_null() ? fallback : JsonInteger(v, Name(key), lo, hi);
}

std::uint64_t JsonObject::Unsigned(const char* key, std::uint64_t fallback) const {
  const json& v = Raw(key);
  return v.is_null() ? fallback : JsonUnsigned(v, Name(key));
}

double JsonObject::Num(const char* key, double fallback, const JsonRange& range) const {
  const json& v = Raw(key);
  return v.is_null() ? fallback : JsonNumber(v, Name(key), range);
}

bool JsonObject::Bool(const char* key, bool fallback) const {
  const json& v = Raw(key);
  return v.is_null() ? fallback : JsonBool(v, Name(key));
}

std::string JsonObject::Str(const char* key, const std::string& fallback) const {
  const json& v = Raw(key);
  return v.is_null() ? fallback : JsonString(v, Name(key));
}

std::string JsonObject::Choice(const char* key, const std::string& fallback,
                               const std::vector<std::string>& choices) const {
  const std::string s = Str(key, fallback);
  if (std::find(choices.begin(), choices.end(), s) != choices.end()) return s;
  std::string list;
  for (const auto& c : choices) list += (list.empty() ? "" : ", ") + c;
  Fail(key, "must be one of " + list + ", got '" + s + "'");
}

Eigen::Vector3d JsonObject::Vec3(const char* key, const Eigen::Vector3d& fallback,
                                 const JsonRange& range) const {
  const json& v = Raw(key);
  if (v.is_null()) return fallback;
  if (!v.is_array() || v.size() != 3) Fail(key, "must be an array of three numbers, got " + Got(v));
  Eigen::Vector3d out;
  for (int i = 0; i < 3; ++i)
    out(i) = JsonNumber(v[i], Name(key) + "[" + std::to_string(i) + "]", range);
  return out;
}

Eigen::Vector3i JsonObject::Vec3i(const char* key, const Eigen::Vector3i& fallback, int lo,
                                  int hi) const {
  const json& v = Raw(key);
  if (v.is_null()) return fallback;
  if (!v.is_array() || v.size() != 3)
    Fail(key, "must be an array of three integers, got " + Got(v));
  Eigen::Vector3i out;
  for (int i = 0; i < 3; ++i)
    out(i) = static_cast<int>(JsonInteger(v[i], Name(key) + "[" + std::to_string(i) + "]", lo, hi));
  return out;
}

JsonObject JsonObject::Sub(const char* key) const {
  return JsonObject(Raw(key), file_, where_.empty() ? key : where_ + "." + key);
}

void JsonObject::Keys(const std::vector<std::string>& allowed) const {
  for (const auto& [key, value] : j_->items()) {
    (void)value;
    CWP_THROW_IF(std::find(allowed.begin(), allowed.end(), key) == allowed.end(),
                 file_.empty() ? "" : file_ + ": ", "unknown key '",
                 where_.empty() ? key : where_ + "." + key, "'");
  }
}

void JsonObject::Finish() const {
  for (const auto& [key, value] : j_->items()) {
    (void)value;
    CWP_THROW_IF(!seen_.count(key), file_.empty() ? "" : file_ + ": ", "unknown key '",
                 where_.empty() ? key : where_ + "." + key, "'");
  }
}

}  // namespace cwp
