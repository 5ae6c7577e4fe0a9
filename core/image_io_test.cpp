// NIfTI and MetaImage IO against independent oracles: nibabel (tests/oracles/nifti_oracle.py)
// for NIfTI in both directions, and ITK (through plastimatch) for the geometry of files we
// write; hand-made broken files for the error paths.
#include "core/image_io.hpp"

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <tbb/global_control.h>
#include <unistd.h>
#include <zlib.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

#include "core/error.hpp"

namespace arteria {
namespace {

namespace fs = std::filesystem;

class ImageIoTest : public ::testing::Test {
 protected:
  // nibabel-written files (tests/oracles/nifti_oracle.py make), made once for the suite.
  static fs::path nibabelFiles();
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("arteria-imageio-" + std::string(info->name()) + "-" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }
  fs::path dir_;
};

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void spit(const fs::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::string run(const std::string& command) {
  std::string out;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (!pipe) return out;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, pipe)) > 0) out.append(buf, n);
  const int status = pclose(pipe);
  EXPECT_EQ(status, 0) << command << "\n" << out;
  return out;
}

std::string oracle() {
  return std::string(ARTERIA_SYSTEM_PYTHON) + " " + ARTERIA_SOURCE_DIR + "/tests/oracles/nifti_oracle.py";
}

std::vector<double> readF64(const fs::path& p) {
  const std::string bytes = slurp(p);
  std::vector<double> v(bytes.size() / sizeof(double));
  std::memcpy(v.data(), bytes.data(), v.size() * sizeof(double));
  return v;
}

Mat3 rotation(const Vec3& axis, double degrees) {
  return Eigen::AngleAxisd(degrees * M_PI / 180.0, axis.normalized()).toRotationMatrix();
}

// An oblique, anisotropic image with distinct values everywhere.
ImageF obliqueImage(int components = 1, std::array<int, 3> size = {9, 7, 5}) {
  ImageGeometry g;
  g.size = size;
  g.spacing = Vec3(0.6, 1.3, 2.2);
  g.origin = Vec3(-41.5, 17.25, 63.0);
  g.direction = rotation(Vec3(2, -1, 3), 33);
  ImageF image(g, components);
  for (std::size_t i = 0; i < image.data.size(); ++i)
    image.data[i] = static_cast<float>(std::sin(0.37 * static_cast<double>(i)) * 500.0 + 0.25 * i);
  return image;
}

// The RAS affine nibabel must report for geometry g.
Eigen::Matrix4d rasAffine(const ImageGeometry& g) {
  Eigen::Matrix4d a = Eigen::Matrix4d::Identity();
  const Mat3 flip = Vec3(-1, -1, 1).asDiagonal();
  a.topLeftCorner<3, 3>() = flip * g.direction * g.spacing.asDiagonal();
  a.topRightCorner<3, 1>() = flip * g.origin;
  return a;
}

Eigen::Matrix4d matrixOf(const nlohmann::json& j) {
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = j[r][c].get<double>();
  return m;
}

// One nibabel process for all files (its start-up dominates the test time).
std::vector<nlohmann::json> inspect(const std::vector<fs::path>& files) {
  std::string command = oracle() + " inspect";
  for (const auto& f : files) command.append(" ").append(f.string());
  std::istringstream lines(run(command));
  std::vector<nlohmann::json> out;
  for (std::string line; std::getline(lines, line);) out.push_back(nlohmann::json::parse(line));
  EXPECT_EQ(out.size(), files.size());
  out.resize(files.size());
  return out;
}

nlohmann::json inspect(const fs::path& file) { return inspect(std::vector<fs::path>{file}).front(); }

void expectGeometry(const ImageGeometry& got, const nlohmann::json& want, const std::string& what) {
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(got.origin[a], want["origin"][a].get<double>(), 1e-4) << what << " origin " << a;
    EXPECT_NEAR(got.spacing[a], want["spacing"][a].get<double>(), 1e-5) << what << " spacing " << a;
    for (int b = 0; b < 3; ++b)
      EXPECT_NEAR(got.direction(a, b), want["direction"][a][b].get<double>(), 1e-5)
          << what << " direction " << a << "," << b;
    EXPECT_EQ(got.size[a], want["size"][a].get<int>()) << what;
  }
  EXPECT_EQ(got.dimension, want["dimension"].get<int>()) << what;
}

void expectValues(const std::vector<float>& got, const std::vector<double>& want, const std::string& what) {
  ASSERT_EQ(got.size(), want.size()) << what;
  std::size_t bad = 0;
  for (std::size_t i = 0; i < got.size(); ++i) {
    const double tolerance = 1e-6 * std::max(1.0, std::abs(want[i]));
    const bool same = (std::isnan(want[i]) && std::isnan(got[i])) ||
                      std::abs(static_cast<double>(got[i]) - static_cast<float>(want[i])) <= tolerance;
    if (!same && bad++ < 3) ADD_FAILURE() << what << " voxel " << i << ": " << got[i] << " vs " << want[i];
  }
  EXPECT_EQ(bad, 0u) << what;
}

bool contains(const std::vector<std::string>& warnings, const std::string& word) {
  for (const auto& w : warnings)
    if (w.find(word) != std::string::npos) return true;
  return false;
}

fs::path ImageIoTest::nibabelFiles() {
  static const fs::path dir = [] {
    const fs::path d = fs::temp_directory_path() / ("arteria-imageio-nibabel-" + std::to_string(getpid()));
    fs::remove_all(d);
    fs::create_directories(d);
    run(oracle() + " make " + d.string());
    std::atexit([] {
      std::error_code ec;
      fs::remove_all(fs::temp_directory_path() / ("arteria-imageio-nibabel-" + std::to_string(getpid())), ec);
    });
    return d;
  }();
  return dir;
}

// --- nibabel writes, we read -------------------------------------------------------------

TEST_F(ImageIoTest, ReadsNibabelFilesWithTheirLpsGeometryAndValues) {
  const fs::path files = nibabelFiles();
  const auto manifest = nlohmann::json::parse(slurp(files / "manifest.json"));
  ASSERT_GE(manifest.size(), 20u);
  for (const auto& c : manifest) {
    const std::string name = c["file"];
    SCOPED_TRACE(name);
    ImageFileInfo info;
    std::vector<float> values;
    ImageGeometry geometry;
    if (c["frames"].get<int>() > 1) {
      const ImageSeries series = readSeries(files / name, &info);
      ASSERT_EQ(series.frameCount(), c["frames"].get<std::size_t>());
      for (std::size_t t = 0; t < series.frameCount(); ++t) {
        values.insert(values.end(), series.frames[t].data.begin(), series.frames[t].data.end());
        EXPECT_NEAR(series.time_s[t], c["times"][t].get<double>(), 1e-6);
      }
      geometry = series.geometry();
      EXPECT_THROW(readImage(files / name), InvalidInput);
    } else {
      const ImageF image = readImage(files / name, &info);
      values = image.data;
      geometry = image.geometry;
      EXPECT_EQ(image.components, c["components"].get<int>());
      EXPECT_THROW(readSeries(files / name), InvalidInput);
    }
    expectGeometry(geometry, c, name);
    expectValues(values, readF64(files / (name + ".f64")), name);
    EXPECT_EQ(info.format, c["format"].get<std::string>());
    EXPECT_EQ(info.components, c["components"].get<int>());
    if (c["warning"].is_null()) {
      EXPECT_TRUE(info.warnings.empty()) << info.warnings.front();
    } else {
      EXPECT_TRUE(contains(info.warnings, c["warning"].get<std::string>()));
    }
  }
}

TEST_F(ImageIoTest, ReportsStoredPixelTypeAndScaling) {
  const fs::path files = nibabelFiles();
  ImageFileInfo info;
  readImage(files / "scaled_int16.nii", &info);
  EXPECT_EQ(info.pixel_type, PixelType::Int16);
  EXPECT_DOUBLE_EQ(info.scl_slope, 0.5);
  EXPECT_DOUBLE_EQ(info.scl_inter, -10.0);
  readImage(files / "dtype_uint64.nii", &info);
  EXPECT_EQ(info.pixel_type, PixelType::UInt64);
  EXPECT_DOUBLE_EQ(info.scl_slope, 1.0);
  readSeries(files / "series_msec.nii.gz", &info);
  EXPECT_EQ(info.frames, 3);
  EXPECT_NEAR(info.frame_interval_s, 0.04, 1e-9);
}

TEST_F(ImageIoTest, NaNVoxelsAreReadButRejectedOnRequest) {
  const fs::path files = nibabelFiles();
  ImageFileInfo info;
  const ImageF image = readImage(files / "all_nan.nii", &info);
  EXPECT_TRUE(contains(info.warnings, "NaN"));
  try {
    requireFiniteVoxels(image, files / "all_nan.nii");
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("all_nan.nii"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("all 24 voxels are NaN"), std::string::npos) << e.what();
  }
  ImageF partly = obliqueImage();
  partly.data[3] = std::numeric_limits<float>::infinity();
  EXPECT_THROW(requireFiniteVoxels(partly, "x.nii"), InvalidInput);
  EXPECT_NO_THROW(requireFiniteVoxels(obliqueImage(), "x.nii"));
}

// --- we write, nibabel reads ------------------------------------------------------------

TEST_F(ImageIoTest, NibabelReadsWhatWeWriteWithTheSameAffineAndData) {
  struct Case {
    std::string file;
    PixelType type;
    int version;
    const char* dtype;
  };
  const ImageF image = obliqueImage();
  const std::vector<Case> cases = {Case{"float.nii.gz", PixelType::Float32, 1, "float32"},
                                   Case{"int16.nii", PixelType::Int16, 1, "int16"},
                                   Case{"uint8.nii", PixelType::UInt8, 1, "uint8"},
                                   Case{"double2.nii.gz", PixelType::Float64, 2, "float64"},
                                   Case{"int64.nii", PixelType::Int64, 1, "int64"}};
  std::vector<fs::path> files;
  for (const Case& c : cases) {
    ImageWriteOptions options;
    options.pixel_type = c.type;
    options.nifti_version = c.version;
    writeImage(dir_ / c.file, image, options);
    files.push_back(dir_ / c.file);
  }
  ImageWriteOptions aligned;
  aligned.nifti_xform_code = 2;
  writeImage(dir_ / "aligned.nii", image, aligned);
  files.push_back(dir_ / "aligned.nii");
  const auto inspected = inspect(files);
  EXPECT_EQ(inspected.back()["sform_code"], 2);
  EXPECT_EQ(inspected.back()["qform_code"], 2);
  for (std::size_t n = 0; n < cases.size(); ++n) {
    const Case& c = cases[n];
    SCOPED_TRACE(c.file);
    const auto& j = inspected[n];
    EXPECT_EQ(j["dtype"], c.dtype);
    EXPECT_EQ(j["nifti_version"], c.version);
    EXPECT_EQ(j["sform_code"], 1);
    EXPECT_EQ(j["qform_code"], 1);
    EXPECT_EQ(j["xyz_units"], "mm");
    EXPECT_EQ(j["dim0"], 3);
    const Eigen::Matrix4d want = rasAffine(image.geometry);
    EXPECT_LT((matrixOf(j["sform"]) - want).cwiseAbs().maxCoeff(), 1e-4);
    EXPECT_LT((matrixOf(j["qform"]) - want).cwiseAbs().maxCoeff(), 1e-4);
    std::vector<double> expected(image.data.begin(), image.data.end());
    if (c.type == PixelType::Int16 || c.type == PixelType::Int64)
      for (double& v : expected) v = std::round(v);
    if (c.type == PixelType::UInt8)
      for (double& v : expected) v = std::clamp(std::round(v), 0.0, 255.0);
    const auto got = readF64(dir_ / (c.file + ".f64"));
    ASSERT_EQ(got.size(), expected.size());
    for (std::size_t i = 0; i < got.size(); ++i) ASSERT_NEAR(got[i], static_cast<float>(expected[i]), 1e-3) << i;
    // And we read it back to the same geometry.
    const ImageF back = readImage(dir_ / c.file);
    EXPECT_TRUE(back.geometry.sameGrid(image.geometry, 1e-4));
  }
}

TEST_F(ImageIoTest, LargeGzipFilesAreConcatenatedMembersEveryReaderAccepts) {
  const ImageF image = obliqueImage(1, {160, 160, 64});  // 6.5 MB: two 4 MiB gzip members
  writeImage(dir_ / "large.nii.gz", image);
  const std::string bytes = slurp(dir_ / "large.nii.gz");
  const std::string member_header("\x1f\x8b\x08\0\0\0\0\0", 8);
  std::size_t members = 0;
  for (std::size_t p = bytes.find(member_header); p != std::string::npos; p = bytes.find(member_header, p + 1))
    ++members;
  EXPECT_EQ(members, 2u);
  {  // the same bytes with one thread
    tbb::global_control one_thread(tbb::global_control::max_allowed_parallelism, 1);
    writeImage(dir_ / "large_1thread.nii.gz", image);
  }
  EXPECT_EQ(slurp(dir_ / "large_1thread.nii.gz"), bytes);
  EXPECT_EQ(inspect(dir_ / "large.nii.gz")["shape"], nlohmann::json({160, 160, 64}));
  expectValues(image.data, readF64(dir_ / "large.nii.gz.f64"), "nibabel");
  EXPECT_EQ(readImage(dir_ / "large.nii.gz").data, image.data);
  const std::string gunzip = run("gzip -dc " + (dir_ / "large.nii.gz").string() + " | wc -c");
  EXPECT_EQ(std::stoul(gunzip), 352u + image.data.size() * 4);
  if (fs::exists("/usr/bin/plastimatch")) {  // ITK (through nifti_clib's znz) reads all members
    const std::string stats = run("/usr/bin/plastimatch stats " + (dir_ / "large.nii.gz").string());
    const auto at = stats.find("NUMVOX ");
    ASSERT_NE(at, std::string::npos) << stats;
    EXPECT_EQ(std::stoul(stats.substr(at + 7)), image.data.size());
    const auto max_at = stats.find("MAX ");
    ASSERT_NE(max_at, std::string::npos);
    EXPECT_NEAR(std::stod(stats.substr(max_at + 4)), *std::max_element(image.data.begin(), image.data.end()), 1e-2);
  }
}

TEST_F(ImageIoTest, SeriesCarryTimeToNibabelAndBack) {
  ImageSeries series;
  for (int t = 0; t < 4; ++t) {
    ImageF f = obliqueImage(1, {6, 5, 4});
    for (float& v : f.data) v += 1000.0f * t;
    series.frames.push_back(f);
    series.time_s.push_back(0.02 + 0.035 * t);
  }
  ImageWriteOptions options;
  options.pixel_type = PixelType::Int16;
  writeSeries(dir_ / "cine.nii.gz", series, options);
  const auto j = inspect(dir_ / "cine.nii.gz");
  EXPECT_EQ(j["shape"], nlohmann::json({6, 5, 4, 4}));
  EXPECT_EQ(j["t_units"], "sec");
  EXPECT_NEAR(j["pixdim4"].get<double>(), 0.035, 1e-7);
  EXPECT_NEAR(j["toffset"].get<double>(), 0.02, 1e-7);
  const ImageSeries back = readSeries(dir_ / "cine.nii.gz");
  ASSERT_EQ(back.frameCount(), 4u);
  for (int t = 0; t < 4; ++t) {
    EXPECT_NEAR(back.time_s[t], series.time_s[t], 1e-6);
    for (std::size_t i = 0; i < back.frames[t].data.size(); ++i)
      ASSERT_EQ(back.frames[t].data[i], std::round(series.frames[t].data[i]));
  }
  series.time_s[2] += 0.01;
  EXPECT_THROW(writeSeries(dir_ / "uneven.nii", series), InvalidInput);
}

TEST_F(ImageIoTest, DisplacementFieldHasTheLayoutItkExpects) {
  const ImageF field = obliqueImage(3, {5, 4, 3});
  writeDisplacementField(dir_ / "field.nii.gz", field);
  const auto j = inspect(dir_ / "field.nii.gz");
  EXPECT_EQ(j["shape"], nlohmann::json({5, 4, 3, 1, 3}));
  EXPECT_EQ(j["intent"], "vector");
  EXPECT_EQ(j["dtype"], "float32");
  EXPECT_EQ(j["dim0"], 5);
  // Components are stored as given (LPS), not flipped: nibabel sees our values unchanged.
  expectValues(field.data, readF64(dir_ / "field.nii.gz.f64"), "field");
  const ImageF back = readDisplacementField(dir_ / "field.nii.gz");
  EXPECT_EQ(back.components, 3);
  EXPECT_EQ(back.data, field.data);
  EXPECT_THROW(writeDisplacementField(dir_ / "scalar.nii", obliqueImage()), InvalidInput);
  writeImage(dir_ / "scalar.nii", obliqueImage());
  EXPECT_THROW(readDisplacementField(dir_ / "scalar.nii"), InvalidInput);
}

TEST_F(ImageIoTest, TwoDimensionalImagesStayTwoDimensional) {
  ImageF image = obliqueImage(1, {8, 6, 1});
  image.geometry.dimension = 2;
  writeImage(dir_ / "slice.nii", image);
  EXPECT_EQ(inspect(dir_ / "slice.nii")["dim0"], 2);
  const ImageF back = readImage(dir_ / "slice.nii");
  EXPECT_EQ(back.geometry.dimension, 2);
  EXPECT_TRUE(back.geometry.sameGrid(image.geometry, 1e-4));
  // MetaImage NDims 2 holds an in-plane geometry only; an oblique slice stays a one-slice 3D image.
  writeImage(dir_ / "oblique_slice.mha", image);
  const ImageF oblique_mha = readImage(dir_ / "oblique_slice.mha");
  EXPECT_EQ(oblique_mha.geometry.dimension, 3);
  EXPECT_EQ(oblique_mha.data, image.data);
  EXPECT_LT((oblique_mha.geometry.direction - image.geometry.direction).cwiseAbs().maxCoeff(), 1e-12);
  image.geometry.direction = rotation(Vec3(0, 0, 1), 25);
  image.geometry.origin.z() = 0;
  image.geometry.spacing.z() = 1;
  writeImage(dir_ / "slice.mha", image);
  EXPECT_NE(slurp(dir_ / "slice.mha").find("NDims = 2"), std::string::npos);
  const ImageF back_mha = readImage(dir_ / "slice.mha");
  EXPECT_TRUE(back_mha.geometry.sameGrid(image.geometry, 1e-9));
  EXPECT_EQ(back_mha.data, image.data);
}

TEST_F(ImageIoTest, OutputIsDeterministic) {
  const ImageF image = obliqueImage();
  writeImage(dir_ / "a.nii.gz", image);
  writeImage(dir_ / "b.nii.gz", image);
  EXPECT_EQ(slurp(dir_ / "a.nii.gz"), slurp(dir_ / "b.nii.gz"));
  EXPECT_EQ(slurp(dir_ / "a.nii.gz").substr(4, 4), std::string(4, '\0'));  // gzip MTIME unset
  writeImage(dir_ / "a.mha", image);
  writeImage(dir_ / "b.mha", image);
  EXPECT_EQ(slurp(dir_ / "a.mha"), slurp(dir_ / "b.mha"));
  // No stray temporary files are left behind.
  for (const auto& e : fs::directory_iterator(dir_))
    EXPECT_EQ(e.path().filename().string().find(".partial"), std::string::npos);
}

// --- MetaImage ----------------------------------------------------------------------------

TEST_F(ImageIoTest, MetaImageRoundTripsRawCompressedAndDetached) {
  for (const char* name : {"raw.mha", "zip.mha", "detached.mhd", "detached_z.mhd"}) {
    for (int components : {1, 3}) {
      SCOPED_TRACE(std::string(name) + " components " + std::to_string(components));
      const ImageF image = obliqueImage(components);
      ImageWriteOptions options;
      options.compress = std::string(name).find('z') != std::string::npos;
      writeImage(dir_ / name, image, options);
      ImageFileInfo info;
      const ImageF back = readImage(dir_ / name, &info);
      EXPECT_EQ(info.format, "metaimage");
      EXPECT_EQ(back.components, components);
      EXPECT_EQ(back.data, image.data);
      EXPECT_TRUE(back.geometry.sameGrid(image.geometry, 1e-9));
    }
  }
  EXPECT_TRUE(fs::exists(dir_ / "detached.raw"));
  EXPECT_TRUE(fs::exists(dir_ / "detached_z.zraw"));
  EXPECT_NE(slurp(dir_ / "zip.mha").find("CompressedData = True"), std::string::npos);
}

TEST_F(ImageIoTest, MetaImageStoresEveryPixelTypeAndSeries) {
  const ImageF image = obliqueImage();
  for (PixelType type : {PixelType::UInt8, PixelType::Int8, PixelType::UInt16, PixelType::Int16,
                         PixelType::UInt32, PixelType::Int32, PixelType::UInt64, PixelType::Int64,
                         PixelType::Float32, PixelType::Float64}) {
    ImageWriteOptions options;
    options.pixel_type = type;
    writeImage(dir_ / "typed.mha", image, options);
    ImageFileInfo info;
    const ImageF back = readImage(dir_ / "typed.mha", &info);
    EXPECT_EQ(info.pixel_type, type);
    const double lo = type == PixelType::UInt8 || type == PixelType::UInt16 || type == PixelType::UInt32 ||
                              type == PixelType::UInt64 ? 0.0 : (type == PixelType::Int8 ? -128.0 : -1e30);
    const double hi = type == PixelType::UInt8 ? 255.0 : (type == PixelType::Int8 ? 127.0 : 1e30);
    for (std::size_t i = 0; i < image.data.size(); ++i) {
      const double v = image.data[i];
      const double want = (type == PixelType::Float32 || type == PixelType::Float64)
                              ? v : std::clamp(std::round(v), lo, hi);
      ASSERT_EQ(back.data[i], static_cast<float>(want)) << i;
    }
  }
  ImageSeries series;
  for (int t = 0; t < 3; ++t) {
    series.frames.push_back(obliqueImage(2, {4, 3, 2}));
    series.time_s.push_back(1.5 + 0.25 * t);
  }
  series.frames[2].data[5] = -7.0f;
  writeSeries(dir_ / "series.mha", series);
  const ImageSeries back = readSeries(dir_ / "series.mha");
  ASSERT_EQ(back.frameCount(), 3u);
  EXPECT_EQ(back.frames[2].data, series.frames[2].data);
  EXPECT_EQ(back.frames[2].components, 2);
  EXPECT_NEAR(back.time_s[2], 2.0, 1e-12);
  EXPECT_TRUE(back.geometry().sameGrid(series.geometry(), 1e-9));
}

TEST_F(ImageIoTest, MetaImageTransformMatrixListsAxisDirections) {
  // Hand-written as ITK writes it: TransformMatrix holds the direction of axis 0, then 1, 2.
  std::string header =
      "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = True\n"
      "TransformMatrix = 0 1 0 -1 0 0 0 0 1\nOffset = 1 2 3\nCenterOfRotation = 0 0 0\n"
      "AnatomicalOrientation = PLS\nElementSpacing = 0.5 2 3\nDimSize = 2 1 1\n"
      "ElementType = MET_SHORT\nElementDataFile = LOCAL\n";
  header += std::string("\x01\x02\xff\xfe", 4);  // big-endian 258, -2
  spit(dir_ / "hand.mha", header);
  const ImageF image = readImage(dir_ / "hand.mha");
  EXPECT_EQ(image.geometry.direction.col(0), Vec3(0, 1, 0));
  EXPECT_EQ(image.geometry.direction.col(1), Vec3(-1, 0, 0));
  EXPECT_EQ(image.geometry.origin, Vec3(1, 2, 3));
  EXPECT_EQ(image.geometry.spacing, Vec3(0.5, 2, 3));
  EXPECT_EQ(image.data, (std::vector<float>{258.0f, -2.0f}));
}

// --- ITK (plastimatch) as a second oracle ------------------------------------------------

Mat3 parseRowMajor(const std::string& text) {
  std::istringstream s(text);
  Mat3 m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) s >> m(r, c);
  return m;
}

std::string headerValue(const std::string& text, const std::string& key) {
  const auto p = text.find(key + " = ");
  if (p == std::string::npos) return {};
  const auto e = text.find('\n', p);
  return text.substr(p + key.size() + 3, e - p - key.size() - 3);
}

TEST_F(ImageIoTest, ItkSeesTheGeometryWeWrite) {
  if (!fs::exists("/usr/bin/plastimatch")) GTEST_SKIP() << "plastimatch not installed";
  const ImageF image = obliqueImage();
  for (const char* name : {"itk.nii.gz", "itk.mha", "itk.mhd"}) {
    SCOPED_TRACE(name);
    writeImage(dir_ / name, image);
    const std::string text = run("/usr/bin/plastimatch header " + (dir_ / name).string());
    std::istringstream origin(headerValue(text, "Origin")), spacing(headerValue(text, "Spacing"));
    const Mat3 direction = parseRowMajor(headerValue(text, "Direction"));
    for (int a = 0; a < 3; ++a) {
      double o, s;
      origin >> o;
      spacing >> s;
      EXPECT_NEAR(o, image.geometry.origin[a], 1e-3);
      EXPECT_NEAR(s, image.geometry.spacing[a], 1e-3);
    }
    EXPECT_LT((direction - image.geometry.direction).cwiseAbs().maxCoeff(), 1e-3) << text;
  }
  // And an ITK-written MetaImage (extra keys, ITK's own ordering) reads back the same.
  run("/usr/bin/plastimatch convert --input " + (dir_ / "itk.nii.gz").string() + " --output-img " +
      (dir_ / "from_itk.mha").string());
  const ImageF back = readImage(dir_ / "from_itk.mha");
  EXPECT_TRUE(back.geometry.sameGrid(image.geometry, 1e-4));
  expectValues(back.data, std::vector<double>(image.data.begin(), image.data.end()), "from_itk");
}

// --- bad input ----------------------------------------------------------------------------

void expectIoError(const fs::path& file, const std::string& problem_word) {
  try {
    readImage(file);
    ADD_FAILURE() << file << ": expected IoError with '" << problem_word << "'";
  } catch (const IoError& e) {
    EXPECT_EQ(e.file(), file);
    EXPECT_NE(std::string(e.what()).find(file.string()), std::string::npos) << e.what();
    EXPECT_NE(e.problem().find(problem_word), std::string::npos) << e.what();
  }
}

// One gzip member of `plain`, zlib's default strategy.
std::string gzipBytes(const std::string& plain, int level = 6) {
  uLongf size = compressBound(static_cast<uLong>(plain.size())) + 32;
  std::string out(size, '\0');
  z_stream z{};
  deflateInit2(&z, level, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY);
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(plain.data()));
  z.avail_in = static_cast<uInt>(plain.size());
  z.next_out = reinterpret_cast<Bytef*>(out.data());
  z.avail_out = static_cast<uInt>(out.size());
  deflate(&z, Z_FINISH);
  out.resize(z.total_out);
  deflateEnd(&z);
  return out;
}

// Float voxels are deflated with run-length matching only unless that fails to halve them
// (then the default strategy's member is kept if smaller): a noisy image and a float mask
// (repeated 4-byte values, which RLE cannot match) are each no larger than zlib's default
// strategy at the same level makes them, and nibabel and we read them back exactly.
TEST_F(ImageIoTest, FloatNiftiIsNoLargerThanTheDefaultDeflateStrategyMakesIt) {
  ImageF noisy = obliqueImage(1, {64, 64, 32}), mask = noisy;
  std::mt19937 rng(3);
  std::normal_distribution<float> noise(100.0f, 10.0f);
  for (float& v : noisy.data) v = noise(rng);
  for (std::size_t v = 0; v < mask.data.size(); ++v) mask.data[v] = v % 4096 < 1500 ? 1.0f : 0.0f;
  for (const auto& [name, image] : {std::pair{"noisy", &noisy}, std::pair{"mask", &mask}}) {
    const fs::path gz = dir_ / (std::string(name) + ".nii.gz"), plain = dir_ / (std::string(name) + ".nii");
    writeImage(gz, *image);
    writeImage(plain, *image);
    EXPECT_LE(fs::file_size(gz), gzipBytes(slurp(plain), 1).size()) << name;
    EXPECT_EQ(readImage(gz).data, image->data) << name;
    inspect(gz);
    expectValues(image->data, readF64(dir_ / (std::string(name) + ".nii.gz.f64")), "nibabel");
  }
  EXPECT_LT(fs::file_size(dir_ / "mask.nii.gz"), fs::file_size(dir_ / "mask.nii") / 50);
}

TEST_F(ImageIoTest, BrokenNiftiFilesGiveIoErrorsNamingTheFile) {
  writeImage(dir_ / "good.nii", obliqueImage());
  const std::string good = slurp(dir_ / "good.nii");
  auto variant = [&](const std::string& name, std::string bytes) {
    spit(dir_ / name, bytes);
    return dir_ / name;
  };
  auto patched = [&](std::size_t offset, const void* value, std::size_t n) {
    std::string b = good;
    std::memcpy(b.data() + offset, value, n);
    return b;
  };
  const std::int16_t complex64 = 32, rgb24 = 128, zero = 0, big = 30000;
  const std::int16_t four = 4;
  expectIoError(variant("empty.nii", ""), "empty");
  expectIoError(variant("short_header.nii", good.substr(0, 200)), "truncated header");
  expectIoError(variant("short_header.nii.gz", gzipBytes(good.substr(0, 300))), "truncated header");
  expectIoError(variant("magic.nii", patched(344, "xyz", 4)), "magic");
  expectIoError(variant("text.nii", std::string(400, 'a')), "magic");
  expectIoError(variant("two_file.nii", patched(344, "ni1", 4)), "two-file");
  expectIoError(variant("truncated.nii", good.substr(0, good.size() - 10)), "truncated data");
  expectIoError(variant("truncated.nii.gz", gzipBytes(good.substr(0, good.size() - 100))), "truncated");
  std::string cut = gzipBytes(good);
  expectIoError(variant("cut_stream.nii.gz", cut.substr(0, cut.size() / 2)), "truncated");
  expectIoError(variant("complex.nii", patched(70, &complex64, 2)), "unsupported voxel type");
  expectIoError(variant("rgb.nii", patched(70, &rgb24, 2)), "unsupported voxel type");
  expectIoError(variant("zero_dim.nii", patched(42, &zero, 2)), "dim[1]");
  expectIoError(variant("dims_too_big.nii", patched(46, &big, 2)), "truncated data");
  expectIoError(variant("ndim.nii", patched(40, &big, 2)), "dimensions");
  {  // dim[0] = 4 with 5 frames promised: the data are 5 times too short
    std::string b = patched(40, &four, 2);
    const std::int16_t five = 5;
    std::memcpy(b.data() + 48, &five, 2);
    expectIoError(variant("frames.nii", b), "truncated data");
  }
  expectIoError(variant("gz_named_plain.nii", gzipBytes(good)), "gzip");
  // Every message names the file; none of them crashed. Missing file, unknown extension:
  expectIoError(dir_ / "missing.nii.gz", "no such file");
  expectIoError(variant("image.png", good), "unknown image format");
}

TEST_F(ImageIoTest, SizesBeyondDim0AreIgnored) {  // a fuzzer finding: dim[4] = 0 with dim[0] = 3
  const ImageF image = obliqueImage();
  writeImage(dir_ / "good.nii", image);
  std::string bytes = slurp(dir_ / "good.nii");
  const std::int16_t zero = 0, big = 257;
  std::memcpy(bytes.data() + 48, &zero, 2);
  std::memcpy(bytes.data() + 52, &big, 2);
  spit(dir_ / "odd.nii", bytes);
  const ImageF back = readImage(dir_ / "odd.nii");
  EXPECT_EQ(back.data, image.data);
}

TEST_F(ImageIoTest, BrokenMetaImageFilesGiveIoErrorsNamingTheFile) {
  writeImage(dir_ / "good.mha", obliqueImage(), ImageWriteOptions{PixelType::Float32, false});
  const std::string good = slurp(dir_ / "good.mha");
  const std::string header = good.substr(0, good.find("ElementDataFile = LOCAL\n") + 24);
  auto variant = [&](const std::string& name, const std::string& bytes) {
    spit(dir_ / name, bytes);
    return dir_ / name;
  };
  auto replaced = [&](const std::string& from, const std::string& to) {
    std::string b = good;
    b.replace(b.find(from), from.size(), to);
    return b;
  };
  expectIoError(variant("empty.mha", ""), "empty");
  expectIoError(variant("binary.mha", std::string("\x89PNG\r\n\x1a\n", 8) + std::string(100, '\0')), "magic");
  expectIoError(variant("no_data_line.mha", good.substr(0, 60)), "ElementDataFile");
  expectIoError(variant("truncated.mha", good.substr(0, good.size() - 7)), "truncated data");
  expectIoError(variant("dims.mha", replaced("DimSize = 9 7 5", "DimSize = 9 7")), "dimension mismatch");
  expectIoError(variant("type.mha", replaced("MET_FLOAT", "MET_FLOAT_ARRAY")), "unsupported voxel type");
  expectIoError(variant("ndims.mha", replaced("NDims = 3", "NDims = 7")), "NDims");
  expectIoError(variant("nan.mha", replaced("ElementSpacing = 0.6", "ElementSpacing = nan")), "finite");
  expectIoError(variant("detached.mhd", replaced("LOCAL", "nowhere.raw").substr(0, header.size() + 6)),
                "does not exist");

  writeImage(dir_ / "zgood.mha", obliqueImage());
  const std::string zgood = slurp(dir_ / "zgood.mha");
  expectIoError(variant("ztrunc.mha", zgood.substr(0, zgood.size() - 50)), "truncated compressed");
  std::string zcorrupt = zgood;
  for (std::size_t i = zgood.size() - 200; i < zgood.size() - 100; ++i) zcorrupt[i] ^= 0x5a;
  expectIoError(variant("zcorrupt.mha", zcorrupt), "compressed");
  std::string zbig = zgood;
  zbig.replace(zbig.find("DimSize = 9 7 5"), 15, "DimSize = 9 7 4");
  expectIoError(variant("zbig.mha", zbig), "dimension mismatch");
}

TEST_F(ImageIoTest, WritersRejectBadImagesAndOptions) {
  ImageF image = obliqueImage();
  image.geometry.direction(0, 1) += 0.3;
  EXPECT_THROW(writeImage(dir_ / "shear.nii", image), InvalidInput);
  image = obliqueImage();
  image.data.pop_back();
  EXPECT_THROW(writeImage(dir_ / "short.nii", image), InvalidInput);
  ImageWriteOptions options;
  options.compression_level = 12;
  EXPECT_THROW(writeImage(dir_ / "x.nii.gz", obliqueImage(), options), InvalidOption);
  EXPECT_THROW(writeImage(dir_ / "x.png", obliqueImage()), IoError);
  EXPECT_THROW(writeImage(dir_ / "no_such_dir" / "x.nii", obliqueImage()), IoError);
  EXPECT_FALSE(fs::exists(dir_ / "shear.nii"));
}

}  // namespace
}  // namespace arteria
