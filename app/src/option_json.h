#pragma once
// An options table's fields as typed JSON (run.json's stages[].options): numbers, integers and bools
// as such (an unset optional number as null), names, texts and boxes as text (util/option_table.h).
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "ngarig/util/option_table.h"

namespace ngarig::app {

template <class O>
void AddOptionsJson(const std::vector<util::OptionField<O>>& fields, const O& o, nlohmann::json& j) {
  for (const auto& f : fields) {
    const std::string v = f.get(o);
    if (f.kind == "number") j[f.key] = util::ParseOptionNumber(v);
    else if (f.kind == "integer") j[f.key] = util::ParseOptionWhole<long long>(v);
    else if (f.kind == "optional_number") j[f.key] = v == "null" ? nlohmann::json() : nlohmann::json(util::ParseOptionNumber(v));
    else if (f.kind == "bool") j[f.key] = v == "true";
    else j[f.key] = v;
  }
}

// The --set KEY=VALUE words for the fields whose value differs from `defaults`.
template <class O>
void AddSetWords(const std::vector<util::OptionField<O>>& fields, const O& o, const O& defaults,
                 std::vector<std::string>& cmd) {
  for (const auto& f : fields) {
    const std::string v = f.get(o);
    if (v != f.get(defaults)) cmd.insert(cmd.end(), {"--set", f.key + "=" + v});
  }
}

}  // namespace ngarig::app
