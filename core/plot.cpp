#include "core/plot.hpp"

#include <algorithm>
#include <cstdio>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/atomic_file.hpp"
#include "core/error.hpp"

namespace arteria {

namespace {

constexpr int kShift = 4;  // sub-pixel bits for OpenCV drawing
constexpr double kScale = 1 << kShift;
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
constexpr double kFontScale = 0.5;
const cv::Scalar kBlack(0, 0, 0), kGrey(225, 225, 225), kWhite(255, 255, 255);

cv::Scalar bgr(const PlotColor& c) { return cv::Scalar(c.b, c.g, c.r); }
cv::Point fixedPoint(double col, double row) {
  return {static_cast<int>(std::lround(col * kScale)), static_cast<int>(std::lround(row * kScale))};
}

std::string tickLabel(double v, double step) {
  // Enough decimals to tell neighbouring ticks apart, no more.
  const int decimals = std::max(0, static_cast<int>(std::ceil(-std::log10(step) - 1e-9)));
  if (std::abs(v) < step * 1e-9) v = 0;
  char buf[64];
  if (std::abs(v) >= 1e6 || (std::abs(v) < 1e-4 && v != 0))
    std::snprintf(buf, sizeof buf, "%.3g", v);
  else
    std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

void putText(cv::Mat& img, const std::string& text, cv::Point at, double scale = kFontScale,
             int thickness = 1) {
  cv::putText(img, text, at, kFont, scale, kBlack, thickness, cv::LINE_AA);
}

cv::Size textSize(const std::string& text, double scale = kFontScale, int thickness = 1) {
  int baseline = 0;
  return cv::getTextSize(text, kFont, scale, thickness, &baseline);
}

void drawMarker(cv::Mat& img, PlotMarker m, double col, double row, double size, const cv::Scalar& c,
                int thickness) {
  const double h = size / 2;
  switch (m) {
    case PlotMarker::None:
      return;
    case PlotMarker::Plus:
      cv::line(img, fixedPoint(col - h, row), fixedPoint(col + h, row), c, thickness, cv::LINE_AA, kShift);
      cv::line(img, fixedPoint(col, row - h), fixedPoint(col, row + h), c, thickness, cv::LINE_AA, kShift);
      return;
    case PlotMarker::Cross:
      cv::line(img, fixedPoint(col - h, row - h), fixedPoint(col + h, row + h), c, thickness, cv::LINE_AA, kShift);
      cv::line(img, fixedPoint(col - h, row + h), fixedPoint(col + h, row - h), c, thickness, cv::LINE_AA, kShift);
      return;
    case PlotMarker::Circle:
      cv::circle(img, fixedPoint(col, row), static_cast<int>(std::lround(h * kScale)), c, thickness,
                 cv::LINE_AA, kShift);
      return;
    case PlotMarker::Square:
      cv::rectangle(img, fixedPoint(col - h, row - h), fixedPoint(col + h, row + h), c, thickness,
                    cv::LINE_AA, kShift);
      return;
  }
}

void range(const std::vector<PlotSeries>& series, bool x_axis, double& lo, double& hi) {
  lo = std::numeric_limits<double>::infinity();
  hi = -lo;
  for (const auto& s : series)
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      const double v = x_axis ? s.x[i] : s.y[i];
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
}

}  // namespace

std::vector<double> niceTicks(double lo, double hi, int target) {
  if (!std::isfinite(lo) || !std::isfinite(hi)) return {};
  if (hi < lo) std::swap(lo, hi);
  if (hi - lo < 1e-300) {
    const double pad = lo == 0 ? 1.0 : std::abs(lo) * 0.1;
    lo -= pad;
    hi += pad;
  }
  const double raw = (hi - lo) / std::max(1, target);
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  double step = magnitude * 10;
  for (double f : {1.0, 2.0, 5.0, 10.0})
    if (f * magnitude >= raw * (1 - 1e-9)) {
      step = f * magnitude;
      break;
    }
  const double first = std::floor(lo / step + 1e-9) * step;
  std::vector<double> ticks;
  for (double t = first;; t += step) {
    ticks.push_back(std::abs(t) < step * 1e-9 ? 0.0 : t);
    if (t >= hi - step * 1e-9) break;
  }
  return ticks;
}

std::array<double, 2> PlotRaster::toPixel(double x, double y) const {
  return {left + (x - x_min) / (x_max - x_min) * (right - left),
          bottom - (y - y_min) / (y_max - y_min) * (bottom - top)};
}

PlotColor PlotRaster::pixel(int column, int row) const {
  const std::size_t i = (static_cast<std::size_t>(row) * width + column) * 3;
  return {rgb.at(i), rgb.at(i + 1), rgb.at(i + 2)};
}

PlotRaster renderPlot(const std::vector<PlotSeries>& series, const PlotOptions& o) {
  if (o.width_px < 200 || o.height_px < 150 || o.width_px > 20000 || o.height_px > 20000)
    throw InvalidInput("plot", "size must be between 200 x 150 and 20000 x 20000 pixels");
  for (const auto& s : series)
    if (s.x.size() != s.y.size())
      throw InvalidInput("plot", "series '" + s.label + "' has " + std::to_string(s.x.size()) +
                                     " x values and " + std::to_string(s.y.size()) + " y values");
  double x_lo, x_hi, y_lo, y_hi;
  range(series, true, x_lo, x_hi);
  range(series, false, y_lo, y_hi);
  const bool fixed_x = std::isfinite(o.x_min) && std::isfinite(o.x_max);
  const bool fixed_y = std::isfinite(o.y_min) && std::isfinite(o.y_max);
  if ((!fixed_x || !fixed_y) && !std::isfinite(x_lo))
    throw InvalidInput("plot", "no finite data points to plot");
  if (std::isfinite(o.x_min)) x_lo = o.x_min;
  if (std::isfinite(o.x_max)) x_hi = o.x_max;
  if (std::isfinite(o.y_min)) y_lo = o.y_min;
  if (std::isfinite(o.y_max)) y_hi = o.y_max;
  std::vector<double> xt = niceTicks(x_lo, x_hi), yt = niceTicks(y_lo, y_hi);
  PlotRaster r;
  r.width = o.width_px;
  r.height = o.height_px;
  // Auto ranges snap to the enclosing ticks; fixed ranges keep only ticks inside.
  const auto clip = [](std::vector<double>& t, double lo, double hi) {
    const double eps = (hi - lo) * 1e-9;
    std::erase_if(t, [&](double v) { return v < lo - eps || v > hi + eps; });
  };
  if (std::isfinite(o.x_min) || std::isfinite(o.x_max)) {
    if (x_hi <= x_lo) throw InvalidInput("plot", "x_max must exceed x_min");
    r.x_min = x_lo;
    r.x_max = x_hi;
    clip(xt, x_lo, x_hi);
  } else {
    r.x_min = xt.front();
    r.x_max = xt.back();
  }
  if (std::isfinite(o.y_min) || std::isfinite(o.y_max)) {
    if (y_hi <= y_lo) throw InvalidInput("plot", "y_max must exceed y_min");
    r.y_min = y_lo;
    r.y_max = y_hi;
    clip(yt, y_lo, y_hi);
  } else {
    r.y_min = yt.front();
    r.y_max = yt.back();
  }

  cv::Mat img(o.height_px, o.width_px, CV_8UC3, kWhite);
  int y_label_width = 0;
  for (double t : yt)
    y_label_width = std::max(y_label_width, textSize(tickLabel(t, yt.size() > 1 ? yt[1] - yt[0] : 1)).width);
  r.left = 14 + (o.y_label.empty() ? 0 : 22) + y_label_width + 8;
  r.right = o.width_px - 20;
  r.top = o.title.empty() ? 16 : 40;
  r.bottom = o.height_px - (o.x_label.empty() ? 36 : 58);

  // Grid and ticks.
  for (double t : xt) {
    const int c = static_cast<int>(std::lround(r.toPixel(t, r.y_min)[0]));
    cv::line(img, {c, r.top}, {c, r.bottom}, kGrey, 1);
    cv::line(img, {c, r.bottom}, {c, r.bottom + 5}, kBlack, 1);
    const std::string label = tickLabel(t, xt.size() > 1 ? xt[1] - xt[0] : 1);
    putText(img, label, {c - textSize(label).width / 2, r.bottom + 20});
  }
  for (double t : yt) {
    const int row = static_cast<int>(std::lround(r.toPixel(r.x_min, t)[1]));
    cv::line(img, {r.left, row}, {r.right, row}, kGrey, 1);
    cv::line(img, {r.left - 5, row}, {r.left, row}, kBlack, 1);
    const std::string label = tickLabel(t, yt.size() > 1 ? yt[1] - yt[0] : 1);
    const cv::Size size = textSize(label);
    putText(img, label, {r.left - 8 - size.width, row + size.height / 2});
  }

  // Data, clipped to the plot area by drawing into its sub-image.
  cv::Mat area = img(cv::Rect(r.left, r.top, r.right - r.left + 1, r.bottom - r.top + 1));
  for (const auto& s : series) {
    const cv::Scalar c = bgr(s.color);
    const int thickness = std::max(1, static_cast<int>(std::lround(s.line_width_px)));
    std::vector<cv::Point> run;
    const auto flush = [&] {
      if (s.line && run.size() > 1)
        cv::polylines(area, run, false, c, thickness, cv::LINE_AA, kShift);
      run.clear();
    };
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
        flush();
        continue;
      }
      const auto p = r.toPixel(s.x[i], s.y[i]);
      run.push_back(fixedPoint(p[0] - r.left, p[1] - r.top));
      drawMarker(area, s.marker, p[0] - r.left, p[1] - r.top, s.marker_size_px, c, std::max(1, thickness - 1));
    }
    flush();
  }
  cv::rectangle(img, {r.left, r.top}, {r.right, r.bottom}, kBlack, 1);

  // Labels and title.
  if (!o.x_label.empty()) {
    const cv::Size size = textSize(o.x_label);
    putText(img, o.x_label, {(r.left + r.right - size.width) / 2, o.height_px - 14});
  }
  if (!o.y_label.empty()) {
    const cv::Size size = textSize(o.y_label);
    cv::Mat text(size.height + 10, size.width + 4, CV_8UC3, kWhite);
    putText(text, o.y_label, {2, size.height + 3});
    cv::Mat rotated;
    cv::rotate(text, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
    const int row = std::clamp((r.top + r.bottom - rotated.rows) / 2, 0, o.height_px - rotated.rows);
    if (rotated.rows <= o.height_px) rotated.copyTo(img(cv::Rect(6, row, rotated.cols, rotated.rows)));
  }
  if (!o.title.empty()) {
    const cv::Size size = textSize(o.title, 0.6, 1);
    putText(img, o.title, {std::max(4, (o.width_px - size.width) / 2), 26}, 0.6, 1);
  }

  // Legend.
  std::vector<const PlotSeries*> named;
  for (const auto& s : series)
    if (!s.label.empty()) named.push_back(&s);
  if (o.legend && !named.empty()) {
    int text_width = 0;
    for (const auto* s : named) text_width = std::max(text_width, textSize(s->label).width);
    const int line_height = 20, sample = 30;
    const int w = sample + 18 + text_width, h = line_height * static_cast<int>(named.size()) + 8;
    // Top-right unless more data points fall there than top-left.
    const int y0 = r.top + 8;
    const auto covered = [&](int x0) {
      int n = 0;
      for (const auto& s : series)
        for (std::size_t i = 0; i < s.x.size(); ++i) {
          const auto p = r.toPixel(s.x[i], s.y[i]);
          n += p[0] >= x0 && p[0] <= x0 + w && p[1] >= y0 && p[1] <= y0 + h;
        }
      return n;
    };
    const int right_x = std::max(r.left + 4, r.right - 8 - w), left_x = r.left + 8;
    const int x0 = covered(left_x) < covered(right_x) ? left_x : right_x;
    cv::rectangle(img, {x0, y0}, {x0 + w, y0 + h}, kWhite, cv::FILLED);
    cv::rectangle(img, {x0, y0}, {x0 + w, y0 + h}, kBlack, 1);
    for (std::size_t i = 0; i < named.size(); ++i) {
      const PlotSeries& s = *named[i];
      const int row = y0 + 4 + line_height * static_cast<int>(i) + line_height / 2;
      const cv::Scalar c = bgr(s.color);
      const int thickness = std::max(1, static_cast<int>(std::lround(s.line_width_px)));
      if (s.line) cv::line(img, {x0 + 6, row}, {x0 + 6 + sample, row}, c, thickness, cv::LINE_AA);
      drawMarker(img, s.marker, x0 + 6 + sample / 2.0, row, s.marker_size_px, c, std::max(1, thickness - 1));
      putText(img, s.label, {x0 + sample + 12, row + 5});
    }
  }

  cv::Mat rgb;
  cv::cvtColor(img, rgb, cv::COLOR_BGR2RGB);
  r.rgb.assign(rgb.data, rgb.data + rgb.total() * 3);
  return r;
}

void writePlotPng(const std::filesystem::path& path, const std::vector<PlotSeries>& series,
                  const PlotOptions& options) {
  const PlotRaster r = renderPlot(series, options);
  cv::Mat rgb(r.height, r.width, CV_8UC3, const_cast<std::uint8_t*>(r.rgb.data()));
  cv::Mat bgr_image;
  cv::cvtColor(rgb, bgr_image, cv::COLOR_RGB2BGR);
  std::vector<uchar> png;
  if (!cv::imencode(".png", bgr_image, png)) throw IoError(path, "PNG encoding failed");
  writeFileAtomically(path, std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
}

PlotRaster readPng(const std::filesystem::path& path) {
  const cv::Mat img = cv::imread(path.string(), cv::IMREAD_COLOR);
  if (img.empty()) throw IoError(path, "cannot read as an image");
  cv::Mat rgb;
  cv::cvtColor(img, rgb, cv::COLOR_BGR2RGB);
  PlotRaster r;
  r.width = rgb.cols;
  r.height = rgb.rows;
  r.rgb.assign(rgb.data, rgb.data + rgb.total() * 3);
  return r;
}

}  // namespace arteria
