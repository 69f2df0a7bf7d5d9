#pragma once
// The scan's options declared once (issue #17): sections `scan` (ScanOptions, without out_dir and
// checks), `checks` (FrameCheckOptions) and `camera` (V4l2CameraOptions) of rig.yaml, each field's key,
// kind, unit and help line (util/option_table.h). The YAML reader (scan_config.cc), `config init` and
// `--set SECTION.KEY=VALUE` are made from these tables; the ranges are the structs' Check()s. The
// `drive` section's table is firmware_iface's (turntable_option_table.h).
#include <string>
#include <vector>

#include "ngarig/acquisition/frame_checks.h"
#include "ngarig/acquisition/scan_options.h"
#include "ngarig/acquisition/v4l2_camera.h"
#include "ngarig/util/option_table.h"

namespace ngarig::acq {

const std::vector<util::OptionField<ScanOptions>>& ScanOptionFields();
const std::vector<util::OptionField<FrameCheckOptions>>& FrameCheckOptionFields();
const std::vector<util::OptionField<V4l2CameraOptions>>& CameraOptionFields();

}  // namespace ngarig::acq
