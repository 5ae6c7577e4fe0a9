#include "core/progress.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "core/error.hpp"

namespace arteria {
namespace {

TEST(Progress, CallbackCanCancel) {
  int calls = 0;
  ProgressCallback cb = [&](double f, std::string_view) {
    ++calls;
    return f < 0.5;
  };
  EXPECT_NO_THROW(reportProgress(cb, 0.25, "level 1"));
  EXPECT_THROW(reportProgress(cb, 0.75, "level 1"), Cancelled);
  EXPECT_EQ(calls, 2);
  EXPECT_NO_THROW(reportProgress(ProgressCallback{}, 0.9, "none"));
}

TEST(Progress, PlainLinesWhenNotATerminal) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    ProgressReporter reporter(f, false, std::chrono::milliseconds(0));
    auto cb = reporter.callback();
    cb(0.0, "register");
    cb(0.5, "register");
    cb(1.0, "register");
    cb(0.5, "segment");
  }
  std::rewind(f);
  char buffer[512] = {};
  const std::size_t n = std::fread(buffer, 1, sizeof buffer - 1, f);
  std::fclose(f);
  const std::string out(buffer, n);
  EXPECT_NE(out.find("progress: register 50%\n"), std::string::npos) << out;
  EXPECT_NE(out.find("progress: register 100%\n"), std::string::npos) << out;
  EXPECT_NE(out.find("progress: segment 50%\n"), std::string::npos) << out;
  EXPECT_EQ(out.find('\r'), std::string::npos);
}

TEST(Progress, QuietPrintsNothing) {
  std::FILE* f = std::tmpfile();
  {
    ProgressReporter reporter(f, true);
    reporter.update(0.5, "x");
  }
  EXPECT_EQ(std::ftell(f), 0);
  std::fclose(f);
}

}  // namespace
}  // namespace arteria
