#pragma once
// State files: the HDF5 container that packings and checkpoints are stored in. A file holds named
// 1-D or 2-D arrays (double, int64, uint64, uint8) under groups, and scalar attributes (double,
// int64, string). The layout, the checksums and the versioning policy are in docs/formats.md,
// section "State files (HDF5)".
//
// Writes are atomic: the file is built in memory, written under `<path>.tmp.<pid>` with its
// header (holding the completion marker) last, fsync'ed and renamed, so a file under the final
// name is always complete. Reads check the header, the size and a CRC-32 of every byte before
// HDF5 parses anything, then the format, version, kind and a CRC-32 per dataset; every problem
// becomes a FileError that names the file, the problem and a fix. Calls are serialised
// internally (the HDF5 library is not thread-safe) and never print HDF5's error stack.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace tiltdem {

/// A file that cannot be read or written. The message names the file, the problem and a fix.
class FileError : public std::runtime_error {
 public:
  explicit FileError(const std::string& message) : std::runtime_error(message) {}
  /// Message "file 'FILE': PROBLEM; FIX" (without "; FIX" when fix is empty).
  FileError(const std::filesystem::path& file, std::string_view problem, std::string_view fix = {});
};

/// Value of the root attribute `format` of every state file.
inline constexpr std::string_view kStateFormatName = "tiltdem-state";
/// The newest `format_version` this program reads and the one it writes.
inline constexpr std::int64_t kStateFormatVersion = 1;

enum class StateKind { packing, checkpoint };
/// "packing" or "checkpoint", as stored in the root attribute `kind`.
std::string_view to_string(StateKind kind);

/// The values of one dataset, row-major. Stored little-endian: float64, int64, uint64, uint8.
using StateArray = std::variant<std::vector<double>, std::vector<std::int64_t>,
                                std::vector<std::uint64_t>, std::vector<std::uint8_t>>;
/// A scalar attribute: float64, int64 or a string (UTF-8, no NUL characters).
using StateAttribute = std::variant<double, std::int64_t, std::string>;

struct StateDataset {
  StateArray values;
  /// 0: a 1-D array of size() values; k > 0: a 2-D array of size()/k rows and k columns.
  std::size_t columns = 0;

  std::size_t size() const;
  std::size_t rows() const { return columns == 0 ? size() : size() / columns; }
};

/// The whole content of a state file, written and read in one piece.
///
/// Dataset paths are absolute HDF5 paths, "/group/name" (groups may nest; names use letters,
/// digits and `_ - . +`). An attribute path is the path of the object it belongs to followed by
/// its name: "/time" is an attribute of the root group, "/particles/count" one of the group or
/// dataset "/particles" (a group that holds no dataset is created for it). Root attribute names
/// `format`, `format_version`, `kind`, `created_by`, `complete` and the dataset attribute name
/// `crc32` belong to the file layer and cannot be used.
struct StateData {
  StateKind kind = StateKind::checkpoint;
  /// Program and version that wrote the file; empty means "tiltdem <this version>" on write.
  std::string created_by;
  std::map<std::string, StateDataset> datasets;
  std::map<std::string, StateAttribute> attributes;
  /// The file this was read from (set by read_state_file; named in the errors of the getters).
  std::filesystem::path source;

  /// Stores a dataset (replacing one of the same path). T: double, int64_t, uint64_t, uint8_t.
  template <class T>
  void put(const std::string& path, std::vector<T> values, std::size_t columns = 0) {
    datasets[path] = StateDataset{StateArray(std::move(values)), columns};
  }
  bool has(const std::string& path) const { return datasets.count(path) != 0; }
  /// The values of a dataset of element type T and the given columns (0: 1-D); throws FileError
  /// naming the source file when it is missing or has another type or shape.
  template <class T>
  const std::vector<T>& get(const std::string& path, std::size_t columns = 0) const;

  void set_attribute(const std::string& path, StateAttribute value) {
    attributes[path] = std::move(value);
  }
  bool has_attribute(const std::string& path) const { return attributes.count(path) != 0; }
  /// The value of an attribute of type T (double, int64_t, std::string); throws FileError naming
  /// the source file when it is missing or has another type.
  template <class T>
  const T& attribute(const std::string& path) const;

 private:
  [[noreturn]] void fail_dataset(const std::string& path, std::string_view expected_type,
                                 std::size_t expected_columns) const;
  [[noreturn]] void fail_attribute(const std::string& path, std::string_view expected_type) const;
};

/// Writes `data` atomically to `path` (replacing an existing file). Throws FileError when the
/// file cannot be written (a full disk is reported as such) and std::invalid_argument when `data`
/// breaks the rules above (bad path, reserved name, size not a multiple of columns, ...).
void write_state_file(const std::filesystem::path& path, const StateData& data);

/// Reads and verifies a whole state file. With an expected kind, a file of the other kind is
/// refused; std::nullopt accepts both. Throws FileError on any problem; never returns data that
/// differs from what was written.
StateData read_state_file(const std::filesystem::path& path,
                          std::optional<StateKind> expected_kind);

/// True when both hold the same kind, creator, paths, shapes and bit-identical values.
bool bitwise_equal(const StateData& a, const StateData& b);

/// CRC-32 (ISO-HDLC, the one of zlib.crc32 and PNG) of n bytes, continuing from `crc`.
std::uint32_t crc32(const void* data, std::size_t n, std::uint32_t crc = 0);

namespace detail {
/// Test hook: write_state_file calls it at stages "dataset" (after each dataset is added to the
/// file image in memory), "created" (temporary file created, still empty), "body_written" (all
/// but the header written: the file is incomplete) and "before_rename" (header written, file
/// synced). It may throw or kill the process to simulate an interrupted writer. nullptr (the
/// default) disables it.
using StateWriteHook = void (*)(std::string_view stage);
void set_state_write_hook(StateWriteHook hook);
/// Name of the element type of a StateArray alternative: "float64", "int64", "uint64", "uint8".
std::string_view element_type_name(std::size_t variant_index);
}  // namespace detail

template <class T>
const std::vector<T>& StateData::get(const std::string& path, std::size_t columns) const {
  const std::size_t want = StateArray(std::vector<T>{}).index();
  const auto it = datasets.find(path);
  if (it != datasets.end() && it->second.columns == columns) {
    if (const auto* v = std::get_if<std::vector<T>>(&it->second.values)) return *v;
  }
  fail_dataset(path, detail::element_type_name(want), columns);
}

template <class T>
const T& StateData::attribute(const std::string& path) const {
  const auto it = attributes.find(path);
  if (it != attributes.end()) {
    if (const auto* v = std::get_if<T>(&it->second)) return *v;
  }
  const std::size_t want = StateAttribute(T{}).index();
  fail_attribute(path, want == 0 ? "float64" : want == 1 ? "int64" : "string");
}

}  // namespace tiltdem
