#include "segmentation/overlay.hpp"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <numbers>
#include <opencv2/imgcodecs.hpp>

#include "segmentation/cylinder_template.hpp"

namespace arteria::segmentation {
namespace {

TEST(Overlay, PlaneCutsACylinderInAPolygonOnItsRadius) {
  const Cylinder c{Vec3(0, 0, -10), Vec3(0, 0, 10), 6.0};
  const TriangleMesh mesh = makeCylinderMesh(c, {1.0, false});
  const int around = static_cast<int>(std::lround(2 * std::numbers::pi * 6.0));
  const auto segments = intersectWithPlane(mesh, Vec3(0, 0, 0.37), Vec3(0, 0, 2));
  // Each quad between two rings is crossed twice (two triangles).
  EXPECT_EQ(static_cast<int>(segments.size()), 2 * around);
  for (const auto& s : segments)
    for (const Vec3& p : s) {
      EXPECT_NEAR(p.z(), 0.37, 1e-12);
      EXPECT_LE(p.head<2>().norm(), 6.0 + 1e-9);
      EXPECT_GE(p.head<2>().norm(), 6.0 * std::cos(std::numbers::pi / around) - 1e-9);
    }
  EXPECT_TRUE(intersectWithPlane(mesh, Vec3(0, 0, 11), Vec3(0, 0, 1)).empty());
}

TEST(Overlay, DrawsTheCrossSectionWhereTheSurfaceIs) {
  ImageGeometry g;
  g.size = {32, 24, 5};
  g.spacing = Vec3(1.0, 1.5, 4.0);
  g.origin = Vec3(-15.5, -17.25, -8);
  ImageF image(g, 1, 0.5f);
  const Cylinder c{Vec3(0, 0, -10), Vec3(0, 0, 10), 6.0};
  const TriangleMesh mesh = makeCylinderMesh(c, {1.0, false});
  const auto path = std::filesystem::temp_directory_path() / "arteria_overlay_test.png";
  writeOverlayPng(path, image, mesh, {2, 2}, {0, 1, 320, "frame 0"});
  const cv::Mat png = cv::imread(path.string(), cv::IMREAD_COLOR);
  std::filesystem::remove(path);
  ASSERT_FALSE(png.empty());
  // Physical proportions: 32 mm x 36 mm, the longer side 320 px.
  EXPECT_EQ(png.rows, 320);
  EXPECT_EQ(png.cols, std::lround(32.0 / 36.0 * 320));
  const double pixel_mm = 36.0 / 320;
  // Magenta pixels lie on the circle of radius 6 mm about the axis (0, 0).
  int magenta = 0;
  for (int row = 40; row < png.rows; ++row)  // skip the label
    for (int col = 0; col < png.cols; ++col) {
      const cv::Vec3b bgr = png.at<cv::Vec3b>(row, col);
      if (bgr[0] > 200 && bgr[2] > 200 && bgr[1] < 150) {
        ++magenta;
        const double x = -16 + (col + 0.5) * pixel_mm, y = -18 + (row + 0.5) * pixel_mm;
        EXPECT_NEAR(std::hypot(x, y), 6.0, 2 * pixel_mm);
      }
    }
  EXPECT_GT(magenta, 100);
  EXPECT_THROW(writeOverlayPng(path, image, mesh, {2, 5}), std::exception);
}

}  // namespace
}  // namespace arteria::segmentation
