// The whole synthetic experiment: options (with JSON configuration), ground-truth lumen
// surfaces, pressure probes and the truth record. Formats are documented in
// docs/phantom.md; the CLI arteria-phantom writes them.
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/mesh.hpp"
#include "phantom/mr_image.hpp"
#include "phantom/pressure_volume.hpp"
#include "phantom/tube_model.hpp"

namespace arteria::phantom {

// Inner lumen surface per frame: rings every ~axial_spacing_mm from s = 0 to L, each of
// nodes_around nodes; node n = ring * nodes_around + j sits at angle 2 pi j / nodes_around
// in the cross-section frame of TubeModel. Open at both ends; normals point outwards
// (into the wall).
struct TruthSurfaceOptions {
  double axial_spacing_mm = 1.0;
  int nodes_around = 48;
};

// Pressure probes on the axis, `count` of them `spacing_mm` apart, centred on the tube's
// middle (spacing 0: spread evenly from inlet to outlet), sampled at rate_hz over the
// frames' time span.
struct ProbeOptions {
  int count = 5;
  double spacing_mm = 0.0;
  double rate_hz = 1000.0;
};

struct PhantomOptions {
  TubeModelOptions model;
  MrImageOptions image;
  TruthSurfaceOptions surfaces;
  ProbeOptions probes;
  PvTestOptions pv_test;
};

// "small" (the default: a 48x48x32 volume per frame, 16 frames, 96 mm of tube, 5
// regions) or "seed" (the seed's protocol: 13 slices of 8 mm at 20 mm, 1.8 x 2.5 mm
// pixels, 10 ms frames over 0.8 s, 240 mm, 10 regions, 2 strapped, 13 probes at 20 mm).
// Throws InvalidOption for another name.
PhantomOptions presetOptions(const std::string& name);

// Every option as nested JSON: {"tube": {...}, "regions": {...}, "strap", "collar",
// "waveform", "image", "surfaces", "probes", "pv_test"}.
nlohmann::json toJson(const PhantomOptions& options);
// Overrides `options` with the keys present in `config` (same layout as toJson). An
// unknown key throws InvalidOption naming it and the nearest valid key; a value of the
// wrong type throws InvalidOption. Does not validate ranges (see validate()).
void applyJson(const nlohmann::json& config, PhantomOptions& options);
// Empty if every part is usable, else "<section>.<key>: problem".
std::string validate(const PhantomOptions& options);

// The valid key closest to `key` in Levenshtein distance (ties: first in `candidates`).
std::string nearestKey(const std::string& key, const std::vector<std::string>& candidates);
std::size_t editDistance(const std::string& a, const std::string& b);

std::vector<double> truthRingPositions_mm(const TubeModel& model, const TruthSurfaceOptions& options);
SurfaceSeries truthSurfaces(const TubeModel& model, const TruthSurfaceOptions& options,
                            const std::vector<double>& times_s);

// Axial positions of the probes (mm along the axis).
std::vector<double> probePositions_mm(const TubeModel& model, const ProbeOptions& options);
// pressure.csv: header "time_s,p_mmHg@s=<s>mm,..." (s with 3 decimals), one row per
// 1/rate_hz from 0 to the last frame time plus one frame interval.
std::string pressureCsv(const TubeModel& model, const ProbeOptions& probes,
                        const std::vector<double>& frame_times_s);
// probes.csv: "x,y,z,s_mm" (LPS mm of each probe on the centreline, then s).
std::string probesCsv(const TubeModel& model, const ProbeOptions& probes);

// truth.json: the options, the derived regions (axial extent, core, E), image grid and
// frame times, noise sigma, bias field, probes, surface layout, pv_test E and volumes,
// and the formulas in words.
nlohmann::json truthJson(const TubeModel& model, const PhantomOptions& options, std::uint64_t seed);

}  // namespace arteria::phantom
