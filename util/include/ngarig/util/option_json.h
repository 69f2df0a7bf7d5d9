#pragma once
// An options table's fields as typed JSON (run.json's stages[].options, quality.json's options):
// numbers, integers and bools as such (an unset optional number as null), names, texts and boxes as
// text (util/option_table.h). Header-only: a library that includes it links nlohmann_json itself.
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "ngarig/util/option_table.h"

namespace ngarig::util {

template <class O>
void AddOptionsJson(const std::vector<OptionField<O>>& fields, const O& o, nlohmann::json& j) {
  for (const auto& f : fields) {
    const std::string v = f.get(o);
    if (f.kind == "number") j[f.key] = ParseOptionNumber(v);
    else if (f.kind == "integer") j[f.key] = ParseOptionWhole<long long>(v);
    else if (f.kind == "optional_number") j[f.key] = v == "null" ? nlohmann::json() : nlohmann::json(ParseOptionNumber(v));
    else if (f.kind == "bool") j[f.key] = v == "true";
    else j[f.key] = v;
  }
}

}  // namespace ngarig::util
