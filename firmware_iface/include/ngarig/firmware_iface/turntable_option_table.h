#pragma once
// TurntableOptions declared once (issue #17): each field's rig.yaml key (section `drive`), kind, unit
// and help line (util/option_table.h). The YAML reader (acquisition/scan_config.cc), `config init`,
// `--set drive.KEY=VALUE` and run.json's recorded options are made from this table; the ranges are
// TurntableOptions::Check()'s.
#include <string>
#include <vector>

#include "ngarig/firmware_iface/turntable.h"
#include "ngarig/util/option_table.h"

namespace ngarig::fw {

using TurntableOptionField = util::OptionField<TurntableOptions>;
const std::vector<TurntableOptionField>& TurntableOptionFields();

}  // namespace ngarig::fw
