#include "macnet/waveform.h"

#include <fmt/format.h>

namespace hilstand::macnet {

std::string format_procedure(std::string_view waveform_name) {
  // The layout of a Maccor procedure file: one TestStep per step, a FastWave
  // step naming its waveform in StepValue, then End. Open it in the tester's
  // procedure editor once and save it there before relying on it
  // (docs/hardware.md).
  auto step = [](std::string_view type, std::string_view mode, std::string_view value) {
    return fmt::format(
        "    <TestStep>\r\n"
        "      <StepType>{}</StepType>\r\n"
        "      <StepMode>{}</StepMode>\r\n"
        "      <StepValue>{}</StepValue>\r\n"
        "      <Limits/>\r\n      <Ends/>\r\n      <Reports/>\r\n"
        "      <Range></Range>\r\n      <Option1></Option1>\r\n      <Option2></Option2>\r\n"
        "      <Option3></Option3>\r\n"
        "    </TestStep>\r\n",
        type, mode, value);
  };
  return fmt::format(
      "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\r\n"
      "<?maccor-application progid=\"Maccor Procedure File\"?>\r\n"
      "<MaccorTestProcedure>\r\n"
      "  <header>\r\n"
      "    <BuildTestVersion><major>1</major><minor>0</minor></BuildTestVersion>\r\n"
      "    <ProcDesc><Desc>hilstand: plays waveform {} (FastWave), then ends</Desc></ProcDesc>\r\n"
      "  </header>\r\n"
      "  <ProcSteps>\r\n{}{}  </ProcSteps>\r\n"
      "</MaccorTestProcedure>\r\n",
      waveform_name, step("FastWave", "", waveform_name), step("  End   ", "        ", ""));
}

std::string procedure_waveform(std::string_view text) {
  const std::string_view step = "<StepType>FastWave</StepType>";
  const std::size_t at = text.find(step);
  if (at == std::string_view::npos) return {};
  const std::string_view open = "<StepValue>", close = "</StepValue>";
  const std::size_t v = text.find(open, at);
  if (v == std::string_view::npos) return {};
  const std::size_t e = text.find(close, v);
  if (e == std::string_view::npos) return {};
  return std::string(text.substr(v + open.size(), e - v - open.size()));
}

}  // namespace hilstand::macnet
