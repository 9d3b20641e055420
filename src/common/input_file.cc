#include "common/input_file.h"

#include <fmt/format.h>

#include <array>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>
#include <utility>

#include "common/enum_text.h"
#include "common/error.h"

namespace hilstand {
namespace {

constexpr EnumText<InputRole> kRoles[] = {
    {InputRole::kExperiment, "experiment"},
    {InputRole::kProfile, "profile"},
    {InputRole::kFlightPlan, "flight_plan"},
    {InputRole::kAircraft, "aircraft"},
    {InputRole::kRecordedDemand, "recorded_demand"},
    {InputRole::kBattery, "battery"},
    {InputRole::kRig, "rig"},
    {InputRole::kCampaign, "campaign"},
    {InputRole::kResistanceProfile, "resistance_profile"},
};
constexpr auto kAllRoles = values_of(kRoles);

}  // namespace

std::string_view to_string(InputRole r) {
  const std::string_view text = text_of(kRoles, r);
  return text.empty() ? "unknown" : text;
}

std::optional<InputRole> parse_input_role(std::string_view s) { return value_of(kRoles, s); }
std::span<const InputRole> all_input_roles() { return kAllRoles; }

std::string read_file_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, 0, fmt::format("cannot open the file: {}", std::strerror(errno)));
  std::ostringstream out;
  out << in.rdbuf();
  if (in.bad()) throw InputError(path, 0, "cannot read the file");
  return std::move(out).str();
}

void add_input(std::vector<InputFile>& inputs, InputFile f) {
  if (find_input(inputs, f.role, f.path) != nullptr) return;
  inputs.push_back(std::move(f));
}

const InputFile* find_input(const std::vector<InputFile>& inputs, InputRole role, std::string_view path) {
  for (const InputFile& f : inputs) {
    if (f.role == role && f.path == path) return &f;
  }
  return nullptr;
}

}  // namespace hilstand
