// libFuzzer target for the Maccor procedure reader (maccor/procedure_file.h),
// what `hilstand validate PROC.000` reads: any bytes either read completely
// or are refused with problems naming the file; a procedure that reads has
// its steps numbered from 1, every number in it finite and every goto a step
// number; its check and its table never fail on it.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "fuzz_support.h"
#include "maccor/procedure_check.h"
#include "maccor/procedure_file.h"

using namespace hilstand;
using namespace hilstand::maccor;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* bytes, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(bytes), size);
  const ReadProcedure r = parse_procedure("fuzz.000", text);
  fuzz::check(r.ok() == r.procedure.has_value());
  for (const auto& d : r.problems) fuzz::check(d.file == "fuzz.000" && !d.message.empty());
  if (!r.ok()) return 0;
  const ProcedureFile& p = *r.procedure;
  fuzz::check(!p.steps.empty());
  for (std::size_t i = 0; i < p.steps.size(); ++i) {
    const Step& s = p.steps[i];
    fuzz::check(s.number == static_cast<int>(i) + 1);
    fuzz::check((s.type == StepType::kDo || s.type == StepType::kLoop) == (s.level >= 1 && s.level <= 3));
    if (s.value) fuzz::check(std::isfinite(s.value->value));
    for (const EndEntry& e : s.ends) {
      fuzz::check(std::isfinite(e.value.value) && e.goto_step >= 1);
      if (e.type == EndType::kLoopCount) fuzz::check(e.value.value >= 1);
    }
    for (const ReportEntry& e : s.reports) fuzz::check(std::isfinite(e.value.value));
  }
  ChannelLimits limits;
  limits.max_current_a = 10;
  limits.capacity_ah = 2;
  const auto problems = check_procedure(p, limits);
  for (const auto& pr : problems) fuzz::check(!pr.message.empty() && pr.step >= 0);
  fuzz::check(!steps_table(p, problems).empty());
  return 0;
}
