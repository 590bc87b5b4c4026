#pragma once
// Writing a file so that a reader never sees a partial one: write to a temporary file in the same
// directory, flush and fsync, then rename over the final name.
#include <string>
#include <string_view>

namespace tiltdem {

/// Writes `content` to `path` atomically. Throws std::runtime_error naming the file and the
/// cause (e.g. "No space left on device") on failure; the final name is then untouched.
void write_file_atomic(const std::string& path, std::string_view content);

}  // namespace tiltdem
