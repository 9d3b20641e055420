// The recorded-data reader on real files from public battery-data
// repositories (../shared/data/real/exports, sources and licences in its
// SOURCES.md; never copied into the repository). Each test skips, saying so,
// when the directory is absent. The expected values were read by hand from
// each file: its rows, first and last time, a current and a voltage at a
// known row, each in hilstand's convention (discharge positive).

#include <gtest/gtest.h>

#include <sys/stat.h>

#include <cctype>
#include <string>
#include <vector>

#include "data/recording.h"

namespace hilstand::data {
namespace {

std::string real_export(const std::string& name) {
  return std::string(HILSTAND_SHARED_DATA_DIR) + "/real/exports/" + name;
}

bool exists(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0;
}

struct Row {
  std::size_t index;   // 0-based data row
  std::int64_t line;   // its line in the file
  double current_a;    // hilstand's sign: discharge positive
  double voltage_v;
};

struct RealCase {
  std::string file;
  std::string format;
  std::size_t rows;
  std::size_t repeated;
  double first_s, last_s;
  std::vector<Row> rows_checked;
};

class RealExport : public ::testing::TestWithParam<RealCase> {};

TEST_P(RealExport, ReadsEveryRowWithTheValuesInTheFile) {
  const RealCase& c = GetParam();
  const std::string path = real_export(c.file);
  if (!exists(path)) GTEST_SKIP() << path << " absent (the public data in ../shared/data/real is not here)";
  const Recording r = read_recording(path);
  EXPECT_EQ(r.format, c.format);
  ASSERT_EQ(r.size(), c.rows);
  EXPECT_EQ(r.repeated_times, c.repeated);
  EXPECT_NEAR(r.time_s.front(), c.first_s, 1e-6);
  EXPECT_NEAR(r.time_s.back(), c.last_s, 1e-6);
  for (std::size_t k = 1; k < r.size(); ++k) ASSERT_GE(r.time_s[k], r.time_s[k - 1]) << "row " << k;
  for (const Row& row : c.rows_checked) {
    ASSERT_LT(row.index, r.size());
    EXPECT_EQ(r.lines[row.index], row.line) << c.file;
    EXPECT_NEAR(r.current_a[row.index], row.current_a, 1e-9) << c.file << " line " << row.line;
    EXPECT_NEAR(r.voltage_v[row.index], row.voltage_v, 1e-9) << c.file << " line " << row.line;
  }
}

INSTANTIATE_TEST_SUITE_P(
    Real, RealExport,
    ::testing::Values(
        // Maccor text export, newer generation: one preamble line, `Test (Sec)`, signed `Amps` with State C/D/R,
        // CRLF lines; line 614 repeats line 613's time at a step change.
        RealCase{"beep-PredictionDiagnostics_000109_tztest-head.010", "Maccor text export", 698, 1, 1804441.3,
                 1817294.88, {{0, 3, -6.9578850996, 4.10009918}, {611, 614, -2.4200045777, 4.14801251},
                              {697, 700, 0.9679560540, 3.92706188}}},
        // Arbin CSV without units (Test_Time, Current, Voltage): charge positive in the file.
        RealCase{"beep-arbin-2017-05-09_test-TC-contact_CH33.csv", "Arbin export", 287, 0, 0.0, 1022.8913,
                 {{0, 2, -6.600444793701172, 3.298668384552002}, {286, 288, -1.1000289916992188, 3.4119858741760254}}},
        // Battery Data Format labels, time in hours; the Step Type column gives the sign.
        RealCase{"cellpy-batmo_bdf-head.csv", "Battery Data Format", 1633, 0, 0.138888888888889 * 3600,
                 90.7944444444445 * 3600, {{0, 2, 0.00605515800906498, 3.31121478737747},
                                           {1632, 1634, -0.0605515800906498, 3.32053678426018}}},
        // Maccor text export, older generation: `TestTime` as "2d 01:59:21.58", aux columns each with a unit
        // column, three preamble lines; the last two rows share a time.
        RealCase{"cellpy-maccor_001-excerpt.txt", "Maccor text export", 109, 1, 2 * 86400 + 7161.5799999237061,
                 2 * 86400 + 10371.5699996948242, {{0, 5, 0.0, 3.54910}, {108, 113, 0.0, 3.55131}}},
        // Neware BTS export: `Cumulative Time` as a clock (its `Time` is the step's), whole seconds while rows
        // come faster, so 68 rows repeat a time; discharge negative in the file, CC DChg in Step Type.
        RealCase{"cellpy-neware_uio-head.csv", "Neware BTS export", 835, 68, 0.0, 12 * 3600 + 49,
                 {{0, 2, 0.0, 2.9170}, {721, 723, 0.00024859, 2.8804}, {834, 836, 0.00024871, 1.4725}}},
        // PEC export: 45 lines of metadata, `Total Time (Hours in hh:mm:ss.xxx)`; open circuit throughout,
        // -1E-06 A (charge positive in PEC's convention) at line 141.
        RealCase{"cellpy-pec-Test25205.csv", "PEC export", 489, 0, 0.002, 19 * 3600 + 41 * 60 + 58.98,
                 {{0, 47, 0.0, 3.6824952}, {94, 141, 1e-6, 3.682542}}}),
    [](const auto& info) {
      std::string n = info.param.file.substr(0, info.param.file.find('-', 5));
      for (char& ch : n) {
        if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
      }
      return n + "_" + std::to_string(info.index);
    });

}  // namespace
}  // namespace hilstand::data
