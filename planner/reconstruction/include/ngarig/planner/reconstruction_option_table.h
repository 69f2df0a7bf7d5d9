#pragma once
// Every field of ReconstructionOptions (and its SilhouetteOptions) declared once (issue #17): its key,
// kind, unit, help line, and how to read and write it as text. The rig configuration's reconstruction
// section, `ngarig config init`, `ngarig reconstruct --set KEY=VALUE`, run.json's options and the docs'
// key list are all made from this table, so no option is settable in one place and not another.
#include <string>
#include <vector>

#include "ngarig/planner/reconstruction_options.h"
#include "ngarig/util/option_table.h"

namespace ngarig::planner {

// key: reconstruction.KEY in rig.yaml; silhouette fields are silhouette_* (silhouette = the method).
// kind: number | integer | bool | name | box (util/option_table.h). Neither get nor set checks ranges:
// ReconstructionOptions::Check.
using ReconstructionOptionField = util::OptionField<ReconstructionOptions>;

// In the order `config init` lists them.
const std::vector<ReconstructionOptionField>& ReconstructionOptionFields();
// The field named `key`, or one of the older rig.yaml names (close_mm, adaptive, hull_only, raw_shading,
// max_hole_px: `inverted` is set for hull_only and raw_shading, whose value is the field's negation);
// nullptr when there is none.
const ReconstructionOptionField* FindReconstructionOption(const std::string& key, bool* inverted = nullptr);
// Sets `key` (a field or an older name) from text; throws InputError for an unknown key (listing them) or a bad value.
void SetReconstructionOption(ReconstructionOptions& o, const std::string& key, const std::string& value);

}  // namespace ngarig::planner
