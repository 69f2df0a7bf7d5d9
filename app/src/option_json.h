#pragma once
// The --set words of an options table (util/option_table.h); its typed JSON is util's
// (ngarig/util/option_json.h).

#include <string>
#include <vector>

#include "ngarig/util/option_json.h"
#include "ngarig/util/option_table.h"

namespace ngarig::app {

using util::AddOptionsJson;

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
