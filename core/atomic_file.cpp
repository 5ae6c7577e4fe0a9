#include "core/atomic_file.hpp"

#include <unistd.h>

#include <atomic>
#include <fstream>
#include <string>

#include "core/error.hpp"

namespace arteria {

std::filesystem::path temporaryPathFor(const std::filesystem::path& target) {
  // A per-process counter keeps concurrent writers of the same target apart.
  static std::atomic<unsigned> counter{0};
  const std::string name = ".partial-" + std::to_string(getpid()) + "-" +
                           std::to_string(counter++) + "-" + target.filename().string();
  return target.parent_path() / name;
}

void writeAtomically(const std::filesystem::path& target,
                     const std::function<void(const std::filesystem::path& tmp)>& write) {
  const auto tmp = temporaryPathFor(target);
  try {
    write(tmp);
  } catch (...) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    throw;
  }
  std::error_code ec;
  std::filesystem::rename(tmp, target, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    throw IoError(target, "cannot rename temporary file: " + ec.message());
  }
}

void writeFileAtomically(const std::filesystem::path& target, std::string_view content) {
  writeAtomically(target, [&](const std::filesystem::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw IoError(target, "cannot open for writing");
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
    out.close();
    if (!out) throw IoError(target, "write failed (disk full?)");
  });
}

}  // namespace arteria
