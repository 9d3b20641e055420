// The recorded-data reader a block at a time (stream_recording, and
// read_recording, which reads the file in 1 MiB blocks): the same rows, lines
// and notes as the whole text parsed at once, on every sample format, on the
// real exports beside the repository (skipped, saying so, when absent), across
// block boundaries and with lines longer than a block.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "common/error.h"
#include "data/recording.h"

namespace hilstand::data {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Every block appended, as the whole read would have them.
Recording streamed(const std::string& path, std::size_t block_rows, std::size_t* blocks = nullptr,
                   std::size_t* largest_block = nullptr) {
  Recording all;
  std::size_t n = 0, largest = 0;
  Recording header = stream_recording(path, {}, block_rows, [&](const Recording& b) {
    ++n;
    largest = std::max(largest, b.size());
    all.time_s.insert(all.time_s.end(), b.time_s.begin(), b.time_s.end());
    all.current_a.insert(all.current_a.end(), b.current_a.begin(), b.current_a.end());
    all.voltage_v.insert(all.voltage_v.end(), b.voltage_v.begin(), b.voltage_v.end());
    all.power_w.insert(all.power_w.end(), b.power_w.begin(), b.power_w.end());
    all.lines.insert(all.lines.end(), b.lines.begin(), b.lines.end());
    all.pack_voltage_v.resize(b.pack_voltage_v.size());
    for (std::size_t k = 0; k < b.pack_voltage_v.size(); ++k) {
      all.pack_voltage_v[k].insert(all.pack_voltage_v[k].end(), b.pack_voltage_v[k].begin(), b.pack_voltage_v[k].end());
    }
  });
  EXPECT_EQ(header.size(), 0u) << "the Recording returned holds no rows";
  header.time_s = std::move(all.time_s);
  header.current_a = std::move(all.current_a);
  header.voltage_v = std::move(all.voltage_v);
  header.power_w = std::move(all.power_w);
  header.lines = std::move(all.lines);
  header.pack_voltage_v = std::move(all.pack_voltage_v);
  if (blocks != nullptr) *blocks = n;
  if (largest_block != nullptr) *largest_block = largest;
  return header;
}

void expect_same(const Recording& a, const Recording& b) {
  EXPECT_EQ(a.format, b.format);
  EXPECT_EQ(a.notes, b.notes);
  EXPECT_EQ(a.repeated_times, b.repeated_times);
  EXPECT_EQ(a.time_s, b.time_s);
  EXPECT_EQ(a.current_a, b.current_a);
  EXPECT_EQ(a.voltage_v, b.voltage_v);
  EXPECT_EQ(a.power_w, b.power_w);
  EXPECT_EQ(a.pack_voltage_v, b.pack_voltage_v);
  EXPECT_EQ(a.lines, b.lines);
}

std::vector<std::string> files_to_compare() {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(std::string(HILSTAND_SOURCE_DIR) + "/tests/data/samples")) {
    if (e.path().extension() != ".md") out.push_back(e.path().string());
  }
  const fs::path real = fs::path(HILSTAND_SHARED_DATA_DIR) / "real" / "exports";
  if (fs::is_directory(real)) {
    for (const auto& e : fs::directory_iterator(real)) out.push_back(e.path().string());
  }
  std::sort(out.begin(), out.end());
  return out;
}

TEST(Stream, EachFileReadsInBlocksAsTheWholeTextParsedAtOnce) {
  const auto files = files_to_compare();
  ASSERT_GE(files.size(), 10u);
  if (!fs::is_directory(fs::path(HILSTAND_SHARED_DATA_DIR) / "real" / "exports")) {
    std::cout << "[ note ] the real exports (../shared/data/real/exports) are absent: the samples only\n";
  }
  for (const auto& path : files) {
    SCOPED_TRACE(path);
    const Recording whole = parse_recording(slurp(path), path);
    expect_same(read_recording(path), whole);
    for (const std::size_t block : {1u, 7u, 1000u}) {
      std::size_t blocks = 0, largest = 0;
      const Recording r = streamed(path, block, &blocks, &largest);
      expect_same(r, whole);
      EXPECT_EQ(blocks, (whole.size() + block - 1) / block);
      EXPECT_LE(largest, block);
    }
  }
}

class TempFile {
 public:
  explicit TempFile(const std::string& name)
      : path_(fs::temp_directory_path() / ("hilstand-stream-test-" + std::to_string(::getpid()) + "-" + name)) {}
  ~TempFile() {
    std::error_code ec;
    fs::remove(path_, ec);
  }
  std::string write(const std::string& text) const {
    std::ofstream(path_, std::ios::binary) << text;
    return path_.string();
  }

 private:
  fs::path path_;
};

// Rows that straddle the 1 MiB blocks, a preamble, CRLF, and one line (a
// comment) of 3 MiB: every row as parsed from the whole text.
TEST(Stream, RowsAcrossBlockBoundariesAndALineLongerThanABlock) {
  std::string text = "\xEF\xBB\xBFsome preamble\r\nTest_Time(s),Current(A),Voltage(V),Comment\r\n";
  for (int k = 0; k < 60000; ++k) {
    text += std::to_string(0.1 * k) + "," + std::to_string(3 + 0.001 * (k % 17)) + "," +
            std::to_string(4.2 - 1e-5 * k) + ",row " + std::to_string(k) + "\r\n";
    if (k == 30000) text += "# " + std::string(3u << 20, 'x') + "\r\n";
  }
  ASSERT_GT(text.size(), 4u << 20);
  TempFile f("long-line.csv");
  const std::string path = f.write(text);
  const Recording whole = parse_recording(text, path);
  ASSERT_EQ(whole.size(), 60000u);
  expect_same(read_recording(path), whole);
  expect_same(streamed(path, 4096), whole);
}

// A bad row: the good rows are handed on, then the error names the bad line.
TEST(Stream, ABadRowThrowsAfterTheGoodRowsWereHandedOn) {
  TempFile f("bad.csv");
  const std::string path = f.write("time_s,current_a,voltage_v\n0,1,4\n0.1,1,4\n0.2,x,4\n0.3,1,4\n");
  std::size_t rows = 0;
  try {
    stream_recording(path, {}, 1, [&](const Recording& b) { rows += b.size(); });
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr(path + ":4: column 'current_a': 'x' is not a finite number"));
  }
  EXPECT_EQ(rows, 3u);
}

TEST(Stream, AFileThatIsNotThereIsNamed) {
  try {
    stream_recording("/nonexistent/run.csv", {}, 10, [](const Recording&) {});
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("/nonexistent/run.csv"));
    EXPECT_THAT(e.what(), HasSubstr("cannot open"));
  }
}

}  // namespace
}  // namespace hilstand::data
