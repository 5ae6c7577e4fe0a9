#include "distance/distance_volume.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <Eigen/Geometry>
#include <random>

#include "core/error.hpp"
#include "distance/test_surfaces.hpp"

namespace arteria {
namespace {

// An oblique, anisotropic grid around the origin.
ImageGeometry obliqueGrid(std::array<int, 3> size, Vec3 spacing) {
  ImageGeometry g;
  g.size = size;
  g.spacing = spacing;
  g.direction = Eigen::AngleAxisd(0.4, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  g.origin = -g.direction * spacing.asDiagonal() * Vec3(size[0] - 1, size[1] - 1, size[2] - 1) / 2.0;
  return g;
}

void expectMatchesQueries(const SignedDistanceField& f, const ImageF& volume, double band) {
  const ImageGeometry& g = volume.geometry;
  std::size_t exact = 0;
  for (int k = 0; k < g.size[2]; ++k)
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i) {
        const double d = f.query(g.indexToPhysical(Vec3(i, j, k))).distance;
        const float v = volume.at(i, j, k);
        if (std::abs(d) <= band) {
          ASSERT_EQ(v, static_cast<float>(d)) << i << " " << j << " " << k;
          ++exact;
        } else {
          ASSERT_EQ(std::abs(v), static_cast<float>(band)) << i << " " << j << " " << k;
          // Beyond the band the sign is the voxel's own where it is constant off the surface.
          if (f.signRule() == SignRule::WindingNumber ||
              (f.topology().closed() && f.topology().consistentlyOriented())) {
            ASSERT_EQ(v < 0, d < 0) << i << " " << j << " " << k;
          }
        }
      }
  EXPECT_GT(exact, 0u);
}

TEST(DistanceVolume, SphereOnObliqueAnisotropicGridFullAndNarrowBand) {
  SignedDistanceField f(test_surfaces::sphere(10, 32, 64));
  const ImageGeometry g = obliqueGrid({37, 29, 23}, Vec3(0.7, 0.9, 1.3));
  DistanceVolumeSummary summary;
  const ImageF full = signedDistanceVolume(f, g, {}, &summary);
  EXPECT_EQ(summary.exact_voxels, g.voxelCount());
  EXPECT_EQ(summary.sign, SignRule::WindingNumber);
  expectMatchesQueries(f, full, INFINITY);
  // Against the analytic sphere at one voxel.
  const Vec3 p = g.indexToPhysical(Vec3(3, 4, 5));
  EXPECT_NEAR(full.at(3, 4, 5), p.norm() - 10, 0.05);

  DistanceVolumeOptions narrow;
  narrow.band_mm = 2.0;
  const ImageF band = signedDistanceVolume(f, g, narrow, &summary);
  EXPECT_GT(summary.clamped_voxels, 0u);
  EXPECT_EQ(summary.exact_voxels + summary.clamped_voxels, g.voxelCount());
  expectMatchesQueries(f, band, 2.0);
}

TEST(DistanceVolume, ClosedSurfaceWithPseudonormalsAndDegenerateSoup) {
  SignedDistanceOptions pseudo;
  pseudo.sign = SignRule::Pseudonormal;
  SignedDistanceField f(test_surfaces::torus(8, 2.5, 48, 16), pseudo);
  const ImageGeometry g = obliqueGrid({40, 40, 20}, Vec3(0.6, 0.6, 0.8));
  DistanceVolumeOptions narrow;
  narrow.band_mm = 1.0;
  expectMatchesQueries(f, signedDistanceVolume(f, g, narrow), 1.0);
  // Slivers, zero-area and repeated triangles beside a torus (unsigned: only distances).
  TriangleMesh soup = test_surfaces::torus(8, 2.5, 24, 10);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-9, 9);
  for (int t = 0; t < 60; ++t) {
    const Vec3 a(u(rng), u(rng), 0.3 * u(rng));
    const Vec3 b = a + Vec3(0.2 * u(rng), 0.2 * u(rng), 0.1 * u(rng));
    const int base = static_cast<int>(soup.points.size());
    soup.points.push_back(a);
    soup.points.push_back(b);
    soup.points.push_back(t % 2 ? Vec3(a + 0.5 * (b - a) + Vec3(1e-9, -1e-9, 0))
                                : Vec3(a + 0.25 * (b - a)));
    soup.cells.push_back({base, base + 1, base + 2});
  }
  SignedDistanceOptions plain;
  plain.sign = SignRule::Unsigned;
  plain.reject_non_manifold = false;
  SignedDistanceField s(soup, plain);
  expectMatchesQueries(s, signedDistanceVolume(s, g), INFINITY);
  expectMatchesQueries(s, signedDistanceVolume(s, g, narrow), 1.0);
}

TEST(DistanceVolume, OpenTubePseudonormalSignPerVoxel) {
  TriangleMesh tube = test_surfaces::tube(4, 12, 32, 6);
  for (auto& p : tube.points) p.z() -= 6;
  SignedDistanceField f(tube);
  const ImageGeometry g = obliqueGrid({24, 26, 30}, Vec3(0.5, 0.5, 0.6));
  expectMatchesQueries(f, signedDistanceVolume(f, g), INFINITY);
  DistanceVolumeOptions narrow;
  narrow.band_mm = 1.5;
  expectMatchesQueries(f, signedDistanceVolume(f, g, narrow), 1.5);
}

TEST(DistanceVolume, BitIdenticalAtAnyThreadCountAndValidatesOptions) {
  SignedDistanceField f(test_surfaces::torus(8, 2.5, 48, 16));
  const ImageGeometry g = obliqueGrid({40, 40, 20}, Vec3(0.6, 0.6, 0.8));
  DistanceVolumeOptions narrow;
  narrow.band_mm = 1.0;
  ImageF one;
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
    one = signedDistanceVolume(f, g, narrow);
  }
  EXPECT_EQ(one.data, signedDistanceVolume(f, g, narrow).data);
  narrow.band_mm = -1;
  EXPECT_THROW(signedDistanceVolume(f, g, narrow), InvalidOption);
  ImageGeometry bad = g;
  bad.spacing[1] = 0;
  EXPECT_THROW(signedDistanceVolume(f, bad), InvalidInput);
  int calls = 0;
  EXPECT_THROW(signedDistanceVolume(f, g, {}, nullptr, [&](double, std::string_view) { return ++calls < 2; }),
               Cancelled);
}

}  // namespace
}  // namespace arteria
