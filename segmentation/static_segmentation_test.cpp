#include "segmentation/static_segmentation.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>
#include <limits>
#include <map>
#include <random>

#include "core/error.hpp"
#include "segmentation/cylinder_template.hpp"
#include "segmentation/surface_check.hpp"
#include "segmentation/test_grid.hpp"

namespace arteria::segmentation {
namespace {

// Rician-free but realistic enough: Gaussian noise of sigma `noise` and a linear bias of
// ±`bias` across x, deterministic (fixed seed).
void addNoiseAndBias(ImageF& image, double noise, double bias) {
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, 1.0);
  const ImageGeometry& g = image.geometry;
  const double half = 0.5 * (g.size[0] - 1) * g.spacing.x();
  for (int k = 0; k < g.size[2]; ++k)
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i) {
        const double x = g.indexToPhysical(Vec3(i, j, k)).x();
        float& v = image.at(i, j, k);
        v = static_cast<float>(v * (1.0 + bias * x / half) + noise * n(rng));
      }
}

// A bright ball (1.0) in a darker background (0.2), partial volume by 5×5×5 samples.
ImageF ballImage(const ImageGeometry& g, const Vec3& centre, double radius) {
  ImageF image(g, 1, 0.0f);
  const int s = 5;
  for (int k = 0; k < g.size[2]; ++k)
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i) {
        int in = 0;
        for (int c = 0; c < s; ++c)
          for (int b = 0; b < s; ++b)
            for (int a = 0; a < s; ++a) {
              const Vec3 q(i + (a + 0.5) / s - 0.5, j + (b + 0.5) / s - 0.5, k + (c + 0.5) / s - 0.5);
              in += (g.indexToPhysical(q) - centre).norm() < radius;
            }
        const double f = in / double(s * s * s);
        image.at(i, j, k) = static_cast<float>(0.2 + 0.8 * f);
      }
  return image;
}

// Dice of `label` against the voxels whose centre satisfies `inside`.
template <class Inside>
double dice(const LabelImage& label, Inside inside) {
  const ImageGeometry& g = label.geometry;
  double both = 0, a = 0, b = 0;
  for (int k = 0; k < g.size[2]; ++k)
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i) {
        const bool t = inside(g.indexToPhysical(Vec3(i, j, k)));
        const bool l = label.at(i, j, k) != 0;
        both += t && l, a += t, b += l;
      }
  return 2 * both / (a + b);
}

// Points on the border of a mesh (edges used by one triangle).
std::vector<bool> borderNodes(const TriangleMesh& m) {
  std::map<std::pair<int, int>, int> edges;
  for (const auto& c : m.cells)
    for (int q = 0; q < 3; ++q) ++edges[{std::min(c[q], c[(q + 1) % 3]), std::max(c[q], c[(q + 1) % 3])}];
  std::vector<bool> border(m.points.size(), false);
  for (const auto& [e, n] : edges)
    if (n == 1) border[e.first] = border[e.second] = true;
  return border;
}

double meanEdge(const TriangleMesh& m) {
  double sum = 0;
  for (const auto& c : m.cells)
    for (int q = 0; q < 3; ++q) sum += (m.points[c[q]] - m.points[c[(q + 1) % 3]]).norm();
  return sum / (3.0 * m.cells.size());
}

// Signed volume (divergence theorem): positive when the normals point outward.
double signedVolume(const TriangleMesh& m) {
  double v = 0;
  for (const auto& c : m.cells) v += m.points[c[0]].dot(m.points[c[1]].cross(m.points[c[2]])) / 6.0;
  return v;
}

TEST(GrowLumen, BallWithNoiseAndBias) {
  const ImageGeometry g = testing::centredGrid({32, 32, 32}, Vec3(1.5, 1.5, 1.5));
  const Vec3 centre(0.7, -0.4, 0.3);
  const double radius = 12.0;
  ImageF image = ballImage(g, centre, radius);
  addNoiseAndBias(image, 0.05, 0.1);
  const GrowResult grown = growLumen(image, centre + Vec3(3, -2, 1));
  EXPECT_TRUE(grown.summary.stopped_growing);
  EXPECT_NEAR(grown.summary.lumen_level, 1.0, 0.1);
  const double d = dice(grown.label, [&](const Vec3& p) { return (p - centre).norm() < radius; });
  EXPECT_GE(d, 0.97);  // measured 0.987

  const TriangleMesh mesh = lumenSurface(grown.fraction, {1.5});
  EXPECT_EQ(checkManifoldSurface(mesh), "");
  for (bool b : borderNodes(mesh)) ASSERT_FALSE(b) << "a ball inside the image gives a closed surface";
  EXPECT_GT(signedVolume(mesh), 0.0) << "normals must point out of the lumen";
  EXPECT_NEAR(meanEdge(mesh), 1.5, 0.3);
  double sum = 0, signed_sum = 0;
  for (const Vec3& p : mesh.points) {
    const double e = (p - centre).norm() - radius;
    sum += std::abs(e), signed_sum += e;
  }
  const double n = static_cast<double>(mesh.points.size());
  std::printf("ball: dice %.4f, surface mean |d| %.3f mm, signed %+.3f mm, %zu nodes\n", d, sum / n,
              signed_sum / n, mesh.points.size());
  EXPECT_LT(sum / n, 0.26);  // measured 0.239 mm (0.265 without the registration passes)
  GrowOptions plain;
  plain.registration_passes = 0;
  const TriangleMesh unregistered = lumenSurface(growLumen(image, centre + Vec3(3, -2, 1), plain).fraction, {1.5});
  double u = 0;
  for (const Vec3& p : unregistered.points) u += std::abs((p - centre).norm() - radius);
  std::printf("ball without registration: surface mean |d| %.3f mm\n", u / unregistered.points.size());
}

// Mean |r − R| and mean r − R (mm) of the nodes of `mesh` off its border, and its border
// node count.
struct TubeError {
  double mean_abs = 0, mean_signed = 0;
  int border = 0;
};
TubeError tubeError(const TriangleMesh& mesh, const Cylinder& cylinder) {
  const std::vector<bool> border = borderNodes(mesh);
  TubeError e;
  int n = 0;
  for (std::size_t v = 0; v < mesh.points.size(); ++v) {
    if (border[v]) {
      ++e.border;
      continue;
    }
    const double d = cylinder.radial_mm(mesh.points[v]) - cylinder.radius_mm;
    e.mean_abs += std::abs(d), e.mean_signed += d, ++n;
  }
  e.mean_abs /= n, e.mean_signed /= n;
  return e;
}

TEST(GrowLumen, TubeWithDarkWallAndBrightBath) {
  // The phantom's contrast: lumen 1.0, wall 0.1 (1 mm), bath 0.8 — a bright bath behind a
  // thin dark wall is where a threshold growth leaks if anything does.
  const ImageGeometry g = testing::centredGrid({40, 40, 24}, Vec3(1.5, 1.5, 3.0));
  const Cylinder cylinder{Vec3(0.3, -0.2, -30), Vec3(-0.4, 0.5, 30), 9.25};
  TissueIntensities levels;
  levels.lumen = 1.0, levels.wall = 0.1, levels.bath = 0.8;
  ImageF image = makeCylinderImage(g, cylinder, levels);
  addNoiseAndBias(image, 0.05, 0.1);
  auto inside = [&](const Vec3& p) { return cylinder.radial_mm(p) < 9.25; };
  const GrowResult grown = growLumen(image, Vec3(1, 1, 5));
  const double d = dice(grown.label, inside);
  EXPECT_GE(d, 0.97);  // measured 0.984

  const TriangleMesh mesh = lumenSurface(grown.fraction, {1.5});
  EXPECT_EQ(checkManifoldSurface(mesh), "");
  const TubeError e = tubeError(mesh, cylinder);
  EXPECT_GT(e.border, 0) << "the tube leaves the image: its surface is open there";
  EXPECT_LT(e.mean_abs, 0.22);  // measured 0.194 mm

  // The registration passes are what places the edge: without them (the smoothed voxel
  // label's 0.5 level) the surface is further off.
  GrowOptions plain;
  plain.registration_passes = 0;
  const GrowResult unregistered = growLumen(image, Vec3(1, 1, 5), plain);
  const TubeError u = tubeError(lumenSurface(unregistered.fraction, {1.5}), cylinder);
  std::printf("tube: %d iterations, %zu -> %zu voxels, lumen %.3f, background %.3f; dice %.4f, "
              "surface mean |dr| %.3f mm, signed %+.3f mm; without registration dice %.4f, %.3f mm, "
              "signed %+.3f mm\n",
              grown.summary.iterations, grown.summary.seed_voxels, grown.summary.voxels,
              grown.summary.lumen_level, grown.summary.background_level, d, e.mean_abs, e.mean_signed,
              dice(unregistered.label, inside), u.mean_abs, u.mean_signed);
  EXPECT_LT(e.mean_abs, u.mean_abs);

  // Outward normals: every triangle's normal points away from the axis.
  int outward = 0;
  for (const auto& c : mesh.cells) {
    const Vec3 a = mesh.points[c[0]], b = mesh.points[c[1]], f = mesh.points[c[2]];
    const Vec3 centroid = (a + b + f) / 3.0;
    const Vec3 axis_point = cylinder.start_mm + cylinder.axis() * cylinder.axial_mm(centroid);
    outward += (b - a).cross(f - a).dot(centroid - axis_point) > 0;
  }
  EXPECT_EQ(outward, static_cast<int>(mesh.cells.size()));
}

TEST(GrowLumen, SameResultAtAnyThreadCount) {
  const ImageGeometry g = testing::centredGrid({24, 24, 24}, Vec3(1.5, 1.5, 1.5));
  ImageF image = ballImage(g, Vec3::Zero(), 8.0);
  addNoiseAndBias(image, 0.05, 0.1);
  GrowResult one, two;
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    one = growLumen(image, Vec3::Zero());
  }
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
    two = growLumen(image, Vec3::Zero());
  }
  EXPECT_EQ(one.label.data, two.label.data);
  EXPECT_EQ(one.fraction.data, two.fraction.data);
}

TEST(GrowLumen, BadInputIsRefused) {
  const ImageGeometry g = testing::centredGrid({24, 24, 24}, Vec3(1.5, 1.5, 1.5));
  ImageF image = ballImage(g, Vec3::Zero(), 8.0);
  EXPECT_THROW(growLumen(image, Vec3(0, 0, 40)), InvalidInput);   // outside the image
  EXPECT_THROW(growLumen(image, Vec3(15, 15, 15)), InvalidInput);  // in the dark background
  ImageF flat(g, 1, 1.0f);
  EXPECT_THROW(growLumen(flat, Vec3::Zero()), InvalidInput);  // nothing to grow into or stop it
  ImageF nan = image;
  nan.data[5] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(growLumen(nan, Vec3::Zero()), InvalidInput);
  ImageF vector(g, 3, 0.0f);
  EXPECT_THROW(growLumen(vector, Vec3::Zero()), InvalidInput);
  GrowOptions bad;
  bad.growth_step_mm = 0;
  EXPECT_THROW(growLumen(image, Vec3::Zero(), bad), InvalidOption);
}

TEST(LumenSurface, NoCrossingIsRefused) {
  const ImageGeometry g = testing::centredGrid({8, 8, 8}, Vec3(1, 1, 1));
  EXPECT_THROW(lumenSurface(ImageF(g, 1, 0.0f)), InvalidInput);
  EXPECT_THROW(lumenSurface(ImageF(g, 1, 0.2f), {0.0}), InvalidOption);
}

TEST(ParsePoint, ThreeNumbers) {
  EXPECT_EQ(parsePoint("1,-2.5,3", "--seed"), Vec3(1, -2.5, 3));
  EXPECT_THROW(parsePoint("1,2", "--seed"), InvalidOption);
  EXPECT_THROW(parsePoint("1,2,x", "--seed"), InvalidOption);
  EXPECT_THROW(parsePoint("1,2,3,4", "--seed"), InvalidOption);
}

}  // namespace
}  // namespace arteria::segmentation
