#pragma once
// One table per options struct (issue #17, "options declared once"): each field's key, kind, unit, help
// line and how to read and write it as text. The rig configuration's sections, `ngarig config init`,
// the commands' `--set KEY=VALUE`, run.json's recorded options and the tests that check all of them
// agree are made from such a table (planner/reconstruction_option_table.h, calib/option_table.h).
//
//   util::OptionField<MyOptions> f = util::NumberOption<MyOptions>("gain_db", util::Field(&MyOptions::gain_db),
//                                                                  "dB", "the amplifier's gain");
//
// Ranges are not checked here: the struct's Check() does, after every key is set.
#include <charconv>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <system_error>
#include <type_traits>
#include <vector>

#include "ngarig/util/input_error.h"

namespace ngarig::util {

template <class O>
struct OptionField {
  std::string key;   // the rig.yaml key and the --set name
  std::string kind;  // number | optional_number | integer | bool | name | text | box
  std::string unit;  // mm, px, deg, fraction, ... ("" where none)
  std::string help;  // one line
  std::vector<std::string> choices;  // kind name: the accepted names
  // The value as text (numbers exact: they read back to the same double) and from text; `set` throws
  // InputError saying what is accepted.
  std::function<std::string(const O&)> get;
  std::function<void(O&, const std::string&)> set;
};

// The shortest text that reads back as v; fixed notation for decimal exponents -4..15 (100000, not
// 1e+05), as fmt's "{}" writes it.
inline std::string FormatOptionNumber(double v) {
  char buf[400];
  auto r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::scientific);
  const std::string sci(buf, r.ptr);
  const auto e = sci.find('e');
  const int exponent = e == std::string::npos ? 0 : std::stoi(sci.substr(e + 1));
  if (!std::isfinite(v) || exponent < -4 || exponent >= 16) return sci;
  r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::fixed);
  return std::string(buf, r.ptr);
}

inline double ParseOptionNumber(const std::string& text) {
  double v = 0;
  const char* end = text.data() + text.size();
  const auto r = std::from_chars(text.data(), end, v);
  if (text.empty() || r.ec != std::errc() || r.ptr != end || !std::isfinite(v))
    throw InputError("'" + text + "' is not a number");
  return v;
}

// A whole number that fits T (an unsigned T refuses a sign: '-1' is not read as 4294967295).
template <class T = int>
T ParseOptionWhole(const std::string& text) {
  static_assert(std::is_integral_v<T>);
  T v = 0;
  const char* end = text.data() + text.size();
  const auto r = std::from_chars(text.data(), end, v);
  if (r.ec == std::errc::result_out_of_range)
    throw InputError("'" + text + "' is outside " + std::to_string(std::numeric_limits<T>::min()) + ".." +
                     std::to_string(std::numeric_limits<T>::max()));
  if (text.empty() || r.ec != std::errc() || r.ptr != end)
    throw InputError("'" + text + "' is not a whole number" + (std::is_unsigned_v<T> ? " (0 or more)" : ""));
  return v;
}

inline bool ParseOptionBool(const std::string& text) {
  if (text == "true") return true;
  if (text == "false") return false;
  throw InputError("'" + text + "' is not true or false");
}

// Accessors for the fields below: a member, or a member of a member (o.silhouette.min_blob_px).
template <class O, class T>
auto Field(T O::*m) {
  return [m](auto& o) -> auto& { return o.*m; };
}
template <class O, class S, class T>
auto Field(S O::*outer, T S::*inner) {
  return [outer, inner](auto& o) -> auto& { return (o.*outer).*inner; };
}

template <class O, class Access>
OptionField<O> NumberOption(std::string key, Access at, std::string unit, std::string help) {
  return {std::move(key), "number", std::move(unit), std::move(help), {},
          [at](const O& o) { return FormatOptionNumber(at(o)); },
          [at](O& o, const std::string& t) { at(o) = ParseOptionNumber(t); }};
}
// Any integer field (int, uint32_t, ...): the text must fit the field's type.
template <class O, class Access>
OptionField<O> IntegerOption(std::string key, Access at, std::string unit, std::string help) {
  return {std::move(key), "integer", std::move(unit), std::move(help), {},
          [at](const O& o) { return std::to_string(at(o)); },
          [at](O& o, const std::string& t) {
            using T = std::remove_reference_t<decltype(at(o))>;
            at(o) = ParseOptionWhole<T>(t);
          }};
}
// A std::chrono::milliseconds field, written as whole milliseconds (the key names the unit: *_ms).
template <class O, class Access>
OptionField<O> MillisecondsOption(std::string key, Access at, std::string help) {
  return {std::move(key), "integer", "ms", std::move(help), {},
          [at](const O& o) { return std::to_string(at(o).count()); },
          [at](O& o, const std::string& t) { at(o) = std::chrono::milliseconds(ParseOptionWhole<int64_t>(t)); }};
}
// A std::optional<double> field: "null" (YAML's null) leaves it unset.
template <class O, class Access>
OptionField<O> OptionalNumberOption(std::string key, Access at, std::string unit, std::string help) {
  return {std::move(key), "optional_number", std::move(unit), std::move(help), {},
          [at](const O& o) { return at(o) ? FormatOptionNumber(*at(o)) : std::string("null"); },
          [at](O& o, const std::string& t) {
            if (t == "null" || t.empty())
              at(o).reset();
            else
              at(o) = ParseOptionNumber(t);
          }};
}
// A std::string field, taken as it is.
template <class O, class Access>
OptionField<O> TextOption(std::string key, Access at, std::string help) {
  return {std::move(key), "text", "", std::move(help), {},
          [at](const O& o) { return std::string(at(o)); },
          [at](O& o, const std::string& t) { at(o) = t; }};
}
template <class O, class Access>
OptionField<O> BoolOption(std::string key, Access at, std::string help) {
  return {std::move(key), "bool", "", std::move(help), {},
          [at](const O& o) { return std::string(at(o) ? "true" : "false"); },
          [at](O& o, const std::string& t) { at(o) = ParseOptionBool(t); }};
}
// An enum field through its name functions (name(E) -> text, from(text) -> E throwing InputError
// listing the names).
template <class O, class Access, class NameFn, class FromFn>
OptionField<O> NameOption(std::string key, Access at, std::vector<std::string> choices, NameFn name, FromFn from,
                          std::string help) {
  return {std::move(key), "name", "", std::move(help), std::move(choices),
          [at, name](const O& o) { return std::string(name(at(o))); },
          [at, from](O& o, const std::string& t) { at(o) = from(t); }};
}

template <class O>
const OptionField<O>* FindOption(const std::vector<OptionField<O>>& fields, const std::string& key) {
  for (const auto& f : fields)
    if (f.key == key) return &f;
  return nullptr;
}

template <class O>
std::string OptionKeys(const std::vector<OptionField<O>>& fields) {
  std::string known;
  for (const auto& f : fields) known += (known.empty() ? "" : ", ") + f.key;
  return known;
}

// Sets `key` from text; throws InputError "<what>: no option 'key' (known: ...)" or "key: why".
template <class O>
void SetOption(const std::vector<OptionField<O>>& fields, O& o, const std::string& key, const std::string& value,
               const std::string& what) {
  const OptionField<O>* f = FindOption(fields, key);
  if (!f) throw InputError(what + ": no option '" + key + "' (known: " + OptionKeys(fields) + ")");
  try {
    f->set(o, value);
  } catch (const InputError& e) {
    throw InputError(key + ": " + e.what());
  }
}

}  // namespace ngarig::util
