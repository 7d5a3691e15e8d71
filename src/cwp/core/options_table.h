#pragma once
// One declaration per Options struct: each field once, with its JSON key, type,
// allowed range or choices, and documentation. From it the table gives
//  - Read: the strict reading of a JSON object (core/json_strict.h: types,
//    ranges, unknown keys refused, every error one line naming FILE: WHERE.KEY),
//    absent keys keeping the struct's current values;
//  - Check: the range and choice checks of an already filled struct (the
//    per-field part of its Validate());
//  - Write: the JSON of every field (what outputs record as their configuration);
//  - Markdown: the documentation table (key, type, allowed, default, meaning),
//    nested tables flattened to dotted keys (docs/config-reference.md).
// Why a table and not nlohmann's NLOHMANN_DEFINE_TYPE macros: the macros give
// reading and writing but no ranges, no strict typing (3.7 read into an int is
// truncated), no unknown-key check and no documentation, which are the parts
// users meet (docs/architecture.md, "Configuration").
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "cwp/core/error.h"
#include "cwp/core/json_strict.h"

namespace cwp {

namespace options_internal {

inline std::string FormatNumber(double v) {
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.6g", v);
  return buf;
}

/// `text` with every '|' escaped, so that it stays inside one Markdown table cell.
inline std::string EscapePipes(const std::string& text) {
  std::string out;
  for (const char c : text) {
    if (c == '|') out += '\\';
    out += c;
  }
  return out;
}

/// One row of a documentation table.
struct DocRow {
  std::string key, type, allowed, fallback, doc;
};

}  // namespace options_internal

template <class S>
class OptionsTable {
 public:
  /// The type of the field `member` (a data member pointer or an accessor) names.
  template <class M>
  using Field_t = std::remove_cv_t<std::remove_reference_t<std::invoke_result_t<M, S&>>>;

  /// `what` names the struct in Check's messages, e.g. "collect".
  explicit OptionsTable(std::string what) : what_(std::move(what)) {}

  /// A number, integer, unsigned, bool or string field. `range` bounds numbers
  /// and integers (integers: also the type's own limits). `member` is a pointer
  /// to a data member or a callable `(auto& s) -> auto&` giving the field (a
  /// JSON key whose field lives in a member struct).
  template <class M, class T = Field_t<M>>
  OptionsTable& Field(const char* key, M member, const char* doc, JsonRange range = {}) {
    static_assert(std::is_arithmetic_v<T> || std::is_same_v<T, std::string>,
                  "OptionsTable::Field: a number, integer, bool or string");
    Entry e = NewEntry(key, doc);
    e.type = TypeName<T>();
    if constexpr (std::is_integral_v<T> && !std::is_same_v<T, bool>) {
      e.allowed =
          IntegerAllowed(range.lo, range.hi, static_cast<double>(std::numeric_limits<T>::max()));
    } else if constexpr (std::is_floating_point_v<T>) {
      if (std::isfinite(range.lo) || std::isfinite(range.hi)) e.allowed = range.ToString();
    }
    e.read = [member, range, key](const JsonObject& o, S* s) {
      if constexpr (std::is_same_v<T, bool>) {
        std::invoke(member, *s) = o.Bool(key, std::invoke(member, *s));
      } else if constexpr (std::is_same_v<T, std::string>) {
        std::invoke(member, *s) = o.Str(key, std::invoke(member, *s));
      } else if constexpr (std::is_floating_point_v<T>) {
        std::invoke(member, *s) = static_cast<T>(o.Num(key, std::invoke(member, *s), range));
      } else if constexpr (std::is_unsigned_v<T> && sizeof(T) == 8) {
        const std::uint64_t v = o.Unsigned(key, std::invoke(member, *s));
        CWP_THROW_IF(!range.Contains(static_cast<double>(v)), o.Name(key), " must be in ",
                     range.ToString(), ", got ", v);
        std::invoke(member, *s) = static_cast<T>(v);
      } else {
        const double lo =
            std::max<double>(range.lo, static_cast<double>(std::numeric_limits<T>::min()));
        const double hi =
            std::min<double>(range.hi, static_cast<double>(std::numeric_limits<T>::max()));
        const std::int64_t v = o.Int64(key, static_cast<std::int64_t>(std::invoke(member, *s)),
                                       static_cast<std::int64_t>(std::ceil(lo)),
                                       static_cast<std::int64_t>(std::floor(hi)));
        CWP_THROW_IF(!range.Contains(static_cast<double>(v)), o.Name(key), " must be in ",
                     range.ToString(), ", got ", v);
        std::invoke(member, *s) = static_cast<T>(v);
      }
    };
    e.check = [member, range, key, what = what_](const S& s) {
      if constexpr (std::is_arithmetic_v<T> && !std::is_same_v<T, bool>) {
        const double v = static_cast<double>(std::invoke(member, s));
        CWP_THROW_IF(!range.Contains(v), what, " ", key, " must be in ", range.ToString(), ", got ",
                     options_internal::FormatNumber(v));
      }
    };
    e.write = [member](const S& s) { return nlohmann::json(std::invoke(member, s)); };
    entries_.push_back(std::move(e));
    return *this;
  }

  /// A string field that must be one of `choices`.
  template <class M>
  OptionsTable& Choice(const char* key, M member, std::vector<std::string> choices,
                       const char* doc) {
    Entry e = NewEntry(key, doc);
    e.type = "string";
    e.allowed = Join(choices);
    e.read = [member, choices, key](const JsonObject& o, S* s) {
      std::invoke(member, *s) = o.Choice(key, std::invoke(member, *s), choices);
    };
    e.check = [member, choices, key, what = what_](const S& s) {
      for (const auto& c : choices)
        if (std::invoke(member, s) == c) return;
      CWP_THROW_IF(true, what, " ", key, " must be one of ", Join(choices), ", got '",
                   std::invoke(member, s), "'");
    };
    e.write = [member](const S& s) { return nlohmann::json(std::invoke(member, s)); };
    entries_.push_back(std::move(e));
    return *this;
  }

  /// A number or integer field that also takes the string `word` (e.g. "auto"),
  /// which stands for a value below `range`: reading the word stores
  /// `sentinel` (below range.lo), and any value below range.lo is written as
  /// the word. Values inside `range` read and check as Field's.
  template <class M, class T = Field_t<M>>
  OptionsTable& FieldOrWord(const char* key, M member, const char* word, T sentinel,
                            const char* doc, JsonRange range) {
    static_assert(std::is_arithmetic_v<T> && !std::is_same_v<T, bool>,
                  "OptionsTable::FieldOrWord: a number or an integer");
    CWP_THROW_IF(!(static_cast<double>(sentinel) < range.lo), "OptionsTable ", what_, ".", key,
                 ": the sentinel of '", word, "' must lie below the range");
    Field(key, member, doc, range);
    Entry& e = entries_.back();
    e.type += std::string(" or '") + word + "'";
    if (e.allowed.empty()) e.allowed = range.ToString();
    e.allowed += std::string(" or '") + word + "'";
    e.read = [member, word = std::string(word), sentinel, range, key, read = e.read](
                 const JsonObject& o, S* s) {
      const nlohmann::json& v = o.Raw(key);
      if (v.is_null()) return;  // absent: the current value, perhaps the word's
      if (!v.is_string()) return read(o, s);
      CWP_THROW_IF(v.get<std::string>() != word, o.Name(key), " must be a number in ",
                   range.ToString(), " or \"", word, "\", got ", v.dump());
      std::invoke(member, *s) = sentinel;
    };
    e.check = [member, range, check = e.check](const S& s) {
      if (static_cast<double>(std::invoke(member, s)) < range.lo) return;
      check(s);
    };
    e.write = [member, word = std::string(word), range](const S& s) {
      const T v = std::invoke(member, s);
      return static_cast<double>(v) < range.lo ? nlohmann::json(word) : nlohmann::json(v);
    };
    return *this;
  }

  /// An enum field, written and read as one of the names in `names`.
  template <class M, class E = Field_t<M>>
  OptionsTable& Enum(const char* key, M member, std::vector<std::pair<std::string, E>> names,
                     const char* doc) {
    static_assert(std::is_enum_v<E>, "OptionsTable::Enum: an enum field");
    std::vector<std::string> choices;
    for (const auto& [name, value] : names) choices.push_back(name);
    auto name_of = [names](E v) {
      for (const auto& [name, value] : names)
        if (value == v) return name;
      return std::string();
    };
    Entry e = NewEntry(key, doc);
    e.type = "string";
    e.allowed = Join(choices);
    e.read = [member, names, choices, name_of, key](const JsonObject& o, S* s) {
      const std::string name = o.Choice(key, name_of(std::invoke(member, *s)), choices);
      for (const auto& [n, value] : names)
        if (n == name) std::invoke(member, *s) = value;
    };
    e.check = [member, name_of, choices, key, what = what_](const S& s) {
      CWP_THROW_IF(name_of(std::invoke(member, s)).empty(), what, " ", key, " must be one of ",
                   Join(choices), ", got the value ",
                   static_cast<long long>(std::invoke(member, s)));
    };
    e.write = [member, name_of](const S& s) {
      return nlohmann::json(name_of(std::invoke(member, s)));
    };
    entries_.push_back(std::move(e));
    return *this;
  }

  /// A list of strings; when `choices` is not empty, each must be one of them.
  template <class M>
  OptionsTable& Strings(const char* key, M member, const char* doc,
                        std::vector<std::string> choices = {}) {
    Entry e = NewEntry(key, doc);
    e.type = "array of strings";
    e.allowed = choices.empty() ? "" : "each one of " + Join(choices);
    auto check_one = [choices](const std::string& name, const std::string& where) {
      if (choices.empty()) return;
      for (const auto& c : choices)
        if (name == c) return;
      throw Error(where + ": '" + name + "' is not one of " + Join(choices));
    };
    e.read = [member, check_one, key](const JsonObject& o, S* s) {
      const nlohmann::json& v = o.Raw(key);
      if (v.is_null()) return;
      CWP_THROW_IF(!v.is_array(), o.Name(key), " must be an array of strings, got ", v.dump());
      std::vector<std::string> out;
      for (std::size_t i = 0; i < v.size(); ++i) {
        const std::string where = o.Name(key) + "[" + std::to_string(i) + "]";
        out.push_back(JsonString(v[i], where));
        check_one(out.back(), where);
      }
      std::invoke(member, *s) = std::move(out);
    };
    e.check = [member, check_one, key, what = what_](const S& s) {
      for (const auto& name : std::invoke(member, s)) check_one(name, what + " " + key);
    };
    e.write = [member](const S& s) { return nlohmann::json(std::invoke(member, s)); };
    entries_.push_back(std::move(e));
    return *this;
  }

  /// A JSON object kept as it is, for a reader elsewhere (`doc` says which).
  template <class M>
  OptionsTable& Object(const char* key, M member, const char* doc) {
    Entry e = NewEntry(key, doc);
    e.type = "object";
    e.read = [member, key](const JsonObject& o, S* s) {
      const nlohmann::json& v = o.Raw(key);
      if (v.is_null()) return;
      CWP_THROW_IF(!v.is_object(), o.Name(key), " must be an object, got ", v.dump());
      std::invoke(member, *s) = v;
    };
    e.check = [](const S&) {};
    e.write = [member](const S& s) { return std::invoke(member, s); };
    entries_.push_back(std::move(e));
    return *this;
  }

  /// A preset: the string field names a whole struct to start from, applied
  /// before the other fields are read (they then override it). `make(name, s)`
  /// replaces *s by the preset `name`, or throws for an unknown one;
  /// `custom_allowed`: an unknown name is kept as a custom one on the defaults.
  template <class M>
  OptionsTable& Preset(const char* key, M member, std::function<bool(const std::string&, S*)> make,
                       std::vector<std::string> names, bool custom_allowed, const char* doc) {
    Entry e = NewEntry(key, doc);
    e.type = "string";
    e.allowed = Join(names) + (custom_allowed ? ", or a custom name" : "");
    e.preset = true;
    e.read = [member, make, names, custom_allowed, key](const JsonObject& o, S* s) {
      if (!o.Has(key)) return;
      const std::string name = custom_allowed ? o.Str(key, std::invoke(member, *s))
                                              : o.Choice(key, std::invoke(member, *s), names);
      if (!make(name, s)) std::invoke(member, *s) = name;
    };
    e.check = [](const S&) {};
    e.write = [member](const S& s) { return nlohmann::json(std::invoke(member, s)); };
    entries_.push_back(std::move(e));
    return *this;
  }

  /// A vector of three numbers (ranges per component).
  template <class M>
  OptionsTable& Vector3(const char* key, M member, const char* doc, JsonRange range = {}) {
    Entry e = NewEntry(key, doc);
    e.type = "3 numbers";
    if (std::isfinite(range.lo) || std::isfinite(range.hi)) e.allowed = range.ToString();
    e.read = [member, range, key](const JsonObject& o, S* s) {
      std::invoke(member, *s) = o.Vec3(key, std::invoke(member, *s), range);
    };
    e.check = [member, range, key, what = what_](const S& s) {
      for (int i = 0; i < 3; ++i)
        CWP_THROW_IF(!range.Contains(std::invoke(member, s)(i)), what, " ", key, "[", i,
                     "] must be in ", range.ToString(), ", got ",
                     options_internal::FormatNumber(std::invoke(member, s)(i)));
    };
    e.write = [member](const S& s) {
      const auto& v = std::invoke(member, s);
      return nlohmann::json::array({v(0), v(1), v(2)});
    };
    entries_.push_back(std::move(e));
    return *this;
  }

  /// A vector of three integers in [lo, hi].
  template <class M>
  OptionsTable& Vector3i(const char* key, M member, const char* doc, int lo, int hi) {
    Entry e = NewEntry(key, doc);
    e.type = "3 integers";
    e.allowed = IntegerAllowed(lo, hi, std::numeric_limits<int>::max());
    e.read = [member, lo, hi, key](const JsonObject& o, S* s) {
      std::invoke(member, *s) = o.Vec3i(key, std::invoke(member, *s), lo, hi);
    };
    e.check = [member, lo, hi, key, what = what_](const S& s) {
      for (int i = 0; i < 3; ++i)
        CWP_THROW_IF(std::invoke(member, s)(i) < lo || std::invoke(member, s)(i) > hi, what, " ",
                     key, "[", i, "] must be in [", lo, ", ", hi, "], got ",
                     std::invoke(member, s)(i));
    };
    e.write = [member](const S& s) {
      const auto& v = std::invoke(member, s);
      return nlohmann::json::array({v(0), v(1), v(2)});
    };
    entries_.push_back(std::move(e));
    return *this;
  }

  /// A nested struct with its own table (read from, and written as, a JSON object).
  template <class M, class T = Field_t<M>>
  OptionsTable& Sub(const char* key, M member, const OptionsTable<T>& table, const char* doc) {
    Entry e = NewEntry(key, doc);
    e.type = "object";
    e.sub_rows = [&table](const std::string& prefix, const nlohmann::json& defaults) {
      return table.RowsWithPrefix(prefix, defaults);
    };
    e.read = [member, &table, key](const JsonObject& o, S* s) {
      table.Read(o.Sub(key), &std::invoke(member, *s));
    };
    e.check = [member, &table](const S& s) { table.Check(std::invoke(member, s)); };
    e.write = [member, &table](const S& s) { return table.Write(std::invoke(member, s)); };
    entries_.push_back(std::move(e));
    return *this;
  }

  /// The fields of the member struct `member` (declared by `table`) as fields of
  /// this object, not a nested one: JSON keys at this level.
  template <class M, class T = Field_t<M>>
  OptionsTable& Inline(M member, const OptionsTable<T>& table) {
    for (const auto& inner : table.entries_) {
      Entry e = NewEntry(inner.key.c_str(), inner.doc.c_str());
      e.type = inner.type;
      e.allowed = inner.allowed;
      e.preset = inner.preset;
      e.read = [member, read = inner.read](const JsonObject& o, S* s) {
        read(o, &std::invoke(member, *s));
      };
      e.check = [member, check = inner.check](const S& s) { check(std::invoke(member, s)); };
      e.write = [member, write = inner.write](const S& s) { return write(std::invoke(member, s)); };
      e.sub_rows = inner.sub_rows;
      entries_.push_back(std::move(e));
    }
    return *this;
  }

  /// Reads `o` into *s: the preset first, then every field present; refuses keys
  /// the table does not declare.
  void Read(const JsonObject& o, S* s) const {
    for (const auto& e : entries_)
      if (e.preset) e.read(o, s);
    for (const auto& e : entries_)
      if (!e.preset) e.read(o, s);
    o.Finish();
  }
  /// Reads `j` (FILE names it in errors; WHERE is the key path of `j` in the file).
  S Read(const nlohmann::json& j, const std::string& file, const std::string& where,
         S start = S()) const {
    Read(JsonObject(j, file, where), &start);
    return start;
  }
  /// The range and choice checks of every field (nested tables included).
  void Check(const S& s) const {
    for (const auto& e : entries_) e.check(s);
  }
  nlohmann::json Write(const S& s) const {
    nlohmann::json j = nlohmann::json::object();
    for (const auto& e : entries_) j[e.key] = e.write(s);
    return j;
  }
  /// The documentation table of every field, defaults from `defaults`.
  std::string Markdown(const S& defaults = S()) const {
    std::ostringstream out;
    out << "| key | type | allowed | default | meaning |\n|---|---|---|---|---|\n";
    for (const auto& r : RowsWithPrefix("", Write(defaults)))
      out << "| `" << r.key << "` | " << r.type << " | " << r.allowed << " | " << r.fallback
          << " | " << options_internal::EscapePipes(r.doc) << " |\n";
    return out.str();
  }
  std::vector<options_internal::DocRow> RowsWithPrefix(const std::string& prefix,
                                                       const nlohmann::json& defaults) const {
    std::vector<options_internal::DocRow> rows;
    for (const auto& e : entries_) {
      const std::string key = prefix.empty() ? e.key : prefix + "." + e.key;
      const nlohmann::json& d = defaults.at(e.key);
      if (e.sub_rows) {
        for (auto& r : e.sub_rows(key, d)) rows.push_back(std::move(r));
        continue;
      }
      std::string fallback =
          d.is_number_float() ? options_internal::FormatNumber(d.get<double>()) : d.dump();
      if (d.is_array()) {
        fallback = "[";
        for (size_t i = 0; i < d.size(); ++i)
          fallback += (i ? ", " : "") + (d[i].is_number_float()
                                             ? options_internal::FormatNumber(d[i].get<double>())
                                             : d[i].dump());
        fallback += "]";
      }
      rows.push_back({key, e.type, e.allowed, fallback, e.doc});
    }
    return rows;
  }

 private:
  template <class>
  friend class OptionsTable;
  struct Entry {
    std::string key, doc, type, allowed;
    bool preset = false;
    std::function<void(const JsonObject&, S*)> read;
    std::function<void(const S&)> check;
    std::function<nlohmann::json(const S&)> write;
    std::function<std::vector<options_internal::DocRow>(const std::string&, const nlohmann::json&)>
        sub_rows;
  };

  // "[lo, hi]" in whole numbers; an end at the type's own limit prints as inf.
  static std::string IntegerAllowed(double lo, double hi, double type_max) {
    const bool no_lo = !std::isfinite(lo) || lo <= -type_max,
               no_hi = !std::isfinite(hi) || hi >= type_max;
    if (no_lo && no_hi) return "";
    char buf[80];
    std::snprintf(buf, sizeof(buf), "%s%s, %s%s", no_lo ? "(" : "[",
                  no_lo ? "-inf" : std::to_string(static_cast<long long>(lo)).c_str(),
                  no_hi ? "inf" : std::to_string(static_cast<long long>(hi)).c_str(),
                  no_hi ? ")" : "]");
    return buf;
  }
  static Entry NewEntry(const char* key, const char* doc) {
    Entry e;
    e.key = key;
    e.doc = doc;
    return e;
  }
  template <class T>
  static std::string TypeName() {
    if constexpr (std::is_same_v<T, bool>) return "bool";
    if constexpr (std::is_same_v<T, std::string>) return "string";
    if constexpr (std::is_floating_point_v<T>) return "number";
    if constexpr (std::is_integral_v<T> && std::is_unsigned_v<T>) return "unsigned integer";
    return "integer";
  }
  static std::string Join(const std::vector<std::string>& names) {
    std::string out;
    for (size_t i = 0; i < names.size(); ++i) out += (i ? ", " : "") + ("'" + names[i] + "'");
    return out;
  }

  std::string what_;
  std::vector<Entry> entries_;
};

}  // namespace cwp
