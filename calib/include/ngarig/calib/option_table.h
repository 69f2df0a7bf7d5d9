#pragma once
// Every field of DetectorOptions and CalibrationOptions declared once (issue #17; util/option_table.h):
// rig.yaml's calibration section, `ngarig config init`, `ngarig calibrate --set KEY=VALUE` and the
// calibrate stage's recorded options are made from these tables. Detector keys are detector_*.
#include <string>
#include <vector>

#include "ngarig/calib/calibrate.h"
#include "ngarig/calib/detect.h"
#include "ngarig/util/option_table.h"

namespace ngarig::calib {

using DetectorOptionField = util::OptionField<DetectorOptions>;
using CalibrationOptionField = util::OptionField<CalibrationOptions>;

// In the order `config init` lists them.
const std::vector<DetectorOptionField>& DetectorOptionFields();
const std::vector<CalibrationOptionField>& CalibrationOptionFields();

// Sets a key of either table from text; false when neither has it. Throws InputError for a bad value
// (naming the key). Ranges are CalibrationOptions::Check's and DetectorOptions::Check's.
bool SetCalibrationKey(DetectorOptions& detector, CalibrationOptions& calibration, const std::string& key,
                       const std::string& value);
// Every key of both tables, comma-separated (for "unknown key" messages).
std::string CalibrationKeys();

}  // namespace ngarig::calib
