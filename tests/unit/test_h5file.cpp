// State files (src/io/h5file.hpp): round trip, every kind of damaged or foreign input, atomic
// writes under interruption and a full disk, and the Python readers documented in docs/formats.md.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <sched.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <bit>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <limits>
#include <string>
#include <thread>

#include "io/h5file.hpp"

namespace fs = std::filesystem;
using namespace tiltdem;

namespace {

/// A state that uses every type, shape and placement the layer supports, with awkward values
/// (NaN payloads, signed zeros, extremes, empty arrays and strings) and more than 8 datasets and
/// attributes per object so HDF5 uses both its compact and its dense storage.
StateData sample_state(StateKind kind = StateKind::checkpoint) {
  StateData d;
  d.kind = kind;
  d.created_by = "tiltdem test 1.2.3";
  const double nan_payload = std::bit_cast<double>(std::uint64_t{0x7ff4000000000123});
  d.put("/particles/x", std::vector<double>{0.0, -0.0, 1.5, -2.25e-310, nan_payload,
                                            std::numeric_limits<double>::infinity(),
                                            std::numeric_limits<double>::max()});
  for (int k = 0; k < 10; ++k) {
    std::vector<double> v(50);
    for (std::size_t i = 0; i < v.size(); ++i) v[i] = std::sin(1.0 + k + 0.1 * i);
    d.put("/particles/field" + std::to_string(k), std::move(v));
  }
  std::vector<double> pos(3 * 40);
  for (std::size_t i = 0; i < pos.size(); ++i) pos[i] = 0.01 * static_cast<double>(i) - 0.3;
  d.put("/particles/pos", std::move(pos), 3);
  d.put("/particles/id", std::vector<std::int64_t>{std::numeric_limits<std::int64_t>::min(), -1, 0,
                                                   1, std::numeric_limits<std::int64_t>::max()});
  d.put("/contacts/key", std::vector<std::uint64_t>{0, 1, 0x8000000000000000u,
                                                    std::numeric_limits<std::uint64_t>::max()});
  d.put("/contacts/active", std::vector<std::uint8_t>{0, 1, 127, 128, 255});
  d.put("/contacts/history", std::vector<double>{}, 3);
  d.put("/contacts/none", std::vector<std::int64_t>{});
  d.put("/rng/state", std::vector<std::uint64_t>{0x243f6a8885a308d3u, 0x13198a2e03707344u});
  d.put("/deep/a/b/grid", std::vector<std::uint8_t>{1, 2, 3, 4, 5, 6}, 2);
  d.put("/top", std::vector<double>{42.0});
  d.set_attribute("/time", 12.5);
  d.set_attribute("/step", std::int64_t{-7});
  d.set_attribute("/note", "");
  d.set_attribute("/signed_zero", -0.0);
  d.set_attribute("/protocol/phase", "tilt");
  d.set_attribute("/protocol/angle_deg", 23.75);
  d.set_attribute("/protocol/label", "θ_m ≈ 24° (UTF-8)");
  d.set_attribute("/particles/count", std::int64_t{7});
  d.set_attribute("/particles/x/unit", "m");
  for (int k = 0; k < 10; ++k) d.set_attribute("/many" + std::to_string(k), 1.0 / (k + 1));
  return d;
}

std::string read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

/// Writes `bytes` to `p`, in place when the size stays the same (truncating and rewriting a file
/// costs milliseconds on ext4, which the byte-flipping test would pay thousands of times).
void write_bytes(const fs::path& p, const std::string& bytes) {
  std::error_code ec;
  const bool same_size = fs::file_size(p, ec) == bytes.size() && !ec;
  std::ofstream out(p, same_size ? std::ios::binary | std::ios::in | std::ios::out
                                 : std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

constexpr std::size_t kHeaderSize = 512;

/// The header text of a state file up to (without) its header_crc32 line.
std::string header_body(const std::string& bytes) {
  const std::string text = bytes.substr(0, bytes.find('\0'));
  return text.substr(0, text.find("header_crc32 "));
}

/// Replaces the header by `body` and a matching header_crc32 line, as a writer would.
void set_header(std::string& bytes, const std::string& body) {
  char crc[16];
  std::snprintf(crc, sizeof crc, "%08x", crc32(body.data(), body.size()));
  std::string header = body + "header_crc32 " + crc + "\n";
  header.resize(kHeaderSize, '\0');
  bytes.replace(0, kHeaderSize, header);
}

/// Replaces the line starting with `key` in the header (keeping the header's own CRC valid).
void set_header_line(std::string& bytes, const std::string& key, const std::string& line) {
  std::string body = header_body(bytes);
  const std::size_t at = body.find(key);
  ASSERT_NE(at, std::string::npos) << key;
  body.replace(at, body.find('\n', at) + 1 - at, line.empty() ? "" : line + "\n");
  set_header(bytes, body);
}

/// Makes the header's body_crc32 match the bytes after the header (as if a writer wrote them).
void refresh_body_crc(std::string& bytes) {
  char line[32];
  std::snprintf(line, sizeof line, "body_crc32 %08x",
                crc32(bytes.data() + kHeaderSize, bytes.size() - kHeaderSize));
  set_header_line(bytes, "body_crc32 ", line);
}

/// The message of the FileError that reading `p` throws ("" with a test failure if none).
std::string read_error(const fs::path& p, std::optional<StateKind> kind = std::nullopt) {
  try {
    read_state_file(p, kind);
  } catch (const FileError& e) {
    return e.what();
  }
  ADD_FAILURE() << "reading " << p << " did not throw FileError";
  return "";
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

/// Names in `dir` other than `keep`.
std::vector<std::string> other_files(const fs::path& dir, const std::string& keep = "") {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (name != keep) out.push_back(name);
  }
  return out;
}

class StateFile : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("tiltdem_h5_" + std::to_string(::getpid()) + "_" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    detail::set_state_write_hook(nullptr);
    fs::remove_all(dir_);
  }
  fs::path path(const std::string& name) const { return dir_ / name; }

  fs::path dir_;
};
using StateFileDeathTest = StateFile;

/// Opens a file with the plain HDF5 API (to make valid HDF5 edits a user or a program could make).
hid_t open_rdwr(const fs::path& p) {
  return H5Fopen(p.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
}

std::uint32_t bitwise_crc32(const std::string& s) {
  std::uint32_t c = 0xFFFFFFFFu;
  for (const unsigned char b : s) {
    c ^= b;
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? (c >> 1) ^ 0xEDB88320u : c >> 1;
  }
  return ~c;
}

}  // namespace

TEST(Crc32, matches_the_zlib_check_value_and_chains) {
  EXPECT_EQ(crc32("123456789", 9), 0xCBF43926u);
  EXPECT_EQ(crc32("", 0), 0u);
  std::string s;
  for (int i = 0; i < 100; ++i) {
    EXPECT_EQ(crc32(s.data(), s.size()), bitwise_crc32(s)) << "length " << s.size();
    s += static_cast<char>(i * 37 + 11);
  }
  const std::uint32_t head = crc32(s.data(), 13);
  EXPECT_EQ(crc32(s.data() + 13, s.size() - 13, head), crc32(s.data(), s.size()));
}

TEST_F(StateFile, round_trip_of_every_type_is_bitwise) {
  const StateData written = sample_state();
  write_state_file(path("a.h5"), written);
  const StateData back = read_state_file(path("a.h5"), StateKind::checkpoint);
  EXPECT_TRUE(bitwise_equal(written, back));
  EXPECT_EQ(back.source, path("a.h5"));
  EXPECT_EQ(back.datasets.size(), written.datasets.size());
  EXPECT_EQ(back.attributes.size(), written.attributes.size());
  EXPECT_EQ(std::bit_cast<std::uint64_t>(back.get<double>("/particles/x")[4]),
            std::uint64_t{0x7ff4000000000123});
  EXPECT_TRUE(std::signbit(back.get<double>("/particles/x")[1]));
  EXPECT_EQ(back.get<double>("/particles/pos", 3).size(), 120u);
  EXPECT_EQ(back.datasets.at("/particles/pos").rows(), 40u);
  EXPECT_EQ(back.get<std::uint8_t>("/deep/a/b/grid", 2).size(), 6u);
  EXPECT_TRUE(back.get<double>("/contacts/history", 3).empty());
  EXPECT_EQ(back.get<std::int64_t>("/particles/id")[0], std::numeric_limits<std::int64_t>::min());
  EXPECT_EQ(back.get<std::uint64_t>("/contacts/key")[3], std::numeric_limits<std::uint64_t>::max());
  EXPECT_EQ(back.attribute<std::string>("/protocol/label"), "θ_m ≈ 24° (UTF-8)");
  EXPECT_EQ(back.attribute<std::string>("/note"), "");
  EXPECT_EQ(back.attribute<std::string>("/particles/x/unit"), "m");
  EXPECT_EQ(back.attribute<std::int64_t>("/step"), -7);
  EXPECT_TRUE(std::signbit(back.attribute<double>("/signed_zero")));
}

TEST_F(StateFile, default_creator_names_this_program) {
  StateData d;
  d.kind = StateKind::packing;
  d.put("/particles/x", std::vector<double>{1.0});
  write_state_file(path("p.h5"), d);
  const StateData back = read_state_file(path("p.h5"), StateKind::packing);
  EXPECT_EQ(back.created_by, std::string("tiltdem ") + TILTDEM_VERSION);
  EXPECT_EQ(back.kind, StateKind::packing);
}

TEST_F(StateFile, same_data_gives_the_same_bytes) {
  write_state_file(path("a.h5"), sample_state());
  write_state_file(path("b.h5"), sample_state());
  EXPECT_EQ(read_bytes(path("a.h5")), read_bytes(path("b.h5")));
}

TEST_F(StateFile, rewrite_replaces_the_old_file) {
  StateData old_state = sample_state();
  old_state.set_attribute("/time", 1.0);
  write_state_file(path("a.h5"), old_state);
  write_state_file(path("a.h5"), sample_state());
  EXPECT_TRUE(bitwise_equal(read_state_file(path("a.h5"), std::nullopt), sample_state()));
  EXPECT_EQ(other_files(dir_, "a.h5"), std::vector<std::string>{});
}

TEST_F(StateFile, getters_name_the_file_dataset_and_type) {
  write_state_file(path("a.h5"), sample_state());
  const StateData back = read_state_file(path("a.h5"), std::nullopt);
  try {
    back.get<std::int64_t>("/particles/x");
    ADD_FAILURE() << "no throw";
  } catch (const FileError& e) {
    EXPECT_TRUE(contains(e.what(), path("a.h5").string())) << e.what();
    EXPECT_TRUE(contains(e.what(), "/particles/x is a 1-D float64 array")) << e.what();
  }
  EXPECT_THROW(back.get<double>("/particles/pos"), FileError);  // it has 3 columns
  try {
    back.get<double>("/particles/radius");
    ADD_FAILURE() << "no throw";
  } catch (const FileError& e) {
    EXPECT_TRUE(contains(e.what(), "missing dataset /particles/radius")) << e.what();
  }
  EXPECT_THROW(back.attribute<double>("/step"), FileError);
  EXPECT_THROW(back.attribute<double>("/nope"), FileError);
}

TEST_F(StateFile, invalid_data_is_refused_before_any_file_is_written) {
  const auto refused = [&](const std::string& what, auto&& change) {
    StateData d = sample_state();
    change(d);
    EXPECT_THROW(write_state_file(path("a.h5"), d), std::invalid_argument) << what;
  };
  refused("relative path", [](StateData& d) { d.put("particles/y", std::vector<double>{1}); });
  refused("empty name", [](StateData& d) { d.put("/particles//y", std::vector<double>{1}); });
  refused("trailing slash", [](StateData& d) { d.put("/particles/", std::vector<double>{1}); });
  refused("space", [](StateData& d) { d.put("/par ticles/y", std::vector<double>{1}); });
  refused("dot name", [](StateData& d) { d.put("/particles/..", std::vector<double>{1}); });
  refused("columns", [](StateData& d) { d.put("/p/q", std::vector<double>{1, 2}, 3); });
  refused("dataset under a dataset",
          [](StateData& d) { d.put("/particles/x/y", std::vector<double>{1}); });
  refused("group under a dataset", [](StateData& d) { d.set_attribute("/top/a/b", 1.0); });
  refused("reserved root", [](StateData& d) { d.set_attribute("/format", "x"); });
  refused("reserved marker", [](StateData& d) { d.set_attribute("/complete", std::int64_t{1}); });
  refused("reserved crc", [](StateData& d) { d.set_attribute("/particles/x/crc32", 1.0); });
  refused("NUL", [](StateData& d) { d.set_attribute("/s", std::string("a\0b", 3)); });
  EXPECT_EQ(other_files(dir_), std::vector<std::string>{});
}

TEST_F(StateFile, missing_directory_is_refused_by_name) {
  try {
    write_state_file(path("nowhere") / "a.h5", sample_state());
    ADD_FAILURE() << "no throw";
  } catch (const FileError& e) {
    EXPECT_TRUE(contains(e.what(), "directory '" + path("nowhere").string() + "' does not exist"))
        << e.what();
  }
}

TEST_F(StateFile, attribute_on_a_group_without_datasets_creates_the_group) {
  StateData d;
  d.set_attribute("/protocol/phase", "settle");
  write_state_file(path("a.h5"), d);
  d.created_by = std::string("tiltdem ") + TILTDEM_VERSION;
  EXPECT_TRUE(bitwise_equal(read_state_file(path("a.h5"), std::nullopt), d));
}

TEST_F(StateFile, missing_file_is_refused_with_its_name) {
  const std::string msg = read_error(path("nope.h5"));
  EXPECT_TRUE(contains(msg, path("nope.h5").string())) << msg;
  EXPECT_TRUE(contains(msg, "file not found")) << msg;
  EXPECT_TRUE(contains(read_error(dir_), "is a directory")) << read_error(dir_);
}

TEST_F(StateFile, text_file_is_not_an_hdf5_file) {
  write_bytes(path("notes.h5"), "time,angle\n0,0\n1,0.5\n");
  const std::string msg = read_error(path("notes.h5"));
  EXPECT_TRUE(contains(msg, "not an HDF5 file")) << msg;
  EXPECT_TRUE(contains(msg, path("notes.h5").string())) << msg;
}

namespace {
/// Sets a variable-length string attribute on the root group (as h5py would write it).
void set_root_string(const fs::path& p, const char* name, const char* value) {
  const hid_t f = open_rdwr(p);
  ASSERT_GE(f, 0);
  const hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, H5T_VARIABLE);
  const hid_t space = H5Screate(H5S_SCALAR);
  const hid_t a = H5Acreate2(f, name, type, space, H5P_DEFAULT, H5P_DEFAULT);
  H5Awrite(a, type, &value);
  H5Aclose(a);
  H5Sclose(space);
  H5Tclose(type);
  H5Fclose(f);
}
}  // namespace

TEST_F(StateFile, foreign_hdf5_file_is_not_a_tiltdem_state_file) {
  {
    const hid_t f = H5Fcreate(path("foreign.h5").c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    const hsize_t n = 4;
    const hid_t space = H5Screate_simple(1, &n, nullptr);
    const hid_t ds =
        H5Dcreate2(f, "/data", H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    const double v[4] = {1, 2, 3, 4};
    H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v);
    H5Dclose(ds);
    H5Sclose(space);
    H5Fclose(f);
  }
  const std::string msg = read_error(path("foreign.h5"));
  EXPECT_TRUE(contains(msg, "not a tiltdem state file (missing format attribute)")) << msg;

  // Another program's file with a `format` attribute of its own.
  set_root_string(path("foreign.h5"), "format", "netcdf-like");
  const std::string msg2 = read_error(path("foreign.h5"));
  EXPECT_TRUE(contains(msg2, "not a tiltdem state file (format is 'netcdf-like'")) << msg2;
}

TEST_F(StateFile, state_file_that_lost_its_header_is_refused) {
  // What h5repack makes of a state file: the HDF5 content without the user block.
  write_state_file(path("a.h5"), sample_state());
  write_bytes(path("repacked.h5"), read_bytes(path("a.h5")).substr(kHeaderSize));
  const std::string msg = read_error(path("repacked.h5"));
  EXPECT_TRUE(contains(msg, "a tiltdem state file that lost its header")) << msg;
}

TEST_F(StateFile, newer_format_version_is_refused_naming_both_versions) {
  write_state_file(path("a.h5"), sample_state());
  std::string bytes = read_bytes(path("a.h5"));
  set_header_line(bytes, "format_version ", "format_version 7");
  write_bytes(path("v7.h5"), bytes);
  const std::string msg = read_error(path("v7.h5"));
  EXPECT_TRUE(contains(msg,
                       "format version 7 is newer than this program supports (1); read it "
                       "with a newer version of tiltdem"))
      << msg;
  set_header_line(bytes, "format_version ", "format_version 0");
  write_bytes(path("v0.h5"), bytes);
  EXPECT_TRUE(contains(read_error(path("v0.h5")), "damaged header: file is corrupted"));
}

TEST_F(StateFile, file_without_completion_marker_is_incomplete) {
  write_state_file(path("a.h5"), sample_state());
  std::string bytes = read_bytes(path("a.h5"));
  // What a writer killed after the HDF5 part leaves: no header at all.
  std::string blank = bytes;
  std::fill(blank.begin(), blank.begin() + kHeaderSize, '\0');
  write_bytes(path("blank.h5"), blank);
  const std::string msg = read_error(path("blank.h5"));
  EXPECT_TRUE(contains(msg, "truncated or incomplete file (no completion marker)")) << msg;
  EXPECT_TRUE(contains(msg, "interrupted writer or partial copy")) << msg;
  // A header without its `complete` line.
  set_header_line(bytes, "complete", "");
  write_bytes(path("unfinished.h5"), bytes);
  const std::string msg2 = read_error(path("unfinished.h5"));
  EXPECT_TRUE(contains(msg2, "truncated or incomplete file (no completion marker)")) << msg2;
}

TEST_F(StateFile, wrong_kind_is_refused) {
  write_state_file(path("ck.h5"), sample_state(StateKind::checkpoint));
  const std::string msg = read_error(path("ck.h5"), StateKind::packing);
  EXPECT_TRUE(contains(msg, "expected a packing file but this is a checkpoint")) << msg;
  write_state_file(path("pk.h5"), sample_state(StateKind::packing));
  const std::string msg2 = read_error(path("pk.h5"), StateKind::checkpoint);
  EXPECT_TRUE(contains(msg2, "expected a checkpoint file but this is a packing")) << msg2;
  EXPECT_NO_THROW(read_state_file(path("pk.h5"), std::nullopt));
}

TEST_F(StateFile, truncated_file_is_refused_at_every_cut) {
  write_state_file(path("a.h5"), sample_state());
  const std::string bytes = read_bytes(path("a.h5"));
  const std::size_t n = bytes.size();
  for (const std::size_t cut :
       {std::size_t{0}, std::size_t{1}, std::size_t{5}, std::size_t{13}, std::size_t{14},
        std::size_t{60}, std::size_t{511}, std::size_t{512}, std::size_t{600}, n / 4, n / 2,
        3 * n / 4, n - 100, n - 1}) {
    write_bytes(path("cut.h5"), bytes.substr(0, cut));
    const std::string msg = read_error(path("cut.h5"));
    EXPECT_TRUE(contains(msg, path("cut.h5").string())) << msg;
    EXPECT_TRUE(contains(msg, "truncated or incomplete file")) << "cut at " << cut << ": " << msg;
  }
  write_bytes(path("longer.h5"), bytes + "appended");
  EXPECT_TRUE(contains(read_error(path("longer.h5")), "but its header says"));
}

TEST_F(StateFile, flipped_byte_in_dataset_values_is_a_checksum_mismatch) {
  write_state_file(path("a.h5"), sample_state());
  haddr_t offset = HADDR_UNDEF;
  {
    const hid_t f = H5Fopen(path("a.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    const hid_t ds = H5Dopen2(f, "/particles/pos", H5P_DEFAULT);
    offset = H5Dget_offset(ds);
    H5Dclose(ds);
    H5Fclose(f);
  }
  ASSERT_NE(offset, HADDR_UNDEF);
  std::string bytes = read_bytes(path("a.h5"));
  ASSERT_LT(offset + 17, bytes.size());
  bytes[offset + 17] = static_cast<char>(bytes[offset + 17] ^ 0x04);
  write_bytes(path("a.h5"), bytes);
  const std::string msg = read_error(path("a.h5"));
  EXPECT_TRUE(contains(msg,
                       "checksum mismatch (its bytes changed after it was written): file is "
                       "corrupted; use an earlier checkpoint or write the file again"))
      << msg;
  // Behind a matching file checksum (a second line of defence), the dataset's own CRC-32.
  refresh_body_crc(bytes);
  write_bytes(path("a.h5"), bytes);
  const std::string msg2 = read_error(path("a.h5"));
  EXPECT_TRUE(contains(msg2, "checksum mismatch in dataset /particles/pos: file is corrupted"))
      << msg2;
}

TEST_F(StateFile, flipped_byte_in_metadata_is_refused) {
  write_state_file(path("a.h5"), sample_state());
  const std::string good = read_bytes(path("a.h5"));
  // The header's kind, HDF5's superblock, the root attribute `format`, a link name.
  const std::size_t kind_at = good.find("kind checkpoint");
  const std::size_t format_at = good.find("tiltdem-state", kHeaderSize);
  const std::size_t name_at = good.find("field7");
  ASSERT_NE(format_at, std::string::npos);
  ASSERT_NE(name_at, std::string::npos);
  for (const std::size_t at : {kind_at + 6, kHeaderSize + 30, format_at + 3, name_at + 5}) {
    std::string bytes = good;
    bytes[at] = static_cast<char>(bytes[at] ^ 0x01);
    write_bytes(path("bad.h5"), bytes);
    const std::string msg = read_error(path("bad.h5"));
    EXPECT_TRUE(contains(msg, "file is corrupted")) << "offset " << at << ": " << msg;
  }
}

TEST_F(StateFile, flipped_bytes_anywhere_are_refused) {
  const StateData written = sample_state();
  write_state_file(path("a.h5"), written);
  const std::string good = read_bytes(path("a.h5"));
  std::size_t refused = 0, tried = 0;
  // Every 3rd byte, one bit and all bits; a read either refuses or returns the data unchanged.
  for (std::size_t at = 0; at < good.size(); at += 3) {
    for (const int mask : {0x10, 0xFF}) {
      std::string bytes = good;
      bytes[at] = static_cast<char>(bytes[at] ^ mask);
      write_bytes(path("bad.h5"), bytes);
      ++tried;
      try {
        const StateData back = read_state_file(path("bad.h5"), std::nullopt);
        ASSERT_TRUE(bitwise_equal(back, written)) << "offset " << at << " accepted with changes";
      } catch (const FileError&) {
        ++refused;
      }
    }
  }
  EXPECT_EQ(refused, tried) << "of " << good.size() << " bytes";
}

TEST_F(StateFile, valid_hdf5_edits_fail_the_checksum) {
  write_state_file(path("a.h5"), sample_state());
  const std::string good = read_bytes(path("a.h5"));
  const auto edited = [&](auto&& edit) {
    write_bytes(path("e.h5"), good);
    const hid_t f = open_rdwr(path("e.h5"));
    EXPECT_GE(f, 0);
    edit(f);
    H5Fclose(f);
    return read_error(path("e.h5"));
  };
  const std::string changed = "checksum mismatch (its bytes changed after it was written)";
  std::string msg = edited([](hid_t f) {
    const hid_t a = H5Aopen(f, "time", H5P_DEFAULT);
    const double t = 13.0;
    H5Awrite(a, H5T_NATIVE_DOUBLE, &t);
    H5Aclose(a);
  });
  EXPECT_TRUE(contains(msg, changed)) << msg;
  msg = edited([](hid_t f) { H5Lmove(f, "/particles/field3", f, "/particles/fieldX", 0, 0); });
  EXPECT_TRUE(contains(msg, changed)) << msg;
  msg = edited([](hid_t f) {
    const hid_t ds = H5Dopen2(f, "/particles/id", H5P_DEFAULT);
    const std::int64_t v[5] = {1, 2, 3, 4, 5};
    H5Dwrite(ds, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, v);
    H5Dclose(ds);
  });
  EXPECT_TRUE(contains(msg, changed)) << msg;
}

namespace {
int g_hook_calls = 0;
std::string g_kill_stage;
void throw_at_third_dataset(std::string_view stage) {
  if (stage == "dataset" && ++g_hook_calls % 3 == 0) throw std::runtime_error("interrupted");
}
void kill_at_stage(std::string_view stage) {
  if (stage == g_kill_stage) ::kill(::getpid(), SIGKILL);
}
}  // namespace

TEST_F(StateFile, writer_that_throws_midway_leaves_the_old_file_intact) {
  StateData old_state = sample_state();
  old_state.set_attribute("/time", 1.0);
  write_state_file(path("a.h5"), old_state);
  g_hook_calls = 0;
  detail::set_state_write_hook(throw_at_third_dataset);
  EXPECT_THROW(write_state_file(path("a.h5"), sample_state()), std::runtime_error);
  EXPECT_THROW(write_state_file(path("b.h5"), sample_state()), std::runtime_error);
  detail::set_state_write_hook(nullptr);
  EXPECT_TRUE(bitwise_equal(read_state_file(path("a.h5"), std::nullopt), old_state));
  EXPECT_EQ(other_files(dir_, "a.h5"), std::vector<std::string>{});  // no b.h5, no temporaries
}

TEST_F(StateFileDeathTest, killed_writer_never_leaves_a_file_under_the_final_name) {
  StateData old_state = sample_state();
  old_state.set_attribute("/time", 1.0);
  for (const std::string stage : {"dataset", "created", "body_written", "before_rename"}) {
    SCOPED_TRACE(stage);
    write_state_file(path("old.h5"), old_state);
    g_kill_stage = stage;
    // Replacing an existing file, and writing a new one.
    EXPECT_EXIT(
        {
          detail::set_state_write_hook(kill_at_stage);
          write_state_file(path("old.h5"), sample_state());
        },
        ::testing::KilledBySignal(SIGKILL), "");
    EXPECT_EXIT(
        {
          detail::set_state_write_hook(kill_at_stage);
          write_state_file(path("new.h5"), sample_state());
        },
        ::testing::KilledBySignal(SIGKILL), "");
    EXPECT_TRUE(bitwise_equal(read_state_file(path("old.h5"), std::nullopt), old_state));
    EXPECT_FALSE(fs::exists(path("new.h5")));
    // The killed writers' temporaries (none before the file is created): refused while
    // unfinished; complete only once synced, just before the rename.
    const std::vector<std::string> left = other_files(dir_, "old.h5");
    EXPECT_EQ(left.size(), stage == "dataset" ? 0u : 2u);
    for (const std::string& name : left) {
      EXPECT_TRUE(contains(name, ".h5.tmp.")) << name;
      if (stage == "before_rename") {
        EXPECT_NO_THROW(read_state_file(path(name), std::nullopt));
      } else {
        const std::string msg = read_error(path(name));
        EXPECT_TRUE(contains(msg, "truncated or incomplete file")) << msg;
      }
      fs::remove(path(name));
    }
  }
}

namespace {
/// In a child process: writes a file bigger than the file-size limit, expects a FileError and no
/// file left behind, and exits with 0 when so.
[[noreturn]] void write_over_file_size_limit(const fs::path& dir) {
  ::signal(SIGXFSZ, SIG_IGN);
  const rlimit limit{64 * 1024, 64 * 1024};
  ::setrlimit(RLIMIT_FSIZE, &limit);
  StateData big;
  big.put("/particles/x", std::vector<double>(1 << 17, 1.0));
  try {
    write_state_file(dir / "big.h5", big);
  } catch (const FileError& e) {
    std::cerr << e.what() << "\n";
    std::exit(other_files(dir).empty() ? 0 : 1);
  }
  std::exit(2);
}
}  // namespace

TEST_F(StateFileDeathTest, failed_write_is_reported_and_leaves_no_file) {
  // A file-size limit makes the writes fail the way a full disk does, with EFBIG.
  EXPECT_EXIT(write_over_file_size_limit(dir_), ::testing::ExitedWithCode(0),
              "big.h5': cannot write: writing the file failed \\(File too large\\)");
}

TEST_F(StateFile, full_disk_is_reported_as_such) {
  // A 64 KiB tmpfs mounted in a private mount namespace of a child process (skipped where the
  // system does not allow it).
  fs::create_directories(path("small"));
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    if (::unshare(CLONE_NEWNS) != 0 && ::unshare(CLONE_NEWUSER | CLONE_NEWNS) != 0) ::_exit(77);
    if (::mount(nullptr, "/", nullptr, MS_REC | MS_PRIVATE, nullptr) != 0) ::_exit(77);
    if (::mount("tmpfs", path("small").c_str(), "tmpfs", 0, "size=64k") != 0) ::_exit(77);
    StateData big;
    big.put("/particles/x", std::vector<double>(1 << 17, 1.0));
    try {
      write_state_file(path("small") / "big.h5", big);
    } catch (const FileError& e) {
      std::cerr << e.what() << "\n";
      const bool said = contains(e.what(), "disk full (no space left on device)");
      ::_exit(said && other_files(path("small")).empty() ? 0 : 1);
    }
    ::_exit(2);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status));
  if (WEXITSTATUS(status) == 77) GTEST_SKIP() << "cannot mount a small tmpfs here";
  EXPECT_EQ(WEXITSTATUS(status), 0);
}

TEST_F(StateFile, threads_may_read_and_write_at_the_same_time) {
  const StateData d = sample_state();
  std::vector<std::thread> threads;
  std::vector<int> ok(4, 0);
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      const fs::path p = path("t" + std::to_string(t) + ".h5");
      for (int k = 0; k < 5; ++k) {
        write_state_file(p, d);
        ok[t] += bitwise_equal(read_state_file(p, std::nullopt), d) ? 1 : 0;
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(ok, std::vector<int>(4, 5));
}

namespace {
bool h5py_available() {
  return std::system("/usr/bin/python3 -c 'import h5py' > /dev/null 2>&1") == 0;
}

/// The fenced ```python blocks of the section "State files (HDF5)" of docs/formats.md.
std::vector<std::string> python_blocks_of_formats_doc() {
  std::ifstream in(fs::path(TILTDEM_SOURCE_DIR) / "docs" / "formats.md");
  std::vector<std::string> blocks;
  std::string line;
  bool in_section = false, in_block = false;
  while (std::getline(in, line)) {
    if (line.rfind("## ", 0) == 0) in_section = line == "## State files (HDF5)";
    if (!in_section) continue;
    if (!in_block && line == "```python") {
      in_block = true;
      blocks.emplace_back();
    } else if (in_block && line == "```") {
      in_block = false;
    } else if (in_block) {
      blocks.back() += line + "\n";
    }
  }
  return blocks;
}

/// Runs a command, returning its exit status and writing its output to `out`.
int run(const std::string& command, const fs::path& out) {
  return std::system((command + " > '" + out.string() + "' 2>&1").c_str());
}
}  // namespace

TEST_F(StateFile, python_example_reader_prints_the_groups) {
  if (!h5py_available()) GTEST_SKIP() << "/usr/bin/python3 has no h5py";
  write_state_file(path("a.h5"), sample_state());
  const std::string tool = (fs::path(TILTDEM_SOURCE_DIR) / "tools" / "read_state.py").string();
  ASSERT_EQ(run("/usr/bin/python3 '" + tool + "' '" + path("a.h5").string() + "'", path("out")), 0)
      << read_bytes(path("out"));
  const std::string out = read_bytes(path("out"));
  for (const char* part :
       {"kind: checkpoint", "format_version: 1", "/particles/pos", "(40, 3) float64",
        "/contacts/active", "uint8", "/deep/a/b/grid", "phase = tilt", "unit = m"}) {
    EXPECT_TRUE(contains(out, part)) << part << " not in:\n" << out;
  }
}

TEST_F(StateFile, python_snippets_of_the_format_doc_run_on_a_written_file) {
  if (!h5py_available()) GTEST_SKIP() << "/usr/bin/python3 has no h5py";
  const std::vector<std::string> blocks = python_blocks_of_formats_doc();
  ASSERT_GE(blocks.size(), 2u) << "docs/formats.md lost its Python snippets";
  write_state_file(path("a.h5"), sample_state());
  for (std::size_t k = 0; k < blocks.size(); ++k) {
    const fs::path script = path("snippet" + std::to_string(k) + ".py");
    write_bytes(script, blocks[k]);
    const int rc = run("/usr/bin/python3 '" + script.string() + "' '" + path("a.h5").string() + "'",
                       path("out"));
    EXPECT_EQ(rc, 0) << "snippet " << k << ":\n" << blocks[k] << read_bytes(path("out"));
  }
  // The verifying snippet (the second) refuses a changed file, and names a dataset whose values
  // changed behind a matching file checksum.
  const fs::path verify = path("snippet1.py");
  const std::string good = read_bytes(path("a.h5"));
  std::string bytes = good;
  bytes[bytes.size() / 2] = static_cast<char>(bytes[bytes.size() / 2] ^ 0x01);
  write_bytes(path("a.h5"), bytes);
  EXPECT_NE(run("/usr/bin/python3 '" + verify.string() + "' '" + path("a.h5").string() + "'",
                path("out")),
            0);
  EXPECT_TRUE(contains(read_bytes(path("out")), "checksum mismatch")) << read_bytes(path("out"));
  write_bytes(path("a.h5"), good);
  {
    const hid_t f = open_rdwr(path("a.h5"));
    ASSERT_GE(f, 0);
    const hid_t ds = H5Dopen2(f, "/particles/id", H5P_DEFAULT);
    const std::int64_t v[5] = {1, 2, 3, 4, 5};
    H5Dwrite(ds, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, v);
    H5Dclose(ds);
    H5Fclose(f);
  }
  bytes = read_bytes(path("a.h5"));
  refresh_body_crc(bytes);
  write_bytes(path("a.h5"), bytes);
  EXPECT_NE(run("/usr/bin/python3 '" + verify.string() + "' '" + path("a.h5").string() + "'",
                path("out")),
            0);
  EXPECT_TRUE(contains(read_bytes(path("out")), "checksum mismatch in dataset /particles/id"))
      << read_bytes(path("out"));
}
