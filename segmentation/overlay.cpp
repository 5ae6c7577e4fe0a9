#include "segmentation/overlay.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/atomic_file.hpp"
#include "core/error.hpp"

namespace arteria::segmentation {

std::vector<std::array<Vec3, 2>> intersectWithPlane(const TriangleMesh& mesh, const Vec3& point_mm,
                                                    const Vec3& normal) {
  std::vector<std::array<Vec3, 2>> segments;
  const Vec3 n = normal.normalized();
  std::vector<double> d(mesh.points.size());
  for (std::size_t p = 0; p < d.size(); ++p) d[p] = (mesh.points[p] - point_mm).dot(n);
  for (const auto& tri : mesh.cells) {
    Vec3 ends[2];
    int found = 0;
    for (int a = 0; a < 3 && found < 2; ++a) {
      const int p = tri[a], q = tri[(a + 1) % 3];
      if ((d[p] >= 0) == (d[q] >= 0)) continue;
      const double s = d[p] / (d[p] - d[q]);
      ends[found++] = mesh.points[p] + s * (mesh.points[q] - mesh.points[p]);
    }
    if (found == 2) segments.push_back({ends[0], ends[1]});
  }
  return segments;
}

void writeOverlayPng(const std::filesystem::path& path, const ImageF& image,
                     const TriangleMesh& surface, const IndexPlane& plane,
                     const OverlayOptions& options) {
  const ImageGeometry& g = image.geometry;
  if (plane.axis < 0 || plane.axis > 2 || plane.index < 0 || plane.index >= g.size[plane.axis])
    throw InvalidOption("overlay", "slice " + std::to_string(plane.index) + " along axis " +
                                       std::to_string(plane.axis) + " is outside the image");
  const int u = plane.axis == 0 ? 1 : 0, v = plane.axis == 2 ? 1 : 2;
  const double extent_u = g.size[u] * g.spacing[u], extent_v = g.size[v] * g.spacing[v];
  const double pixel_mm = std::max(extent_u, extent_v) / std::max(16, options.size_px);
  const int width = std::max(1, static_cast<int>(std::lround(extent_u / pixel_mm)));
  const int height = std::max(1, static_cast<int>(std::lround(extent_v / pixel_mm)));

  double lo = options.window_lo, hi = options.window_hi;
  if (!(lo < hi)) {
    const ImageStatistics stats = computeStatistics(image);
    lo = stats.p01;
    hi = stats.p99 > stats.p01 ? stats.p99 : stats.p01 + 1;
  }
  cv::Mat picture(height, width, CV_8UC3);
  for (int row = 0; row < height; ++row)
    for (int col = 0; col < width; ++col) {
      int index[3];
      index[plane.axis] = plane.index;
      index[u] = std::clamp(static_cast<int>((col + 0.5) * pixel_mm / g.spacing[u]), 0, g.size[u] - 1);
      index[v] = std::clamp(static_cast<int>((row + 0.5) * pixel_mm / g.spacing[v]), 0, g.size[v] - 1);
      const double value = image.at(index[0], index[1], index[2]);
      const double grey = std::isfinite(value) ? std::clamp((value - lo) / (hi - lo), 0.0, 1.0) : 0.0;
      const auto byte = static_cast<unsigned char>(std::lround(255 * grey));
      picture.at<cv::Vec3b>(row, col) = cv::Vec3b(byte, byte, byte);
    }

  // Sub-pixel line end points: OpenCV's `shift` gives 1/16 pixel resolution.
  constexpr int shift = 4;
  auto toPixel = [&](const Vec3& p_mm) {
    const Vec3 idx = g.physicalToIndex(p_mm);
    const double x = (idx[u] + 0.5) * g.spacing[u] / pixel_mm - 0.5;
    const double y = (idx[v] + 0.5) * g.spacing[v] / pixel_mm - 0.5;
    return cv::Point(static_cast<int>(std::lround(x * (1 << shift))),
                     static_cast<int>(std::lround(y * (1 << shift))));
  };
  const Vec3 origin = g.indexToPhysical(Vec3::Unit(plane.axis) * plane.index);
  for (const auto& segment : intersectWithPlane(surface, origin, g.direction.col(plane.axis)))
    cv::line(picture, toPixel(segment[0]), toPixel(segment[1]), cv::Scalar(255, 0, 255), 1,
             cv::LINE_AA, shift);
  if (!options.label.empty())
    cv::putText(picture, options.label, cv::Point(6, 18), cv::FONT_HERSHEY_SIMPLEX, 0.5,
                cv::Scalar(0, 255, 255), 1, cv::LINE_AA);

  std::vector<unsigned char> png;
  if (!cv::imencode(".png", picture, png)) throw IoError(path, "PNG encoding failed");
  writeFileAtomically(path, std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
}

}  // namespace arteria::segmentation
