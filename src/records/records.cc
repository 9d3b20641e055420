#include "records/records.h"

#include <array>

#include "common/enum_text.h"

namespace hilstand {
namespace {

// Each enum's values with the text the store writes, once: to_string, the
// parsers and the lists of all values read these tables.
constexpr EnumText<EventKind> kEventKinds[] = {
    {EventKind::kStateChange, "state_change"},
    {EventKind::kRelaySwitch, "relay_switch"},
    {EventKind::kDetection, "detection"},
    {EventKind::kCutoff, "cutoff"},
    {EventKind::kThrottleRejection, "throttle_rejection"},
    {EventKind::kReconnect, "reconnect"},
    {EventKind::kError, "error"},
    {EventKind::kInfo, "info"},
    {EventKind::kStep, "step"},
    {EventKind::kDisagreement, "disagreement"},
};

constexpr EnumText<RunOutcome> kOutcomes[] = {
    {RunOutcome::kRunning, "running"},         {RunOutcome::kCompleted, "completed"},
    {RunOutcome::kAborted, "aborted"},         {RunOutcome::kFailed, "failed"},
    {RunOutcome::kInterrupted, "interrupted"}, {RunOutcome::kUnsafeStop, "unsafe_stop"},
};

constexpr EnumText<EndKind> kEndKinds[] = {
    {EndKind::kNone, ""},
    {EndKind::kPlannedEnd, "planned_end"},
    {EndKind::kCutoff, "cutoff"},
    {EndKind::kOperatorStop, "operator_stop"},
    {EndKind::kImplausibleReading, "implausible_reading"},
    {EndKind::kCrossCheck, "cross_check"},
    {EndKind::kCyclerEnded, "cycler_ended"},
    {EndKind::kCyclerRefused, "cycler_refused"},
    {EndKind::kLateTick, "late_tick"},
    {EndKind::kClockFault, "clock_fault"},
    {EndKind::kDeviceError, "device_error"},
    {EndKind::kStoreError, "store_error"},
    {EndKind::kStandUnavailable, "stand_unavailable"},
    {EndKind::kInterrupted, "interrupted"},
    {EndKind::kError, "error"},
};

constexpr EnumText<AnalysisKind> kAnalysisKinds[] = {{AnalysisKind::kLive, "live"},
                                                     {AnalysisKind::kReprocess, "reprocess"}};

constexpr auto kAllEventKinds = values_of(kEventKinds);
constexpr auto kAllOutcomes = values_of(kOutcomes);
constexpr auto kAllAnalysisKinds = values_of(kAnalysisKinds);
constexpr auto kAllEndKinds = values_of(kEndKinds);

}  // namespace

std::string_view to_string(EventKind k) { return text_of(kEventKinds, k); }
std::optional<EventKind> parse_event_kind(std::string_view s) { return value_of(kEventKinds, s); }
std::span<const EventKind> all_event_kinds() { return kAllEventKinds; }

std::string_view to_string(RunOutcome o) { return text_of(kOutcomes, o); }
std::optional<RunOutcome> parse_outcome(std::string_view s) { return value_of(kOutcomes, s); }
std::span<const RunOutcome> all_outcomes() { return kAllOutcomes; }

std::string_view to_string(EndKind k) { return text_of(kEndKinds, k); }
std::optional<EndKind> parse_end_kind(std::string_view s) { return value_of(kEndKinds, s); }
std::span<const EndKind> all_end_kinds() { return kAllEndKinds; }

std::string_view to_string(AnalysisKind k) { return text_of(kAnalysisKinds, k); }
std::optional<AnalysisKind> parse_analysis_kind(std::string_view s) { return value_of(kAnalysisKinds, s); }
std::span<const AnalysisKind> all_analysis_kinds() { return kAllAnalysisKinds; }

}  // namespace hilstand
