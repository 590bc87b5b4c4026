// State files (HDF5): atomic writer and verifying reader. Layout in docs/formats.md.
#include "io/h5file.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <hdf5.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cerrno>
#include <charconv>
#include <cstdio>
#include <cstring>
#include <mutex>
#include <set>
#include <utility>

namespace tiltdem {
namespace fs = std::filesystem;

static_assert(std::endian::native == std::endian::little,
              "state files store little-endian arrays and checksum the in-memory bytes");

FileError::FileError(const fs::path& file, std::string_view problem, std::string_view fix)
    : std::runtime_error("file '" + file.string() + "': " + std::string(problem) +
                         (fix.empty() ? std::string() : "; " + std::string(fix))) {}

std::string_view to_string(StateKind kind) {
  return kind == StateKind::packing ? "packing" : "checkpoint";
}

std::size_t StateDataset::size() const {
  return std::visit([](const auto& v) { return v.size(); }, values);
}

namespace detail {
namespace {
StateWriteHook g_write_hook = nullptr;
}  // namespace

void set_state_write_hook(StateWriteHook hook) {
  g_write_hook = hook;
}

std::string_view element_type_name(std::size_t variant_index) {
  constexpr std::array<std::string_view, 4> names = {"float64", "int64", "uint64", "uint8"};
  return variant_index < names.size() ? names[variant_index] : "unknown";
}
}  // namespace detail

namespace {

std::string source_name(const fs::path& source) {
  return source.empty() ? std::string("state data") : "file '" + source.string() + "'";
}

std::string shape_name(std::size_t columns) {
  return columns == 0 ? std::string("1-D") : fmt::format("n x {}", columns);
}

}  // namespace

void StateData::fail_dataset(const std::string& path, std::string_view expected_type,
                             std::size_t expected_columns) const {
  const std::string want = fmt::format("{} {} array", shape_name(expected_columns), expected_type);
  const auto it = datasets.find(path);
  if (it == datasets.end()) {
    throw FileError(
        fmt::format("{}: missing dataset {} ({} expected); the file was written by "
                    "another version or for another purpose",
                    source_name(source), path, want));
  }
  throw FileError(fmt::format("{}: dataset {} is a {} {} array, expected a {}", source_name(source),
                              path, shape_name(it->second.columns),
                              detail::element_type_name(it->second.values.index()), want));
}

void StateData::fail_attribute(const std::string& path, std::string_view expected_type) const {
  if (!has_attribute(path)) {
    throw FileError(fmt::format("{}: missing attribute {} ({} expected)", source_name(source), path,
                                expected_type));
  }
  throw FileError(
      fmt::format("{}: attribute {} is not a {}", source_name(source), path, expected_type));
}

// ---- CRC-32 (reflected polynomial 0xEDB88320), slicing by 8 ---------------------------------

namespace {

using CrcTables = std::array<std::array<std::uint32_t, 256>, 8>;

constexpr CrcTables make_crc_tables() {
  CrcTables t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? (c >> 1) ^ 0xEDB88320u : c >> 1;
    t[0][i] = c;
  }
  for (std::size_t s = 1; s < 8; ++s) {
    for (std::size_t i = 0; i < 256; ++i) t[s][i] = (t[s - 1][i] >> 8) ^ t[0][t[s - 1][i] & 0xFFu];
  }
  return t;
}

constexpr CrcTables kCrcTables = make_crc_tables();

}  // namespace

std::uint32_t crc32(const void* data, std::size_t n, std::uint32_t crc) {
  const auto* p = static_cast<const unsigned char*>(data);
  const auto& t = kCrcTables;
  std::uint32_t c = ~crc;
  for (; n >= 8; n -= 8, p += 8) {
    const std::uint32_t lo = c ^ (std::uint32_t{p[0]} | std::uint32_t{p[1]} << 8 |
                                  std::uint32_t{p[2]} << 16 | std::uint32_t{p[3]} << 24);
    const std::uint32_t hi = std::uint32_t{p[4]} | std::uint32_t{p[5]} << 8 |
                             std::uint32_t{p[6]} << 16 | std::uint32_t{p[7]} << 24;
    c = t[7][lo & 0xFFu] ^ t[6][(lo >> 8) & 0xFFu] ^ t[5][(lo >> 16) & 0xFFu] ^ t[4][lo >> 24] ^
        t[3][hi & 0xFFu] ^ t[2][(hi >> 8) & 0xFFu] ^ t[1][(hi >> 16) & 0xFFu] ^ t[0][hi >> 24];
  }
  for (; n > 0; --n, ++p) c = t[0][(c ^ *p) & 0xFFu] ^ (c >> 8);
  return ~c;
}

bool bitwise_equal(const StateData& a, const StateData& b) {
  if (a.kind != b.kind || a.created_by != b.created_by) return false;
  if (a.datasets.size() != b.datasets.size() || a.attributes.size() != b.attributes.size()) {
    return false;
  }
  for (auto ia = a.datasets.begin(), ib = b.datasets.begin(); ia != a.datasets.end(); ++ia, ++ib) {
    const StateDataset& da = ia->second;
    const StateDataset& db = ib->second;
    if (ia->first != ib->first || da.columns != db.columns ||
        da.values.index() != db.values.index() || da.size() != db.size()) {
      return false;
    }
    const bool same = std::visit(
        [&](const auto& va) {
          const auto& vb = std::get<std::decay_t<decltype(va)>>(db.values);
          return va.empty() || std::memcmp(va.data(), vb.data(), va.size() * sizeof(va[0])) == 0;
        },
        da.values);
    if (!same) return false;
  }
  for (auto ia = a.attributes.begin(), ib = b.attributes.begin(); ia != a.attributes.end();
       ++ia, ++ib) {
    if (ia->first != ib->first || ia->second.index() != ib->second.index()) return false;
    if (const auto* x = std::get_if<double>(&ia->second)) {
      if (std::bit_cast<std::uint64_t>(*x) !=
          std::bit_cast<std::uint64_t>(std::get<double>(ib->second))) {
        return false;
      }
    } else if (ia->second != ib->second) {
      return false;
    }
  }
  return true;
}

// ---- HDF5 plumbing ----------------------------------------------------------------------------

namespace {

constexpr std::string_view kFixRewrite = "use an earlier checkpoint or write the file again";
constexpr std::string_view kFixGiveStateFile =
    "give the path of a packing or checkpoint written by tiltdem";
constexpr std::array<std::string_view, 5> kReservedRootAttributes = {
    "format", "format_version", "kind", "created_by", "complete"};
constexpr const char* kDatasetCrcAttribute = "crc32";
constexpr int kMaxGroupDepth = 32;
constexpr std::size_t kMaxObjects = 1u << 20;

void run_hook(std::string_view stage) {
  if (detail::g_write_hook != nullptr) detail::g_write_hook(stage);
}

/// Owns one HDF5 identifier and closes it with the matching H5?close.
class Hid {
 public:
  using Closer = herr_t (*)(hid_t);
  Hid(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  Hid(Hid&& other) noexcept : id_(std::exchange(other.id_, -1)), closer_(other.closer_) {}
  Hid& operator=(Hid&& other) noexcept {
    if (this != &other) {
      close();
      id_ = std::exchange(other.id_, -1);
      closer_ = other.closer_;
    }
    return *this;
  }
  Hid(const Hid&) = delete;
  Hid& operator=(const Hid&) = delete;
  ~Hid() { close(); }

  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }
  /// Closes now; false when HDF5 reports an error (the error stack then holds why).
  bool close() {
    if (id_ < 0) return true;
    return closer_(std::exchange(id_, -1)) >= 0;
  }

 private:
  hid_t id_;
  Closer closer_;
};

/// Owns a POSIX file descriptor.
class Fd {
 public:
  explicit Fd(int fd) : fd_(fd) {}
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  ~Fd() { close(); }
  int get() const { return fd_; }
  /// Closes now; the errno of a failed close, else 0.
  int close() {
    if (fd_ < 0) return 0;
    return ::close(std::exchange(fd_, -1)) == 0 ? 0 : errno;
  }

 private:
  int fd_;
};

/// The description of the last HDF5 failure at the innermost frame (taken off the stack).
std::string take_hdf5_error() {
  std::string detail;
  H5Ewalk2(
      H5E_DEFAULT, H5E_WALK_UPWARD,
      [](unsigned n, const H5E_error2_t* err, void* out) -> herr_t {
        if (n == 0 && err->desc != nullptr) *static_cast<std::string*>(out) = err->desc;
        return 0;
      },
      &detail);
  H5Eclear2(H5E_DEFAULT);
  if (detail.size() > 200) detail = detail.substr(0, 200) + "...";
  return detail.empty() ? std::string("no details") : detail;
}

std::mutex& hdf5_mutex() {
  static std::mutex m;
  return m;
}

/// Serialises use of the HDF5 library (the Debian build is not thread-safe) and silences its
/// error printing while the session lasts; failures are reported through FileError instead.
class Hdf5Session {
 public:
  Hdf5Session() : lock_(hdf5_mutex()) {
    H5Eget_auto2(H5E_DEFAULT, &old_func_, &old_data_);
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    H5Eclear2(H5E_DEFAULT);
  }
  ~Hdf5Session() {
    H5Eclear2(H5E_DEFAULT);
    H5Eset_auto2(H5E_DEFAULT, old_func_, old_data_);
  }
  Hdf5Session(const Hdf5Session&) = delete;
  Hdf5Session& operator=(const Hdf5Session&) = delete;

 private:
  std::lock_guard<std::mutex> lock_;
  H5E_auto2_t old_func_ = nullptr;
  void* old_data_ = nullptr;
};

hid_t file_type_of(std::size_t index) {
  switch (index) {
    case 0:
      return H5T_IEEE_F64LE;
    case 1:
      return H5T_STD_I64LE;
    case 2:
      return H5T_STD_U64LE;
    default:
      return H5T_STD_U8LE;
  }
}

hid_t memory_type_of(std::size_t index) {
  switch (index) {
    case 0:
      return H5T_NATIVE_DOUBLE;
    case 1:
      return H5T_NATIVE_INT64;
    case 2:
      return H5T_NATIVE_UINT64;
    default:
      return H5T_NATIVE_UINT8;
  }
}

StateArray make_array(std::size_t index, std::size_t n) {
  switch (index) {
    case 0:
      return std::vector<double>(n);
    case 1:
      return std::vector<std::int64_t>(n);
    case 2:
      return std::vector<std::uint64_t>(n);
    default:
      return std::vector<std::uint8_t>(n);
  }
}

/// Raw bytes of an array.
std::pair<const void*, std::size_t> bytes_of(const StateArray& values) {
  return std::visit(
      [](const auto& v) {
        return std::pair<const void*, std::size_t>(v.data(), v.size() * sizeof(v[0]));
      },
      values);
}

/// File access shared by reading and writing: all objects close with the file, and no file
/// locks (the atomic rename needs none, and they fail on some network file systems).
Hid make_file_access() {
  Hid fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  if (!fapl.valid() || H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG) < 0) {
    return Hid(-1, H5Pclose);
  }
#if H5_VERSION_GE(1, 10, 7)
  if (H5Pset_file_locking(fapl.get(), false, true) < 0) return Hid(-1, H5Pclose);
#endif
  return fapl;
}

bool valid_name(std::string_view name) {
  if (name.empty() || name.size() > 255 || name == "." || name == "..") return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '-' || c == '.' || c == '+';
  });
}

/// "/a/b": a leading slash and valid names separated by single slashes.
bool valid_object_path(std::string_view path) {
  if (path.size() < 2 || path[0] != '/') return false;
  std::size_t start = 1;
  while (true) {
    const std::size_t end = path.find('/', start);
    if (!valid_name(path.substr(start, end - start))) return false;
    if (end == std::string_view::npos) return true;
    start = end + 1;
  }
}

std::string parent_of(const std::string& path) {
  const std::size_t slash = path.rfind('/');
  return slash == 0 ? std::string("/") : path.substr(0, slash);
}

std::string leaf_of(const std::string& path) {
  return path.substr(path.rfind('/') + 1);
}

bool reserved_root_attribute(std::string_view name) {
  return std::find(kReservedRootAttributes.begin(), kReservedRootAttributes.end(), name) !=
         kReservedRootAttributes.end();
}

/// Printable form of text read from a possibly damaged or foreign file.
std::string printable(std::string_view s) {
  std::string out;
  for (const char c : s.substr(0, 80)) out += (c >= 0x20 && c < 0x7f) ? c : '?';
  if (s.size() > 80) out += "...";
  return out;
}

// ---- the header: the first 512 bytes, HDF5's user block ----------------------------------------
//
// HDF5 keeps its own data after a user block that it never reads. Ours holds, as NUL-padded text,
// what is checked before HDF5 parses anything: the format and its version, the kind, the file
// size and the CRC-32 of everything after the header, the completion marker, and the header's
// own CRC-32. The writer writes it last, so a file cut short or never finished has none.

constexpr std::size_t kHeaderSize = 512;
constexpr std::string_view kMagic = "tiltdem-state\n";
constexpr std::array<char, 8> kHdf5Signature = {'\x89', 'H', 'D', 'F', '\r', '\n', '\x1a', '\n'};

struct Header {
  std::int64_t version = 0;
  StateKind kind = StateKind::checkpoint;
  std::uint64_t file_size = 0;
  std::uint32_t body_crc = 0;
};

std::string header_text(StateKind kind, std::uint64_t file_size, std::uint32_t body_crc) {
  std::string text =
      fmt::format("{}format_version {}\nkind {}\nfile_size {}\nbody_crc32 {:08x}\ncomplete\n",
                  kMagic, kStateFormatVersion, to_string(kind), file_size, body_crc);
  text += fmt::format("header_crc32 {:08x}\n", crc32(text.data(), text.size()));
  return text;
}

template <class T>
bool parse_number(std::string_view text, T& out, int base = 10) {
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), out, base);
  return ec == std::errc() && end == text.data() + text.size() && !text.empty();
}

// ---- writing ----------------------------------------------------------------------------------

/// A failed step of the writer (turned into a FileError by write_state_file).
struct WriteError {
  std::string step;
  int sys_errno = 0;
  std::string detail;
};

[[noreturn]] void throw_hdf5_write_error(const std::string& step) {
  throw WriteError{step, 0, take_hdf5_error()};
}

void check(herr_t status, const std::string& step) {
  if (status < 0) throw_hdf5_write_error(step);
}

Hid checked(Hid id, const std::string& step) {
  if (!id.valid()) throw_hdf5_write_error(step);
  return id;
}

void write_scalar_attribute(hid_t object, const char* name, hid_t file_type, hid_t memory_type,
                            const void* value, const std::string& step) {
  Hid space = checked(Hid(H5Screate(H5S_SCALAR), H5Sclose), step);
  Hid attr = checked(
      Hid(H5Acreate2(object, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose),
      step);
  check(H5Awrite(attr.get(), memory_type, value), step);
  if (!attr.close()) throw_hdf5_write_error(step);
}

/// Variable-length UTF-8 string (h5py reads it as str).
void write_string_attribute(hid_t object, const char* name, const std::string& value,
                            const std::string& step) {
  Hid type = checked(Hid(H5Tcopy(H5T_C_S1), H5Tclose), step);
  check(H5Tset_size(type.get(), H5T_VARIABLE), step);
  check(H5Tset_cset(type.get(), H5T_CSET_UTF8), step);
  const char* text = value.c_str();
  write_scalar_attribute(object, name, type.get(), type.get(), &text, step);
}

void write_attribute_value(hid_t object, const char* name, const StateAttribute& value,
                           const std::string& step) {
  if (const auto* d = std::get_if<double>(&value)) {
    write_scalar_attribute(object, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, d, step);
  } else if (const auto* i = std::get_if<std::int64_t>(&value)) {
    write_scalar_attribute(object, name, H5T_STD_I64LE, H5T_NATIVE_INT64, i, step);
  } else {
    write_string_attribute(object, name, std::get<std::string>(value), step);
  }
}

/// Checks the rules of StateData and returns the groups to create, parents first.
std::vector<std::string> plan_groups(const StateData& data, const std::string& created_by) {
  auto bad = [](const std::string& why) { throw std::invalid_argument("state data: " + why); };
  std::set<std::string> groups;
  auto add_ancestors = [&](const std::string& path) {
    for (std::string p = parent_of(path); p != "/"; p = parent_of(p)) groups.insert(p);
  };
  for (const auto& [path, ds] : data.datasets) {
    if (!valid_object_path(path)) {
      bad("dataset path '" + printable(path) +
          "' is not an absolute path of names made of letters, digits and _-.+ (e.g. "
          "/particles/x)");
    }
    if (ds.columns > 0 && ds.size() % ds.columns != 0) {
      bad(fmt::format("dataset {} has {} values, not a multiple of its {} columns", path, ds.size(),
                      ds.columns));
    }
    add_ancestors(path);
  }
  for (const auto& [path, value] : data.attributes) {
    if (!valid_object_path(path)) {
      bad("attribute path '" + printable(path) +
          "' is not an absolute path of names made of letters, digits and _-.+ (e.g. /time)");
    }
    const std::string parent = parent_of(path);
    const std::string name = leaf_of(path);
    if (parent == "/" && reserved_root_attribute(name)) {
      bad("root attribute name '" + name + "' is reserved for the file layer");
    }
    if (data.datasets.count(parent) != 0) {
      if (name == kDatasetCrcAttribute) bad("attribute " + path + ": name 'crc32' is reserved");
    } else if (parent != "/") {
      groups.insert(parent);
      add_ancestors(parent);
    }
    const auto* s = std::get_if<std::string>(&value);
    if (s != nullptr && s->find('\0') != std::string::npos) {
      bad("string attribute " + path + " contains a NUL character");
    }
  }
  for (const std::string& g : groups) {
    if (data.datasets.count(g) != 0) bad(g + " is used both as a dataset and as a group");
  }
  if (created_by.find('\0') != std::string::npos) bad("created_by contains a NUL character");
  return {groups.begin(), groups.end()};
}

/// Builds the whole file in memory with HDF5's core driver: HDF5 never touches the disk, so a
/// full disk cannot leave the library in a broken state (HDF5 1.10 crashes at exit after a
/// failed write), and the bytes are written, checked and synced by write_state_file itself.
/// The first kHeaderSize bytes (the user block) are left zero for the header.
std::vector<char> build_image(const std::string& name, const StateData& data,
                              const std::string& created_by,
                              const std::vector<std::string>& groups) {
  const std::string setup = "preparing the file in memory";
  std::size_t payload = 64 * 1024;
  for (const auto& [path, ds] : data.datasets) payload += bytes_of(ds.values).second + 1024;
  Hid fapl = checked(make_file_access(), setup);
  check(H5Pset_fapl_core(fapl.get(), payload, false), setup);
  // The default (earliest) object formats: any HDF5 reader opens the file. (The 1.8 formats would
  // checksum HDF5's metadata, but H5Fget_file_image of HDF5 1.10 returns them with a wrong
  // superblock checksum; the CRC-32 in the header covers every byte anyway.)
  Hid fcpl = checked(Hid(H5Pcreate(H5P_FILE_CREATE), H5Pclose), setup);
  check(H5Pset_userblock(fcpl.get(), kHeaderSize), setup);
  // No modification times in object headers: the same data gives the same bytes.
  check(H5Pset_obj_track_times(fcpl.get(), false), setup);
  Hid gcpl = checked(Hid(H5Pcreate(H5P_GROUP_CREATE), H5Pclose), setup);
  check(H5Pset_obj_track_times(gcpl.get(), false), setup);
  Hid dcpl = checked(Hid(H5Pcreate(H5P_DATASET_CREATE), H5Pclose), setup);
  check(H5Pset_obj_track_times(dcpl.get(), false), setup);
  check(H5Pset_fill_time(dcpl.get(), H5D_FILL_TIME_NEVER), setup);

  Hid file =
      checked(Hid(H5Fcreate(name.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()), H5Fclose), setup);
  Hid root = checked(Hid(H5Gopen2(file.get(), "/", H5P_DEFAULT), H5Gclose), setup);
  const std::string header_step = "writing the root attributes";
  write_string_attribute(root.get(), "format", std::string(kStateFormatName), header_step);
  write_scalar_attribute(root.get(), "format_version", H5T_STD_I64LE, H5T_NATIVE_INT64,
                         &kStateFormatVersion, header_step);
  write_string_attribute(root.get(), "kind", std::string(to_string(data.kind)), header_step);
  write_string_attribute(root.get(), "created_by", created_by, header_step);

  for (const std::string& g : groups) {
    Hid group = checked(
        Hid(H5Gcreate2(file.get(), g.c_str(), H5P_DEFAULT, gcpl.get(), H5P_DEFAULT), H5Gclose),
        "creating group " + g);
    if (!group.close()) throw_hdf5_write_error("creating group " + g);
  }

  for (const auto& [path, ds] : data.datasets) {
    const std::string step = "writing dataset " + path;
    const int rank = ds.columns == 0 ? 1 : 2;
    const std::array<hsize_t, 2> dims = {ds.rows(), ds.columns};
    Hid space = checked(Hid(H5Screate_simple(rank, dims.data(), nullptr), H5Sclose), step);
    const std::size_t index = ds.values.index();
    Hid dset = checked(Hid(H5Dcreate2(file.get(), path.c_str(), file_type_of(index), space.get(),
                                      H5P_DEFAULT, dcpl.get(), H5P_DEFAULT),
                           H5Dclose),
                       step);
    const auto [bytes, size] = bytes_of(ds.values);
    if (size > 0) {
      check(H5Dwrite(dset.get(), memory_type_of(index), H5S_ALL, H5S_ALL, H5P_DEFAULT, bytes),
            step);
    }
    const std::uint32_t crc = crc32(bytes, size);
    write_scalar_attribute(dset.get(), kDatasetCrcAttribute, H5T_STD_U32LE, H5T_NATIVE_UINT32, &crc,
                           step);
    if (!dset.close()) throw_hdf5_write_error(step);
    run_hook("dataset");
  }

  for (const auto& [path, value] : data.attributes) {
    const std::string step = "writing attribute " + path;
    Hid object =
        checked(Hid(H5Oopen(file.get(), parent_of(path).c_str(), H5P_DEFAULT), H5Oclose), step);
    write_attribute_value(object.get(), leaf_of(path).c_str(), value, step);
    if (!object.close()) throw_hdf5_write_error(step);
  }

  const std::string finish = "finishing the file in memory";
  const std::int64_t complete = 1;
  write_scalar_attribute(root.get(), "complete", H5T_STD_I64LE, H5T_NATIVE_INT64, &complete,
                         finish);
  if (!root.close()) throw_hdf5_write_error(finish);
  check(H5Fflush(file.get(), H5F_SCOPE_GLOBAL), finish);
  // The image starts at the superblock; the user block in front of it is ours to fill.
  const ssize_t size = H5Fget_file_image(file.get(), nullptr, 0);
  if (size <= 0) throw_hdf5_write_error(finish);
  std::vector<char> image(kHeaderSize + static_cast<std::size_t>(size), '\0');
  if (H5Fget_file_image(file.get(), image.data() + kHeaderSize, static_cast<std::size_t>(size)) !=
      size) {
    throw_hdf5_write_error(finish);
  }
  if (!file.close()) throw_hdf5_write_error(finish);
  if (!std::equal(kHdf5Signature.begin(), kHdf5Signature.end(), image.begin() + kHeaderSize)) {
    throw WriteError{finish, 0, "the file image does not start with the HDF5 signature"};
  }
  return image;
}

void write_all(int fd, const char* bytes, std::size_t n, off_t offset, const std::string& step) {
  while (n > 0) {
    const ssize_t done = ::pwrite(fd, bytes, n, offset);
    if (done < 0 && errno == EINTR) continue;
    if (done <= 0) throw WriteError{step, done < 0 ? errno : ENOSPC, ""};
    bytes += done;
    n -= static_cast<std::size_t>(done);
    offset += done;
  }
}

/// Writes the image to `tmp`: the HDF5 part first, the header (with the completion marker) last,
/// then fsync and close, each checked.
void write_image(const fs::path& tmp, std::vector<char>& image, StateKind kind) {
  const std::string step = "writing the file";
  Fd fd(::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644));
  if (fd.get() < 0) {
    throw WriteError{"creating the temporary file '" + tmp.string() + "'", errno, ""};
  }
  run_hook("created");
  const std::uint32_t body_crc = crc32(image.data() + kHeaderSize, image.size() - kHeaderSize);
  write_all(fd.get(), image.data() + kHeaderSize, image.size() - kHeaderSize, kHeaderSize, step);
  run_hook("body_written");
  const std::string header = header_text(kind, image.size(), body_crc);
  std::copy(header.begin(), header.end(), image.begin());
  write_all(fd.get(), image.data(), kHeaderSize, 0, step);
  if (::fsync(fd.get()) != 0) throw WriteError{"syncing the file to disk", errno, ""};
  if (const int err = fd.close(); err != 0) throw WriteError{"closing the file", err, ""};
}

void fsync_directory(const fs::path& dir) {
  Fd fd(::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC));
  // Some file systems cannot sync a directory; the rename is still atomic there.
  if (fd.get() < 0 || (::fsync(fd.get()) != 0 && errno != EINVAL && errno != ENOTSUP)) {
    throw WriteError{"syncing directory '" + dir.string() + "'", errno, ""};
  }
}

FileError describe_write_error(const fs::path& path, const WriteError& e) {
  if (e.sys_errno == ENOSPC || e.sys_errno == EDQUOT) {
    return FileError(path, "cannot write: disk full (no space left on device) while " + e.step,
                     "free disk space or choose another output directory, then write again");
  }
  const std::string why =
      e.sys_errno != 0 ? std::string(std::strerror(e.sys_errno)) : "HDF5: " + e.detail;
  return FileError(path, "cannot write: " + e.step + " failed (" + why + ")",
                   "check that the directory exists, is writable and has free space");
}

}  // namespace

void write_state_file(const fs::path& path, const StateData& data) {
  const std::string created_by =
      data.created_by.empty() ? std::string("tiltdem ") + TILTDEM_VERSION : data.created_by;
  const std::vector<std::string> groups = plan_groups(data, created_by);
  const fs::path dir = path.has_parent_path() ? path.parent_path() : fs::path(".");
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    throw FileError(path, "cannot write: directory '" + dir.string() + "' does not exist",
                    "create it first or choose another path");
  }
  const fs::path tmp = path.string() + ".tmp." + std::to_string(::getpid());
  try {
    std::vector<char> image;
    {
      const Hdf5Session session;
      image = build_image(tmp.string(), data, created_by, groups);
    }
    write_image(tmp, image, data.kind);
    run_hook("before_rename");
    if (std::rename(tmp.c_str(), path.c_str()) != 0) {
      throw WriteError{"renaming '" + tmp.string() + "' to the final name", errno, ""};
    }
  } catch (const WriteError& e) {
    ::unlink(tmp.c_str());
    throw describe_write_error(path, e);
  } catch (...) {
    ::unlink(tmp.c_str());
    throw;
  }
  try {
    fsync_directory(dir);
  } catch (const WriteError& e) {
    throw describe_write_error(path, e);
  }
}

// ---- reading ----------------------------------------------------------------------------------

namespace {

std::string fix_for_kind(StateKind kind) {
  return kind == StateKind::packing ? "give a packing written by `tiltdem prepare`"
                                    : "give a checkpoint from a run's checkpoints/ directory";
}

/// The state file on disk, checked before HDF5 sees it: the header, the size and the CRC-32 of
/// every byte. Anything that is not an intact tiltdem state file is refused here.
class InputFile {
 public:
  explicit InputFile(const fs::path& path) : path_(path), fd_(open_regular_file(path)) {
    struct stat info {};
    if (::fstat(fd_.get(), &info) != 0) fail_io("cannot read the file size");
    size_ = static_cast<std::uint64_t>(info.st_size);
  }

  /// Reads and checks the header; throws for everything that is not a tiltdem state file of a
  /// version this program reads, with a finished header.
  Header read_header() {
    std::array<char, kHeaderSize> block{};
    const std::size_t have = std::min<std::uint64_t>(size_, kHeaderSize);
    read_exact(block.data(), have, 0);
    const std::string_view head(block.data(), have);
    if (size_ == 0) incomplete("it is empty");
    if (head.substr(0, kMagic.size()) != kMagic) {
      if (have < kMagic.size() && kMagic.substr(0, have) == head) {
        incomplete(fmt::format("only {} bytes", size_));
      }
      if (std::all_of(head.begin(), head.end(), [](char c) { return c == 0; })) {
        incomplete("no completion marker");
      }
      if (has_hdf5_signature()) refuse_foreign_hdf5();
      throw FileError(path_, "not an HDF5 file (no HDF5 signature)", kFixGiveStateFile);
    }

    // A whole file is its header and an HDF5 part, so a cut inside the header is a short file.
    if (size_ <= kHeaderSize) incomplete(fmt::format("only {} bytes", size_));
    const std::string_view text = head.substr(0, std::min(head.find('\0'), head.size()));
    const bool padding_zero =
        std::all_of(head.begin() + text.size(), head.end(), [](char c) { return c == 0; });
    std::vector<std::string_view> lines;
    for (std::size_t at = 0; at < text.size();) {
      const std::size_t end = text.find('\n', at);
      if (end == std::string_view::npos) break;  // unterminated: caught by the checks below
      lines.push_back(text.substr(at, end - at));
      at = end + 1;
    }
    const std::string_view version_key = "format_version ";
    Header h;
    if (lines.size() < 2 || lines[1].substr(0, version_key.size()) != version_key ||
        !parse_number(lines[1].substr(version_key.size()), h.version)) {
      damaged_header();
    }
    const std::string_view crc_key = "header_crc32 ";
    const std::size_t crc_at = text.rfind(crc_key);
    std::uint32_t stored_crc = 0;
    const bool crc_ok = crc_at != std::string_view::npos && text.back() == '\n' &&
                        parse_number(text.substr(crc_at + crc_key.size(),
                                                 text.size() - 1 - crc_at - crc_key.size()),
                                     stored_crc, 16) &&
                        crc32(text.data(), crc_at) == stored_crc && padding_zero;
    if (h.version > kStateFormatVersion) {
      throw FileError(
          path_,
          fmt::format("format version {} is newer than this program supports ({}){}", h.version,
                      kStateFormatVersion, crc_ok ? "" : ", or its header is damaged"),
          "read it with a newer version of tiltdem");
    }
    if (h.version < 1 || !crc_ok) damaged_header();

    bool complete = false, kind = false, file_size = false, body_crc = false;
    for (std::size_t k = 2; k + 1 < lines.size(); ++k) {
      const std::string_view line = lines[k];
      const std::size_t space = line.find(' ');
      const std::string_view key = line.substr(0, space);
      const std::string_view value = space == std::string_view::npos ? "" : line.substr(space + 1);
      if (key == "complete") {
        complete = true;
      } else if (key == "kind" && (value == "packing" || value == "checkpoint")) {
        h.kind = value == "packing" ? StateKind::packing : StateKind::checkpoint;
        kind = true;
      } else if (key == "file_size") {
        file_size = parse_number(value, h.file_size);
      } else if (key == "body_crc32") {
        body_crc = parse_number(value, h.body_crc, 16);
      }
    }
    if (!complete) incomplete("no completion marker");
    if (!kind || !file_size || !body_crc || h.file_size < kHeaderSize) damaged_header();
    return h;
  }

  /// Checks the size and the CRC-32 of everything after the header.
  void verify_body(const Header& h) {
    if (size_ < h.file_size) {
      incomplete(fmt::format("{} of its {} bytes", size_, h.file_size));
    }
    if (size_ > h.file_size) {
      throw FileError(path_,
                      fmt::format("the file has {} bytes but its header says {}: file is corrupted",
                                  size_, h.file_size),
                      kFixRewrite);
    }
    std::vector<char> buffer(std::min<std::uint64_t>(size_, 1u << 20));
    std::uint32_t crc = 0;
    for (std::uint64_t at = kHeaderSize; at < size_;) {
      const std::size_t n = std::min<std::uint64_t>(buffer.size(), size_ - at);
      read_exact(buffer.data(), n, at);
      crc = crc32(buffer.data(), n, crc);
      at += n;
    }
    if (crc != h.body_crc) {
      throw FileError(path_,
                      "checksum mismatch (its bytes changed after it was written): file is "
                      "corrupted",
                      kFixRewrite);
    }
  }

  std::uint64_t size() const { return size_; }

 private:
  static int open_regular_file(const fs::path& path) {
    std::error_code ec;
    const fs::file_status st = fs::status(path, ec);
    if (st.type() == fs::file_type::not_found) {
      throw FileError(path, "file not found", "check the path");
    }
    if (ec) {
      throw FileError(path, "cannot access the file (" + ec.message() + ")",
                      "check the path and its permissions");
    }
    if (fs::is_directory(st)) {
      throw FileError(path, "is a directory, not a file", kFixGiveStateFile);
    }
    if (!fs::is_regular_file(st)) throw FileError(path, "is not a regular file", kFixGiveStateFile);
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) {
      throw FileError(path, fmt::format("cannot open for reading ({})", std::strerror(errno)),
                      "check the file's permissions");
    }
    return fd;
  }
  [[noreturn]] void fail_io(const std::string& what) const {
    throw FileError(path_, fmt::format("{} ({})", what, std::strerror(errno)), "check the disk");
  }
  [[noreturn]] void incomplete(const std::string& why) const {
    throw FileError(path_, "truncated or incomplete file (" + why + ")",
                    "it was not written to the end (interrupted writer or partial copy); " +
                        std::string(kFixRewrite));
  }
  [[noreturn]] void damaged_header() const {
    throw FileError(path_, "damaged header: file is corrupted", kFixRewrite);
  }

  void read_exact(char* out, std::size_t n, std::uint64_t offset) const {
    while (n > 0) {
      const ssize_t got = ::pread(fd_.get(), out, n, static_cast<off_t>(offset));
      if (got < 0 && errno == EINTR) continue;
      if (got < 0) fail_io("cannot read the file");
      if (got == 0) incomplete("it became shorter while being read");
      out += got;
      n -= static_cast<std::size_t>(got);
      offset += static_cast<std::uint64_t>(got);
    }
  }

  /// HDF5 looks for its signature at 0, 512, 1024, 2048, ... (after a user block).
  bool has_hdf5_signature() const {
    for (std::uint64_t at = 0; at + kHdf5Signature.size() <= size_; at = at == 0 ? 512 : 2 * at) {
      std::array<char, 8> buf{};
      read_exact(buf.data(), buf.size(), at);
      if (buf == kHdf5Signature) return true;
    }
    return false;
  }

  /// An HDF5 file without our header: say what it is.
  [[noreturn]] void refuse_foreign_hdf5() const;

  fs::path path_;
  Fd fd_;
  std::uint64_t size_ = 0;
};

/// Reads attributes of an open HDF5 object; every problem becomes a FileError naming the file.
class AttributeReader {
 public:
  explicit AttributeReader(fs::path path) : path_(std::move(path)) {}

  [[noreturn]] void corrupt(const std::string& problem) const {
    throw FileError(path_, problem + ": file is corrupted", kFixRewrite);
  }
  [[noreturn]] void hdf5_corrupt(const std::string& what) const {
    corrupt("HDF5 cannot read " + what + " (" + printable(take_hdf5_error()) + ")");
  }

  bool exists(hid_t object, const char* name) const {
    const htri_t r = H5Aexists(object, name);
    if (r < 0) hdf5_corrupt(fmt::format("attribute '{}'", name));
    return r > 0;
  }

  std::string read_string(hid_t object, const char* name, const std::string& where) const {
    auto [attr, type] = open_scalar(object, name, where);
    if (H5Tget_class(type.get()) != H5T_STRING) corrupt("attribute " + where + " is not a string");
    const htri_t variable = H5Tis_variable_str(type.get());
    if (variable < 0) hdf5_corrupt("attribute " + where);
    if (variable > 0) {
      Hid memory(H5Tcopy(H5T_C_S1), H5Tclose);
      char* text = nullptr;
      if (!memory.valid() || H5Tset_size(memory.get(), H5T_VARIABLE) < 0 ||
          H5Tset_cset(memory.get(), H5Tget_cset(type.get())) < 0 ||
          H5Aread(attr.get(), memory.get(), &text) < 0) {
        hdf5_corrupt("attribute " + where);
      }
      std::string out = text != nullptr ? text : "";
      H5free_memory(text);
      return out;
    }
    const std::size_t size = H5Tget_size(type.get());  // a fixed-length string (other programs)
    if (size == 0 || size > (std::size_t{1} << 20)) corrupt("attribute " + where + " is damaged");
    std::string out(size, '\0');
    if (H5Aread(attr.get(), type.get(), out.data()) < 0) hdf5_corrupt("attribute " + where);
    out.resize(std::min(out.find('\0'), out.size()));
    return out;
  }

  std::int64_t read_integer(hid_t object, const char* name, const std::string& where) const {
    if (!exists(object, name)) corrupt("missing attribute " + where);
    auto [attr, type] = open_scalar(object, name, where);
    if (H5Tget_class(type.get()) != H5T_INTEGER) {
      corrupt("attribute " + where + " is not an integer");
    }
    std::int64_t value = 0;
    if (H5Aread(attr.get(), H5T_NATIVE_INT64, &value) < 0) hdf5_corrupt("attribute " + where);
    return value;
  }

  /// A user attribute: a float64, int64 or string scalar.
  StateAttribute read_user(hid_t object, const char* name, const std::string& where) const {
    auto [attr, type] = open_scalar(object, name, where);
    const H5T_class_t cls = H5Tget_class(type.get());
    const std::size_t size = H5Tget_size(type.get());
    if (cls == H5T_FLOAT && size == 8) {
      double value = 0;
      if (H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &value) < 0) hdf5_corrupt("attribute " + where);
      return value;
    }
    if (cls == H5T_INTEGER && size == 8 && H5Tget_sign(type.get()) == H5T_SGN_2) {
      std::int64_t value = 0;
      if (H5Aread(attr.get(), H5T_NATIVE_INT64, &value) < 0) hdf5_corrupt("attribute " + where);
      return value;
    }
    if (cls == H5T_STRING) return read_string(object, name, where);
    corrupt("attribute " + where + " has an unsupported type");
  }

  std::vector<std::string> names(hid_t object, const std::string& where) const {
    std::vector<std::string> out;
    const herr_t r = H5Aiterate2(
        object, H5_INDEX_NAME, H5_ITER_INC, nullptr,
        [](hid_t, const char* name, const H5A_info_t*, void* data) -> herr_t {
          auto* v = static_cast<std::vector<std::string>*>(data);
          if (v->size() >= kMaxObjects) return 1;
          v->emplace_back(name);
          return 0;
        },
        &out);
    if (r < 0) hdf5_corrupt("the attributes of " + where);
    return out;
  }

  const fs::path& path() const { return path_; }

 private:
  /// Opens a scalar attribute and its type.
  std::pair<Hid, Hid> open_scalar(hid_t object, const char* name, const std::string& where) const {
    Hid attr(H5Aopen(object, name, H5P_DEFAULT), H5Aclose);
    if (!attr.valid()) hdf5_corrupt("attribute " + where);
    Hid space(H5Aget_space(attr.get()), H5Sclose);
    if (!space.valid()) hdf5_corrupt("attribute " + where);
    if (H5Sget_simple_extent_type(space.get()) != H5S_SCALAR) {
      corrupt("attribute " + where + " is not a scalar");
    }
    Hid type(H5Aget_type(attr.get()), H5Tclose);
    if (!type.valid()) hdf5_corrupt("attribute " + where);
    return {std::move(attr), std::move(type)};
  }

  fs::path path_;
};

void InputFile::refuse_foreign_hdf5() const {
  const AttributeReader attrs(path_);
  Hid fapl(make_file_access());
  Hid file(fapl.valid() ? H5Fopen(path_.c_str(), H5F_ACC_RDONLY, fapl.get()) : -1, H5Fclose);
  if (!file.valid()) {
    throw FileError(path_,
                    "not a tiltdem state file (an HDF5 file that HDF5 cannot open: " +
                        printable(take_hdf5_error()) + ")",
                    kFixGiveStateFile);
  }
  Hid root(H5Gopen2(file.get(), "/", H5P_DEFAULT), H5Gclose);
  if (!root.valid() || !attrs.exists(root.get(), "format")) {
    throw FileError(
        path_, "not a tiltdem state file (missing format attribute)",
        "it is an HDF5 file written by another program; " + std::string(kFixGiveStateFile));
  }
  const std::string format = attrs.read_string(root.get(), "format", "/format");
  if (format == kStateFormatName) {
    throw FileError(path_,
                    "a tiltdem state file that lost its header (rewritten by another program, "
                    "e.g. h5repack?), so its integrity cannot be checked",
                    kFixRewrite);
  }
  throw FileError(path_,
                  "not a tiltdem state file (format is '" + printable(format) + "', expected '" +
                      std::string(kStateFormatName) + "')",
                  kFixGiveStateFile);
}

/// Reads the content of a verified state file with HDF5.
class Reader {
 public:
  Reader(const fs::path& path, const Header& header, std::uint64_t file_size)
      : attrs_(path), header_(header), size_(file_size) {}

  StateData read() {
    Hid fapl(make_file_access());
    if (!fapl.valid()) attrs_.hdf5_corrupt("the file access settings");
    Hid file(H5Fopen(attrs_.path().c_str(), H5F_ACC_RDONLY, fapl.get()), H5Fclose);
    if (!file.valid()) attrs_.hdf5_corrupt("the file");
    Hid root(H5Gopen2(file.get(), "/", H5P_DEFAULT), H5Gclose);
    if (!root.valid()) attrs_.hdf5_corrupt("the root group");
    // The root attributes repeat the header for readers that use HDF5 alone; they must agree.
    if (!attrs_.exists(root.get(), "format") ||
        attrs_.read_string(root.get(), "format", "/format") != kStateFormatName ||
        attrs_.read_integer(root.get(), "format_version", "/format_version") != header_.version ||
        attrs_.read_string(root.get(), "kind", "/kind") != to_string(header_.kind) ||
        attrs_.read_integer(root.get(), "complete", "/complete") != 1) {
      attrs_.corrupt("the root attributes disagree with the header");
    }
    data_.kind = header_.kind;
    data_.created_by = attrs_.read_string(root.get(), "created_by", "/created_by");
    visit_group(root.get(), "/", 0);
    data_.source = attrs_.path();
    return std::move(data_);
  }

 private:
  enum class Owner { root, group, dataset };

  void read_user_attributes(hid_t object, const std::string& path, Owner owner) {
    const std::string prefix = path == "/" ? "" : path;
    for (const std::string& name : attrs_.names(object, path)) {
      if (owner == Owner::root && reserved_root_attribute(name)) continue;
      if (owner == Owner::dataset && name == kDatasetCrcAttribute) continue;
      const std::string where = prefix + "/" + name;
      if (!valid_name(name))
        attrs_.corrupt("unsupported attribute name '" + printable(where) + "'");
      data_.attributes.emplace(where, attrs_.read_user(object, name.c_str(), where));
    }
  }

  void visit_group(hid_t group, const std::string& path, int depth) {
    if (depth > kMaxGroupDepth) attrs_.corrupt("groups nested deeper than the file layer writes");
    read_user_attributes(group, path, path == "/" ? Owner::root : Owner::group);
    struct Link {
      std::string name;
      H5L_type_t type;
    };
    std::vector<Link> links;
    hsize_t index = 0;
    const herr_t r = H5Literate(
        group, H5_INDEX_NAME, H5_ITER_INC, &index,
        [](hid_t, const char* name, const H5L_info_t* info, void* out) -> herr_t {
          auto* v = static_cast<std::vector<Link>*>(out);
          if (v->size() >= kMaxObjects) return 1;
          v->push_back({name, info->type});
          return 0;
        },
        &links);
    if (r < 0) attrs_.hdf5_corrupt("the contents of group " + path);
    const std::string prefix = path == "/" ? "" : path;
    for (const Link& link : links) {
      const std::string child = prefix + "/" + link.name;
      if (!valid_name(link.name)) {
        attrs_.corrupt("unsupported object name '" + printable(child) + "'");
      }
      if (link.type != H5L_TYPE_HARD) attrs_.corrupt("unsupported soft or external link " + child);
      if (++objects_ > kMaxObjects) attrs_.corrupt("more objects than the file layer writes");
      Hid object(H5Oopen(group, link.name.c_str(), H5P_DEFAULT), H5Oclose);
      if (!object.valid()) attrs_.hdf5_corrupt("object " + child);
      switch (H5Iget_type(object.get())) {
        case H5I_GROUP:
          visit_group(object.get(), child, depth + 1);
          break;
        case H5I_DATASET:
          read_dataset(object.get(), child);
          read_user_attributes(object.get(), child, Owner::dataset);
          break;
        default:
          attrs_.corrupt("unsupported object " + child + " (neither a group nor a dataset)");
      }
    }
  }

  static std::optional<std::size_t> element_index(hid_t type) {
    const H5T_class_t cls = H5Tget_class(type);
    const std::size_t size = H5Tget_size(type);
    if (cls == H5T_FLOAT && size == 8) return 0;
    if (cls == H5T_INTEGER && size == 8) return H5Tget_sign(type) == H5T_SGN_2 ? 1 : 2;
    if (cls == H5T_INTEGER && size == 1 && H5Tget_sign(type) == H5T_SGN_NONE) return 3;
    return std::nullopt;
  }

  void read_dataset(hid_t dset, const std::string& path) {
    Hid space(H5Dget_space(dset), H5Sclose);
    if (!space.valid()) attrs_.hdf5_corrupt("the shape of dataset " + path);
    const int rank = H5Sget_simple_extent_ndims(space.get());
    if (rank != 1 && rank != 2) {
      attrs_.corrupt(fmt::format("dataset {} is not a 1-D or 2-D array", path));
    }
    std::array<hsize_t, 2> dims = {0, 1};
    if (H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr) < 0) {
      attrs_.hdf5_corrupt("the shape of dataset " + path);
    }
    if (rank == 2 && dims[1] == 0) attrs_.corrupt("dataset " + path + " has no columns");
    Hid type(H5Dget_type(dset), H5Tclose);
    if (!type.valid()) attrs_.hdf5_corrupt("the type of dataset " + path);
    const std::optional<std::size_t> index = element_index(type.get());
    if (!index) attrs_.corrupt("dataset " + path + " has an unsupported element type");
    const std::size_t element = H5Tget_size(file_type_of(*index));
    if (dims[0] > size_ || (dims[0] > 0 && dims[1] > size_ / dims[0] / element)) {
      attrs_.corrupt("dataset " + path + " claims more values than the file can hold");
    }
    const auto n = static_cast<std::size_t>(dims[0] * dims[1]);
    StateDataset ds{make_array(*index, n), rank == 2 ? static_cast<std::size_t>(dims[1]) : 0};
    void* buffer = std::visit([](auto& v) -> void* { return v.data(); }, ds.values);
    if (n > 0 && H5Dread(dset, memory_type_of(*index), H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer) < 0) {
      attrs_.hdf5_corrupt("the values of dataset " + path);
    }
    const auto [bytes, size] = bytes_of(ds.values);
    if (attrs_.read_integer(dset, kDatasetCrcAttribute, path + "/crc32") != crc32(bytes, size)) {
      attrs_.corrupt("checksum mismatch in dataset " + path);
    }
    data_.datasets.emplace(path, std::move(ds));
  }

  AttributeReader attrs_;
  Header header_;
  std::uint64_t size_;
  StateData data_;
  std::size_t objects_ = 0;
};

}  // namespace

StateData read_state_file(const fs::path& path, std::optional<StateKind> expected_kind) {
  InputFile in(path);
  const Header header = [&] {
    const Hdf5Session session;  // a foreign HDF5 file is opened to say what it is
    return in.read_header();
  }();
  if (expected_kind && *expected_kind != header.kind) {
    throw FileError(path,
                    fmt::format("expected a {} file but this is a {}", to_string(*expected_kind),
                                to_string(header.kind)),
                    fix_for_kind(*expected_kind));
  }
  in.verify_body(header);
  const Hdf5Session session;
  return Reader(path, header, in.size()).read();
}

}  // namespace tiltdem
