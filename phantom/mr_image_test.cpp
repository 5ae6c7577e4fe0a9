#include "phantom/mr_image.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>
#include <numbers>

#include "core/error.hpp"

namespace arteria::phantom {
namespace {

MrImageOptions oneFrame() {
  MrImageOptions o;
  o.frames = 1;
  o.size = {40, 40, 6};
  return o;
}

// Brute force: the mean of tissueSignal over a voxel's n × n in-plane times nt through-plane
// sub-sample centres (slice thickness `thickness_mm`); `cells`: each seen through its cell,
// as the renderer's sub-samples are, else as a point.
double voxelAverage(const TubeModel& m, const MrImageOptions& o, const ImageGeometry& g, int i, int j,
                    int k, int n, int nt, double thickness_mm, bool cells) {
  const Mat3 a = g.indexToPhysicalMatrix();
  const Vec3 normal = g.direction.col(2);
  const std::array<Vec3, 3> cell = {a.col(0) / n, a.col(1) / n, normal * (thickness_mm / nt)};
  double sum = 0;
  for (int c = 0; c < nt; ++c)
    for (int b = 0; b < n; ++b)
      for (int q = 0; q < n; ++q) {
        const Vec3 x = g.indexToPhysical(Vec3(i, j, k)) + a * Vec3((q + 0.5) / n - 0.5, (b + 0.5) / n - 0.5, 0) +
                       normal * (((c + 0.5) / nt - 0.5) * thickness_mm);
        sum += cells ? tissueSignal(m, o, x, 0.0, cell) : tissueSignal(m, o, x, 0.0);
      }
  return sum / (n * n * nt);
}

TEST(Random, StreamsAreReproducibleAndIndependent) {
  Random a(7, 1, 3), b(7, 1, 3), c(7, 1, 4);
  for (int i = 0; i < 100; ++i) {
    const double x = a.normal();
    EXPECT_EQ(x, b.normal());
    EXPECT_NE(x, c.normal());
  }
  Random r(1, 1, 0);
  double sum = 0, sum2 = 0, umin = 1, umax = 0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const double x = r.normal();
    sum += x;
    sum2 += x * x;
    const double u = r.uniform();
    umin = std::min(umin, u);
    umax = std::max(umax, u);
  }
  EXPECT_NEAR(sum / n, 0.0, 0.01);
  EXPECT_NEAR(sum2 / n, 1.0, 0.01);
  EXPECT_GT(umin, 0.0);
  EXPECT_LT(umax, 1.0);
}

TEST(MrImage, GridIsCentredOnTheTube) {
  const TubeModel m{TubeModelOptions{}};
  MrImageOptions o;
  o.rotation_deg = Vec3(10, 0, 20);
  const ImageGeometry g = imageGeometry(m, o);
  EXPECT_EQ(g.validate(), "");
  const Vec3 centre = g.indexToPhysical(Vec3(23.5, 23.5, 15.5));
  EXPECT_LT(centre.norm(), 1e-9);
  EXPECT_NEAR(g.direction.determinant(), 1.0, 1e-12);
}

TEST(MrImage, ShiftMovesTheGridNotTheTube) {
  // A sub-voxel shift places the tube elsewhere in its voxels: the grid moves by shift_mm,
  // and a slice's lumen area (partial volume) stays the tube's.
  const TubeModel m{TubeModelOptions{}};
  MrImageOptions o;
  o.rotation_deg = Vec3(10, 0, 20);
  o.shift_mm = Vec3(0.4, -0.7, 0.3);
  const ImageGeometry g = imageGeometry(m, o);
  EXPECT_LT((g.indexToPhysical(Vec3(23.5, 23.5, 15.5)) - o.shift_mm).norm(), 1e-9);
  o.rotation_deg = Vec3::Zero();
  o.frames = 1;
  o.snr = 0;
  o.flow_contrast = 0;
  o.bias_amplitude = 0;
  o.wall = o.bath = o.layer = 0;
  o.lumen = 1;
  double area[2];
  for (int shifted = 0; shifted < 2; ++shifted) {
    o.shift_mm = shifted ? Vec3(0.4, -0.7, 0) : Vec3::Zero();
    const ImageSeries s = renderCine(m, o, 1);
    double sum = 0;
    for (int j = 0; j < o.size[1]; ++j)
      for (int i = 0; i < o.size[0]; ++i) sum += s.frames[0].at(i, j, 16);
    area[shifted] = sum * o.spacing_mm.x() * o.spacing_mm.y();
  }
  EXPECT_NEAR(area[1], area[0], 1e-3 * area[0]);
  o.shift_mm.x() = NAN;
  EXPECT_NE(validate(o, m).find("image.shift_mm"), std::string::npos);
}

TEST(MrImage, PartialVolumeGivesTheLumenArea) {
  // Lumen 1, everything else 0: the sum of a slice times the pixel area is the lumen
  // cross-section averaged over the slice thickness.
  const TubeModel m{TubeModelOptions{}};
  MrImageOptions o = oneFrame();
  o.wall = o.bath = o.layer = 0;
  o.flow_contrast = 0;
  o.bias_amplitude = 0;
  o.snr = 0;
  const ImageSeries cine = renderCine(m, o, 1);
  const ImageF& f = cine.frames[0];
  const ImageGeometry& g = f.geometry;
  for (int k = 0; k < g.size[2]; ++k) {
    double sum = 0;
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i) sum += f.at(i, j, k);
    const double area = sum * g.spacing.x() * g.spacing.y();
    const double s = m.tubeCoordinates(g.indexToPhysical(Vec3(0, 0, k))).s_mm;
    double expected = 0;
    for (int q = 0; q < 30; ++q) {
      const double r = m.innerRadius_mm(s + ((q + 0.5) / 30 - 0.5) * 3.0, 0.0);
      expected += std::numbers::pi * r * r / 30;
    }
    EXPECT_NEAR(area / expected, 1.0, 0.004) << "slice " << k;
  }
}

TEST(MrImage, VoxelsAverageTheirSupportEvenWhenBentAndOblique) {
  // Brute force: every voxel averaged over the same sub-samples with the exact model
  // (no radius table, no single-material shortcut).
  TubeModelOptions mo;
  mo.tube.curvature_radius_mm = 120;
  const TubeModel m(mo);
  MrImageOptions o = oneFrame();
  o.size = {36, 36, 12};
  o.rotation_deg = Vec3(12, -7, 25);
  o.bias_amplitude = 0;
  o.snr = 0;
  o.in_plane_supersampling = 3;
  const ImageSeries cine = renderCine(m, o, 1);
  const ImageF& f = cine.frames[0];
  const ImageGeometry& g = f.geometry;
  const int nt = static_cast<int>(std::ceil(3.0 / o.through_plane_step_mm));
  int differing = 0;
  double worst = 0;
  for (int k = 0; k < 12; ++k)
    for (int j = 0; j < 36; ++j)
      for (int i = 0; i < 36; ++i) {
        const double d = std::abs(f.at(i, j, k) - voxelAverage(m, o, g, i, j, k, 3, nt, 3.0, true));
        worst = std::max(worst, d);
        differing += d > 2e-3;
      }
  // Lumen brightness is taken at the voxel centre for single-material voxels and the
  // radius table may move a sub-sample lying within 1e-5 mm of an interface.
  EXPECT_LT(differing, 36 * 36 * 12 / 1000);
  EXPECT_LT(worst, 0.02);
}

TEST(MrImage, PartialVolumeIsTheTissueShareOfTheVoxel) {
  // Oracle: each voxel of a straight tube along z averaged over 64 x 64 point samples (the
  // tissue's area share to ~0.02 mm). The renderer's 4 x 4 box-filtered sub-samples must
  // agree far better than 4 x 4 point samples do: those move an interface along a grid axis
  // only every 0.375 mm, and every voxel the interfaces cross is off by up to 1/8 of the
  // contrast.
  const TubeModel m{TubeModelOptions{}};
  MrImageOptions o = oneFrame();
  o.size = {20, 20, 1};
  o.bias_amplitude = 0;
  o.snr = 0;
  o.in_plane_supersampling = 4;
  const ImageSeries cine = renderCine(m, o, 1);
  const ImageF& f = cine.frames[0];
  const ImageGeometry& g = f.geometry;
  // In-plane n x n points, through the slice the renderer's own steps (the slice lies in
  // the collar, whose radius changes along the axis).
  const int nt = static_cast<int>(std::ceil(3.0 / o.through_plane_step_mm));
  const auto average = [&](int i, int j, int n) { return voxelAverage(m, o, g, i, j, 0, n, nt, 3.0, false); };
  double worst_filtered = 0, worst_points = 0, sum_filtered = 0, sum_points = 0;
  int edge_voxels = 0;
  for (int j = 0; j < 20; ++j)
    for (int i = 0; i < 20; ++i) {
      const double exact = average(i, j, 64);
      const double points = average(i, j, 4);
      if (std::abs(exact - average(i, j, 2)) < 1e-9) continue;  // (almost surely) one tissue only
      ++edge_voxels;
      const double df = std::abs(f.at(i, j, 0) - exact), dp = std::abs(points - exact);
      worst_filtered = std::max(worst_filtered, df), sum_filtered += df;
      worst_points = std::max(worst_points, dp), sum_points += dp;
    }
  ASSERT_GT(edge_voxels, 40);
  EXPECT_LT(worst_filtered, 0.01);  // measured 0.006; 4 x 4 points: 0.037
  EXPECT_LT(sum_filtered, 0.25 * sum_points);
}

TEST(MrImage, PartialVolumeAtTheSeedProtocolsCoarseCells) {
  // The seed protocol's pixels (1.8 x 2.5 mm) with 3 x 3 cells of 0.6 x 0.83 mm: each cell
  // must take the share of its box beyond each interface, not a linear ramp across its
  // extent (a cell's ramp is off by up to 1/8 of the contrast at a diagonal interface).
  // Oracle: 96 x 96 points per voxel. Measured worst 0.0016; the linear ramp gave 0.0084.
  const TubeModel m{TubeModelOptions{}};
  MrImageOptions o = oneFrame();
  o.size = {20, 14, 1};
  o.spacing_mm = Vec3(1.8, 2.5, 20.0);
  o.slice_thickness_mm = 8.0;
  o.bias_amplitude = 0;
  o.snr = 0;
  o.in_plane_supersampling = 3;
  const ImageSeries cine = renderCine(m, o, 1);
  const ImageF& f = cine.frames[0];
  const int nt = static_cast<int>(std::ceil(8.0 / o.through_plane_step_mm));
  double worst = 0, sum = 0;
  int edge_voxels = 0;
  for (int j = 0; j < o.size[1]; ++j)
    for (int i = 0; i < o.size[0]; ++i) {
      const double exact = voxelAverage(m, o, f.geometry, i, j, 0, 96, nt, 8.0, false);
      if (std::abs(exact - voxelAverage(m, o, f.geometry, i, j, 0, 2, nt, 8.0, false)) < 1e-9) continue;
      ++edge_voxels;
      const double d = std::abs(f.at(i, j, 0) - exact);
      worst = std::max(worst, d), sum += d;
    }
  ASSERT_GT(edge_voxels, 30);
  // Measured 0.0016 (mean 0.0006); the linear ramp: 0.0084 (mean 0.0048).
  EXPECT_LT(worst, 0.003) << "mean " << sum / edge_voxels;
}

TEST(MrImage, NoiseIsRicianWithTheRequestedSnr) {
  const TubeModel m{TubeModelOptions{}};
  MrImageOptions o = oneFrame();
  o.size = {56, 56, 8};
  o.snr = 12.5;
  const ImageSeries cine = renderCine(m, o, 42);
  const ImageF& f = cine.frames[0];
  // Air (signal 0): magnitude of complex Gaussian noise, Rayleigh.
  double m1 = 0, m2 = 0;
  int n = 0;
  for (int k = 0; k < 8; ++k)
    for (int j = 0; j < 56; ++j)
      for (int i = 0; i < 56; ++i)
        if (m.tubeCoordinates(f.geometry.indexToPhysical(Vec3(i, j, k))).r_mm > o.bath_radius_mm + 2) {
          m1 += f.at(i, j, k);
          m2 += double(f.at(i, j, k)) * f.at(i, j, k);
          ++n;
        }
  ASSERT_GT(n, 2000);
  const double sigma = std::sqrt(m2 / n / 2);
  EXPECT_NEAR(sigma / noiseSigma(o), 1.0, 0.03);
  EXPECT_NEAR(m1 / n / sigma, std::sqrt(std::numbers::pi / 2), 0.02);
}

TEST(MrImage, BiasFieldSpansTheRequestedAmplitude) {
  const TubeModel m{TubeModelOptions{}};
  MrImageOptions o = oneFrame();
  o.bias_amplitude = 0.2;
  o.snr = 0;
  const ImageSeries cine = renderCine(m, o, 1);
  const ImageF& f = cine.frames[0];
  const BiasField b = biasField(f.geometry, o);
  double lo = 10, hi = -10;
  int checked = 0;
  for (int k = 0; k < 6; ++k)
    for (int j = 0; j < 40; ++j)
      for (int i = 0; i < 40; ++i) {
        const Vec3 x = f.geometry.indexToPhysical(Vec3(i, j, k));
        lo = std::min(lo, b(x));
        hi = std::max(hi, b(x));
        const double r = m.tubeCoordinates(x).r_mm;
        if (r > 16 && r < o.bath_radius_mm - 3) {
          EXPECT_NEAR(f.at(i, j, k) / (o.bath * b(x)), 1.0, 1e-6);
          ++checked;
        }
      }
  EXPECT_GT(checked, 1000);
  EXPECT_NEAR(lo, 0.8, 1e-12);
  EXPECT_NEAR(hi, 1.2, 1e-12);
}

TEST(MrImage, LumenFollowsTheFlow) {
  const TubeModel m{TubeModelOptions{}};
  MrImageOptions o;
  o.size = {16, 16, 2};
  o.frames = 8;
  o.bias_amplitude = 0;
  o.snr = 0;
  const ImageSeries cine = renderCine(m, o, 1);
  for (int f = 0; f < 8; ++f) {
    const Vec3 x = cine.frames[f].geometry.indexToPhysical(Vec3(7.5, 7.5, 0));
    const double s = m.tubeCoordinates(x).s_mm;
    EXPECT_NEAR(cine.frames[f].at(7, 7, 0), 1.0 + 0.2 * m.flowPhase(s, cine.time_s[f]), 1e-3);
    EXPECT_DOUBLE_EQ(cine.time_s[f], f * 0.1);
  }
}

TEST(MrImage, SameResultAtAnyThreadCount) {
  const TubeModel m{TubeModelOptions{}};
  MrImageOptions o = oneFrame();
  o.frames = 2;
  ImageSeries one, two;
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    one = renderCine(m, o, 5);
  }
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
    two = renderCine(m, o, 5);
  }
  EXPECT_EQ(one.frames[1].data, two.frames[1].data);
  const ImageSeries other = renderCine(m, o, 6);
  EXPECT_NE(one.frames[1].data, other.frames[1].data);
}

TEST(MrImage, BadOptionsAreRejected) {
  const TubeModel m{TubeModelOptions{}};
  MrImageOptions o;
  o.bath_radius_mm = 10;
  EXPECT_NE(validate(o, m).find("image.bath_radius_mm"), std::string::npos);
  EXPECT_THROW(renderCine(m, o, 1), InvalidOption);
  o = {};
  o.spacing_mm.x() = -1;
  EXPECT_NE(validate(o, m).find("image.spacing_mm"), std::string::npos);
  EXPECT_EQ(validate(MrImageOptions{}, m), "");
}

}  // namespace
}  // namespace arteria::phantom
