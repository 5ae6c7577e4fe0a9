// The registration options as the tools record them in config.json (every effective
// option, one key each), shared by arteria-register and arteria-segment.
#pragma once

#include <nlohmann/json.hpp>

#include "registration/registration.hpp"

namespace arteria::cli {

inline nlohmann::json registrationOptionsJson(const RegistrationOptions& o) {
  return {{"lambda", o.lambda},
          {"grid_start", o.grid_start},
          {"grid_final", o.grid_final},
          {"intensity", o.intensity},
          {"intensity_model", o.intensity_model == IntensityModel::Gain ? "gain" : "offset"},
          {"intensity_smoothness", o.intensity_smoothness},
          {"tolerance_mm", o.tolerance_mm},
          {"objective_tolerance", o.objective_tolerance},
          {"max_iterations", o.max_iterations},
          {"pyramid_smoothing", o.pyramid_smoothing},
          {"final_smoothing_mm", o.final_smoothing_mm},
          {"pcg_max_iterations", o.pcg_max_iterations},
          {"pcg_relative_tolerance", o.pcg_relative_tolerance},
          {"direct_max_unknowns", o.direct_max_unknowns}};
}

}  // namespace arteria::cli
