#include "core/plot.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>

#include "core/error.hpp"

namespace arteria {
namespace {

TEST(Plot, NiceTicksUseOneTwoFiveSteps) {
  EXPECT_EQ(niceTicks(0, 1).size(), 6u);
  const auto t = niceTicks(26.3, 109.7);
  ASSERT_GE(t.size(), 2u);
  EXPECT_LE(t.front(), 26.3);
  EXPECT_GE(t.back(), 109.7);
  EXPECT_DOUBLE_EQ(t[1] - t[0], 20.0);
  const auto small = niceTicks(0.0012, 0.0047, 5);
  EXPECT_NEAR(small[1] - small[0], 0.001, 1e-15);
  EXPECT_EQ(niceTicks(3, 3).size() >= 2, true);  // degenerate range is widened
}

TEST(Plot, DataLandWhereTheAxesSay) {
  PlotSeries line{"line", {0, 10}, {5, 5}, {200, 0, 0}};
  line.line_width_px = 3;
  PlotSeries marks{"samples", {3, 7}, {3, 7}, {0, 0, 200}};
  marks.line = false;
  marks.marker = PlotMarker::Square;
  PlotOptions o;
  o.title = "test";
  o.x_label = "pressure [mmHg]";
  o.y_label = "volume [mL]";
  o.x_min = 0;
  o.x_max = 10;
  o.y_min = 0;
  o.y_max = 10;
  const PlotRaster r = renderPlot({line, marks}, o);
  EXPECT_EQ(r.width, 800);
  EXPECT_EQ(r.rgb.size(), 800u * 560u * 3u);
  // The red line crosses the middle of the plot at y = 5.
  const auto p = r.toPixel(3, 5);
  EXPECT_EQ(r.pixel(static_cast<int>(p[0]), static_cast<int>(std::lround(p[1]))), (PlotColor{200, 0, 0}));
  // The blue square (8 px wide, antialiased) around (7, 7): blue edge, white inside.
  const auto q = r.toPixel(7, 7);
  const PlotColor edge = r.pixel(static_cast<int>(std::lround(q[0] - 4)), static_cast<int>(std::lround(q[1])));
  EXPECT_GT(edge.b, 150);
  EXPECT_LT(edge.r, 80);
  EXPECT_LT(edge.g, 80);
  EXPECT_EQ(r.pixel(static_cast<int>(std::lround(q[0])), static_cast<int>(std::lround(q[1]))),
            (PlotColor{255, 255, 255}));
  EXPECT_NEAR(r.toPixel(0, 0)[0], r.left, 1e-12);
  EXPECT_NEAR(r.toPixel(10, 10)[1], r.top, 1e-12);
}

TEST(Plot, PngRoundTripIsDeterministic) {
  const auto dir = std::filesystem::temp_directory_path() / "arteria_plot_test";
  std::filesystem::create_directories(dir);
  PlotSeries s{"curve", {1, 2, 3, 4}, {1, 4, 9, 16}};
  s.marker = PlotMarker::Plus;
  PlotOptions o;
  o.title = "squares";
  writePlotPng(dir / "a.png", {s}, o);
  writePlotPng(dir / "b.png", {s}, o);
  const auto bytes = [](const std::filesystem::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  EXPECT_EQ(bytes(dir / "a.png"), bytes(dir / "b.png"));
  EXPECT_EQ(bytes(dir / "a.png").substr(1, 3), "PNG");
  const PlotRaster back = readPng(dir / "a.png");
  EXPECT_EQ(back.rgb, renderPlot({s}, o).rgb);
  EXPECT_THROW(readPng(dir / "missing.png"), IoError);
  std::filesystem::remove_all(dir);
}

TEST(Plot, BadInputIsRejected) {
  PlotSeries bad{"bad", {1, 2}, {1}};
  EXPECT_THROW(renderPlot({bad}, {}), InvalidInput);
  PlotSeries nan{"nan", {NAN}, {NAN}};
  EXPECT_THROW(renderPlot({nan}, {}), InvalidInput);
  PlotOptions tiny;
  tiny.width_px = 10;
  EXPECT_THROW(renderPlot({}, tiny), InvalidInput);
}

}  // namespace
}  // namespace arteria
