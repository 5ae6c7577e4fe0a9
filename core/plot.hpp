// Small XY plots written as PNG (estimation curves, calibration curves, test reports):
// axes with "nice" ticks and labels, lines and/or markers per series, a legend, a title.
// Rendering is deterministic (same inputs, same bytes). Deliberately small: not a
// plotting library, just enough for figures of merit next to a tool's results.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

namespace arteria {

struct PlotColor {
  std::uint8_t r = 0, g = 0, b = 0;
  bool operator==(const PlotColor&) const = default;
};

enum class PlotMarker { None, Plus, Cross, Circle, Square };

struct PlotSeries {
  std::string label;            // legend entry; empty = not in the legend
  std::vector<double> x, y;     // same length; non-finite points are skipped (break lines)
  PlotColor color{31, 119, 180};
  bool line = true;             // join the points
  PlotMarker marker = PlotMarker::None;
  double line_width_px = 2.0;
  double marker_size_px = 8.0;  // full width
};

struct PlotOptions {
  int width_px = 800, height_px = 560;
  std::string title, x_label, y_label;  // include units, e.g. "pressure [mmHg]"
  // Axis ranges; NaN = from the data, widened to the enclosing ticks.
  double x_min = std::numeric_limits<double>::quiet_NaN();
  double x_max = std::numeric_limits<double>::quiet_NaN();
  double y_min = std::numeric_limits<double>::quiet_NaN();
  double y_max = std::numeric_limits<double>::quiet_NaN();
  bool legend = true;  // boxed, top-right (top-left if it hides fewer points there)
};

// An RGB raster (row-major, 3 bytes per pixel, row 0 at the top) and the data-to-pixel
// map that produced it.
struct PlotRaster {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;
  double x_min = 0, x_max = 1, y_min = 0, y_max = 1;  // axis ranges used
  int left = 0, top = 0, right = 0, bottom = 0;       // plot area, pixel columns/rows

  // Pixel position (column, row; fractional) of data point (x, y).
  std::array<double, 2> toPixel(double x, double y) const;
  PlotColor pixel(int column, int row) const;
};

// Throws InvalidInput ("plot: ...") for series with x/y of different lengths, no finite
// data at all, or a size below 200 x 150 pixels.
PlotRaster renderPlot(const std::vector<PlotSeries>& series, const PlotOptions& options);
// renderPlot, then PNG, written atomically. IoError if the file cannot be written.
void writePlotPng(const std::filesystem::path& path, const std::vector<PlotSeries>& series,
                  const PlotOptions& options);
// Decodes a PNG (or any format OpenCV reads) into RGB; the axis fields stay default.
PlotRaster readPng(const std::filesystem::path& path);

// Tick positions covering [lo, hi] with a step of 1, 2 or 5 x 10^k, about `target`
// intervals: the first tick <= lo, the last >= hi.
std::vector<double> niceTicks(double lo, double hi, int target = 6);

}  // namespace arteria
