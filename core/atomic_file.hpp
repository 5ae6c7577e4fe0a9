// Writing results so that an interrupted run never leaves a file that looks complete:
// the content goes to a temporary name in the same directory (same suffix, so writers
// that pick a format from the extension still work) and is renamed when complete.
#pragma once

#include <filesystem>
#include <functional>
#include <string_view>

namespace arteria {

// The temporary sibling used for `target`, e.g. "dir/.partial-1234-warped.nii.gz".
std::filesystem::path temporaryPathFor(const std::filesystem::path& target);

// Calls write(tmp) and renames tmp to target on success; removes tmp and rethrows if
// write throws. The parent directory of target must exist.
void writeAtomically(const std::filesystem::path& target,
                     const std::function<void(const std::filesystem::path& tmp)>& write);

// Convenience: writes `content` bytes atomically (text files, JSON, CSV).
void writeFileAtomically(const std::filesystem::path& target, std::string_view content);

}  // namespace arteria
