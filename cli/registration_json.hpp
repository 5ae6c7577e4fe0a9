// The registration options as the tools record them in config.json (every effective
// option, one key each) and the intensity models' names, shared by arteria-register and
// arteria-segment.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "registration/registration.hpp"

namespace arteria::cli {

// The intensity models' names on the command line and in config.json.
inline const std::vector<std::string> kIntensityModelNames{"gain", "offset"};
inline const char* intensityModelName(IntensityModel m) { return m == IntensityModel::Gain ? "gain" : "offset"; }
// `name` as checked by the option ("gain" or "offset").
inline IntensityModel intensityModelFromName(const std::string& name) {
  return name == "gain" ? IntensityModel::Gain : IntensityModel::Offset;
}

inline nlohmann::json registrationOptionsJson(const RegistrationOptions& o) {
  return {{"lambda", o.lambda},
          {"field_penalty", o.field_penalty},
          {"grid_start", o.grid_start},
          {"grid_final", o.grid_final},
          {"intensity", o.intensity},
          {"intensity_model", intensityModelName(o.intensity_model)},
          {"intensity_smoothness", o.intensity_smoothness},
          {"tolerance_mm", o.tolerance_mm},
          {"objective_tolerance", o.objective_tolerance},
          {"max_iterations", o.max_iterations},
          {"pyramid_smoothing", o.pyramid_smoothing},
          {"pyramid_min_step", o.pyramid_min_step},
          {"reuse_system_voxels", o.reuse_system_voxels},
          {"final_smoothing_mm", o.final_smoothing_mm},
          {"pcg_max_iterations", o.pcg_max_iterations},
          {"pcg_relative_tolerance", o.pcg_relative_tolerance},
          {"direct_max_unknowns", o.direct_max_unknowns}};
}

}  // namespace arteria::cli
