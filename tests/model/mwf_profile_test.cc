// A Maccor waveform as a profile (model/mwf_profile.h): current rows replayed
// as they are, power rows (and binding limits) converted to current along the
// modelled string exactly as the string would sink them, the rows kept for a
// waveform replay, and a refused file named by line and field.

#include "model/mwf_profile.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>

#include "common/input_file.h"
#include "support/input_error.h"
#include "model/battery_file.h"
#include "model/battery_string.h"

namespace hilstand {
namespace {

using ::testing::HasSubstr;

BatteryParams cell() { return load_battery_file(std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/nasa-18650-cell.toml").params; }

TEST(WaveformProfile, CurrentRowsAreTheirValuesAndPowerRowsAreConvertedAlongTheModelledString) {
  const std::string text =
      "D\tI\t1.5\t_\t_\t0.3\tV\t<=\t3\tT\t1\tA\r\n"
      "D\tP\t6\t_\t_\t0.2\tV\t<=\t3\tT\t1\tA\r\n"
      "R\tI\t0\t_\t_\t0.1\t_\t_\t_\tT\t1\tA\r\n";
  const WaveformProfile w = load_waveform_profile("drive.mwf", text, {cell()}, 1.0);
  const LoadProfile& p = w.profile;
  ASSERT_EQ(p.time_s.size(), 7u);  // 0.6 s at 0.1 s, and the end
  EXPECT_EQ(p.kind, LoadProfile::Kind::kCurrent);
  EXPECT_EQ(p.waveform.size(), 3u);
  // The same string stepped along the same currents gives each power tick's voltage.
  BatteryString string({cell()}, 1.0);
  for (std::size_t k = 0; k + 1 < p.time_s.size(); ++k) {
    EXPECT_NEAR(p.time_s[k], 0.1 * static_cast<double>(k), 1e-12);
    const double expected = k < 3 ? 1.5 : k < 5 ? 6.0 / string.voltage_v() : 0.0;
    EXPECT_DOUBLE_EQ(p.value[k], expected) << "tick " << k;
    string.step(p.value[k], BatteryString::kOpen, 0.1);
  }
  EXPECT_EQ(w.converted_ticks, 2u);
  EXPECT_EQ(w.summary.power_rows, 1u);
  EXPECT_THAT(w.conversion, HasSubstr("1 power row and 0 rows with a current, power or resistance limit are converted "
                                      "to current along the modelled string (1 pack from SOC 1"));
  EXPECT_THAT(p.waveform_conversion, HasSubstr("2 of 7 ticks"));
}

TEST(WaveformProfile, ARefusedFileNamesItsLineAndField) {
  const std::string message = testing::input_error_of([] {
    load_waveform_profile("drive.mwf", "D\tI\t1\t_\t_\t1\tV\t<=\t3\tT\t1\tA\r\nD\tV\t4\t_\t_\t1\tV\t<=\t3\tT\t1\tA\r\n",
                          {cell()}, 1.0);
  });
  EXPECT_THAT(message, HasSubstr("drive.mwf: line 2, field 2 (control mode)"));
}

// The public US06 waveform on one 18650 cell: its 3 W discharge limit binds
// at the 1 A peaks (a cell near 4 V), and nowhere else.
TEST(WaveformProfile, TheUs06WaveformOnACellHoldsItsPeaksToThreeWatts) {
  const std::string path =
      std::string(HILSTAND_SOURCE_DIR) + "/../shared/data/real/waveforms/beep-US06_reference_custom_settings.mwf";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "the public data is not here: " << path;
  const WaveformProfile w = load_waveform_profile(path, read_file_bytes(path), {cell()}, 1.0);
  EXPECT_EQ(w.profile.time_s.size(), 6001u);
  EXPECT_EQ(w.summary.limited_rows, 560u);
  EXPECT_GT(w.converted_ticks, 0u);
  EXPECT_LT(w.max_current_a, 1.0);
  EXPECT_GT(w.max_current_a, 0.7);
  EXPECT_NEAR(w.min_current_a, -0.65307, 1e-12);  // the largest charge row: its 2 ohm limit does not bind
}

}  // namespace
}  // namespace hilstand
