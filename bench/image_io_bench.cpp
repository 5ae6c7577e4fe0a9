// Times arteria's NIfTI series IO for bench/image_io.sh (which runs nibabel on the same files).
//   image_io_bench read FILE [repeats]              prints "read_s <wall> <cpu>" (best run)
//   image_io_bench write IN OUT LEVEL [repeats]     reads IN (untimed), writes OUT as int16
//                                                   with zlib LEVEL; prints "write_s <wall> <cpu>"
// CPU time (user + system of this process) is printed too: on a shared, loaded machine it
// is the steadier figure.
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "core/error.hpp"
#include "core/image_io.hpp"

namespace {

double cpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

struct Timing {
  double wall_s = 1e300, cpu_s = 1e300;
};

template <class F>
Timing best(int repeats, F&& f) {
  Timing t;
  for (int r = 0; r < repeats; ++r) {
    const auto start = std::chrono::steady_clock::now();
    const double cpu_start = cpuSeconds();
    f();
    t.cpu_s = std::min(t.cpu_s, cpuSeconds() - cpu_start);
    t.wall_s = std::min(t.wall_s, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  }
  return t;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const std::string mode = argc > 1 ? argv[1] : "";
    if (mode == "read" && argc >= 3) {
      const int repeats = argc > 3 ? std::atoi(argv[3]) : 1;
      std::size_t voxels = 0;
      const Timing t = best(repeats, [&] {
        const arteria::ImageSeries series = arteria::readSeries(argv[2]);
        voxels = series.frameCount() * series.geometry().voxelCount();
      });
      std::printf("read_s %.4f %.4f voxels %zu\n", t.wall_s, t.cpu_s, voxels);
      return 0;
    }
    if (mode == "write" && argc >= 5) {
      const arteria::ImageSeries series = arteria::readSeries(argv[2]);
      arteria::ImageWriteOptions options;
      options.pixel_type = arteria::PixelType::Int16;
      options.compression_level = std::atoi(argv[4]);
      const int repeats = argc > 5 ? std::atoi(argv[5]) : 1;
      const Timing t = best(repeats, [&] { arteria::writeSeries(argv[3], series, options); });
      std::printf("write_s %.4f %.4f\n", t.wall_s, t.cpu_s);
      return 0;
    }
    std::fprintf(stderr, "usage: image_io_bench read FILE [repeats] | write IN OUT LEVEL [repeats]\n");
    return 2;
  } catch (const arteria::Error& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 2;
  }
}
