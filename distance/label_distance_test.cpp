#include "distance/label_distance.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>

#include "core/error.hpp"

namespace arteria {
namespace {

namespace fs = std::filesystem;

LabelImage blobs(std::array<int, 3> size, Vec3 spacing, unsigned seed) {
  ImageGeometry g;
  g.size = size;
  g.spacing = spacing;
  g.origin = Vec3(-3, 1, 7);
  LabelImage img(g, 1, 0);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  // A few ellipsoids plus isolated voxels: curved boundaries, thin parts, single points.
  for (int e = 0; e < 4; ++e) {
    const Vec3 c(u(rng) * size[0], u(rng) * size[1], u(rng) * size[2]);
    const Vec3 r(2 + 6 * u(rng), 2 + 6 * u(rng), 2 + 4 * u(rng));
    for (int k = 0; k < size[2]; ++k)
      for (int j = 0; j < size[1]; ++j)
        for (int i = 0; i < size[0]; ++i)
          if ((Vec3(i, j, k) - c).cwiseQuotient(r).squaredNorm() < 1) img.at(i, j, k) = 1 + e;
  }
  for (int n = 0; n < 5; ++n) img.at(rng() % size[0], rng() % size[1], rng() % size[2]) = 9;
  return img;
}

std::vector<double> readRaw(const fs::path& p, std::size_t n) {
  std::vector<double> v(n);
  std::ifstream in(p, std::ios::binary);
  in.read(reinterpret_cast<char*>(v.data()), static_cast<std::streamsize>(n * sizeof(double)));
  EXPECT_TRUE(in.good()) << p;
  return v;
}

TEST(LabelDistance, MatchesScipyWithAnisotropicSpacing) {
  const fs::path dir = fs::temp_directory_path() / ("arteria_edt_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  for (const Vec3& spacing : {Vec3(0.7, 1.3, 2.1), Vec3(1, 1, 1), Vec3(2.5, 0.4, 0.9)}) {
    const LabelImage img = blobs({41, 33, 27}, spacing, 7);
    {
      std::ofstream out(dir / "labels.raw", std::ios::binary);
      out.write(reinterpret_cast<const char*>(img.data.data()), static_cast<std::streamsize>(img.data.size()));
    }
    const std::string cmd = std::string(ARTERIA_SYSTEM_PYTHON) + " " + ARTERIA_SOURCE_DIR +
                            "/tests/oracles/sdf_edt.py " + (dir / "labels.raw").string() + " 41 33 27 " +
                            std::to_string(spacing[0]) + " " + std::to_string(spacing[1]) + " " +
                            std::to_string(spacing[2]) + " " + (dir / "unsigned.raw").string() + " " +
                            (dir / "signed.raw").string();
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    const std::vector<double> ref_unsigned = readRaw(dir / "unsigned.raw", img.data.size());
    const std::vector<double> ref_signed = readRaw(dir / "signed.raw", img.data.size());
    const ImageD mine_unsigned = distanceTransform(img);
    const ImageD mine_signed = signedDistanceFromLabels(img);
    double worst = 0;
    for (std::size_t v = 0; v < img.data.size(); ++v) {
      worst = std::max(worst, std::abs(mine_unsigned.data[v] - ref_unsigned[v]));
      worst = std::max(worst, std::abs(mine_signed.data[v] - ref_signed[v]));
      ASSERT_EQ(mine_signed.data[v] < 0, img.data[v] != 0);
    }
    EXPECT_LT(worst, 1e-6) << "spacing " << spacing.transpose();
  }
  fs::remove_all(dir);
}

TEST(LabelDistance, MatchesBruteForceOnTinyImageAndIsDeterministic) {
  const LabelImage img = blobs({9, 7, 6}, Vec3(0.5, 1.5, 1.1), 3);
  const ImageD d = signedDistanceFromLabels(img);
  const auto& g = img.geometry;
  for (int k = 0; k < 6; ++k)
    for (int j = 0; j < 7; ++j)
      for (int i = 0; i < 9; ++i) {
        const bool in = img.at(i, j, k) != 0;
        double best = INFINITY;
        for (int c = 0; c < 6; ++c)
          for (int b = 0; b < 7; ++b)
            for (int a = 0; a < 9; ++a)
              if ((img.at(a, b, c) != 0) != in)
                best = std::min(best, Vec3((a - i) * g.spacing[0], (b - j) * g.spacing[1], (c - k) * g.spacing[2]).norm());
        EXPECT_NEAR(d.at(i, j, k), in ? -best : best, 1e-12);
      }
  const LabelImage big = blobs({64, 48, 40}, Vec3(0.8, 0.8, 1.6), 5);
  ImageD one;
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
    one = signedDistanceFromLabels(big);
  }
  EXPECT_EQ(one.data, signedDistanceFromLabels(big).data);
}

TEST(LabelDistance, RejectsImagesWithoutBothSides) {
  ImageGeometry g;
  g.size = {4, 4, 4};
  EXPECT_THROW(signedDistanceFromLabels(LabelImage(g, 1, 0)), InvalidInput);
  EXPECT_THROW(signedDistanceFromLabels(LabelImage(g, 1, 1)), InvalidInput);
  EXPECT_THROW(distanceTransform(LabelImage(g, 1, 0)), InvalidInput);
  EXPECT_EQ(distanceTransform(LabelImage(g, 1, 1)).data, std::vector<double>(64, 0.0));
}

}  // namespace
}  // namespace arteria
