#include "campaign/unsafe_markers.h"

#include <fmt/format.h>

#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace hilstand {

std::filesystem::path state_dir() {
  if (const char* d = std::getenv("HILSTAND_STATE_DIR"); d && *d) return d;
  if (const char* d = std::getenv("XDG_STATE_HOME"); d && *d) return std::filesystem::path(d) / "hilstand";
  if (const char* d = std::getenv("HOME"); d && *d) return std::filesystem::path(d) / ".local/state/hilstand";
  return std::filesystem::current_path() / ".hilstand-state";
}

std::string UnsafeMarkers::stand_key(const experiments::Experiment& e) {
  if (e.stand.kind == experiments::StandSpec::Kind::kSimulatedRig) {
    std::error_code ec;
    const auto rig = std::filesystem::weakly_canonical(e.stand.rig_path, ec);
    return fmt::format("rig {} channel {}", ec ? e.stand.rig_path : rig.string(), e.stand.channel);
  }
  return fmt::format("cycler {} channel {}", e.stand.cycler_uri, e.stand.channel);
}

std::optional<std::string> UnsafeMarkers::find(const std::string& key) const {
  std::ifstream in(path(key));
  if (!in) return std::nullopt;
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

bool UnsafeMarkers::write(const std::string& key, const std::string& what) const {
  std::error_code ec;
  std::filesystem::create_directories(dir_, ec);
  std::ofstream out(path(key));
  out << "stand: " << key << "\n" << what << "\n";
  out.close();
  return static_cast<bool>(out);
}

void UnsafeMarkers::remove(const std::string& key) const {
  std::error_code ec;
  std::filesystem::remove(path(key), ec);
}

std::filesystem::path UnsafeMarkers::path(const std::string& key) const {
  // FNV-1a: a stable name for any key (a std::hash may differ between builds).
  std::uint64_t h = 14695981039346656037ULL;
  for (unsigned char c : key) h = (h ^ c) * 1099511628211ULL;
  return dir_ / fmt::format("unsafe-stand-{:016x}.txt", h);
}

UnsafeStands check_unsafe_stands(const UnsafeMarkers& markers, const std::vector<experiments::Experiment>& experiments,
                                 bool acknowledge) {
  UnsafeStands out;
  for (const auto& e : experiments) {
    const std::string key = UnsafeMarkers::stand_key(e);
    const auto marker = markers.find(key);
    if (!marker) continue;
    if (acknowledge) {
      markers.remove(key);
      out.acknowledged.push_back(key);
    } else {
      out.refused.push_back({key, *marker, markers.path(key)});
    }
  }
  return out;
}

std::optional<MarkedStand> mark_if_unsafe(const UnsafeMarkers& markers, const experiments::Campaign& campaign,
                                          const CampaignRun& run, const std::string& db) {
  if (run.result.outcome != RunOutcome::kUnsafeStop) return std::nullopt;
  for (const auto& e : campaign.experiments) {
    if (e.name != run.name || (run.channel != 0 && e.stand.channel != run.channel && campaign.channels.empty())) {
      continue;
    }
    experiments::Experiment on = e;
    if (run.channel != 0) on.stand.channel = run.channel;  // where it ran
    MarkedStand marked{UnsafeMarkers::stand_key(on), false};
    marked.written = markers.write(marked.key, fmt::format("run {} ({}) in {}: {}", run.run_id, run.name,
                                                           std::filesystem::absolute(db).string(), run.result.reason));
    return marked;
  }
  return std::nullopt;
}

}  // namespace hilstand
