#include "store/row_fields.h"

#include <fmt/format.h>

#include <cmath>
#include <stdexcept>
#include <type_traits>

#include "store/tables.h"

namespace hilstand::store {
namespace {

template <typename T>
struct ClassOf;
template <typename C, typename V>
struct ClassOf<V C::*> {
  using type = C;
};

// A field bound as it is. A double that is NaN (kNoValue) is left unbound:
// the statement clears its bindings after every row, so it is NULL without a
// call (most of a sample's eight pack columns are).
template <auto M>
void member(Statement& s, int i, const RowKeys&, const typename ClassOf<decltype(M)>::type& r) {
  if constexpr (std::is_same_v<std::remove_cvref_t<decltype(r.*M)>, double>) {
    if (std::isnan(r.*M)) return;
  }
  s.bind(i, r.*M);
}
template <typename Row>
void run_id(Statement& s, int i, const RowKeys& k, const Row&) {
  s.bind(i, k.run);
}
template <typename Row>
void analysis_id(Statement& s, int i, const RowKeys& k, const Row&) {
  s.bind(i, k.analysis);
}

template <std::size_t K>
void pack_voltage(Statement& s, int i, const RowKeys&, const SampleRow& r) {
  if (!std::isnan(r.pack_voltage_v[K])) s.bind(i, r.pack_voltage_v[K]);  // NULL unbound, as member's
}

constexpr Field<SampleRow> kSampleFields[] = {
    {"run_id", &run_id<SampleRow>},
    {"time_s", &member<&SampleRow::time_s>},
    {"set_current_a", &member<&SampleRow::set_current_a>},
    {"cycler_current_a", &member<&SampleRow::cycler_current_a>},
    {"battery_current_a", &member<&SampleRow::battery_current_a>},
    {"string_voltage_v", &member<&SampleRow::string_voltage_v>},
    {"relay_closed",
     [](Statement& s, int i, const RowKeys&, const SampleRow& r) { s.bind(i, std::int64_t{r.relay_closed ? 1 : 0}); }},
    {"parasitic_resistance_ohm", &member<&SampleRow::parasitic_resistance_ohm>},
    {"pack1_voltage_v", &pack_voltage<0>},
    {"pack2_voltage_v", &pack_voltage<1>},
    {"pack3_voltage_v", &pack_voltage<2>},
    {"pack4_voltage_v", &pack_voltage<3>},
    {"pack5_voltage_v", &pack_voltage<4>},
    {"pack6_voltage_v", &pack_voltage<5>},
    {"pack7_voltage_v", &pack_voltage<6>},
    {"pack8_voltage_v", &pack_voltage<7>},
};
static_assert(kMaxPacksPerString == 8, "one pack<N>_voltage_v field per pack of a string");

constexpr Field<EstimateRow> kEstimateFields[] = {
    {"run_id", &run_id<EstimateRow>},
    {"time_s", &member<&EstimateRow::time_s>},
    {"pack", [](Statement& s, int i, const RowKeys&, const EstimateRow& r) { s.bind(i, std::int64_t{r.pack}); }},
    {"soc", &member<&EstimateRow::soc>},
    {"soc_std", &member<&EstimateRow::soc_std>},
    {"voltage_est_v", &member<&EstimateRow::voltage_est_v>},
    {"innovation_v", &member<&EstimateRow::innovation_v>},
    {"nis", &member<&EstimateRow::nis>},
    {"analysis_id", &analysis_id<EstimateRow>},
};

constexpr Field<PredictionRow> kPredictionFields[] = {
    {"run_id", &run_id<PredictionRow>},
    {"time_s", &member<&PredictionRow::time_s>},
    {"pack",  // none: the string's prediction
     [](Statement& s, int i, const RowKeys&, const PredictionRow& r) {
       s.bind(i, r.pack ? std::optional<std::int64_t>(*r.pack) : std::nullopt);
     }},
    {"soc_eom_min", &member<&PredictionRow::soc_eom_min>},
    {"soc_eom_median", &member<&PredictionRow::soc_eom_median>},
    {"soc_eom_max", &member<&PredictionRow::soc_eom_max>},
    {"eod_time_min_s", &member<&PredictionRow::eod_time_min_s>},
    {"eod_time_median_s", &member<&PredictionRow::eod_time_median_s>},
    {"eod_time_max_s", &member<&PredictionRow::eod_time_max_s>},
    {"verdict", [](Statement& s, int i, const RowKeys&, const PredictionRow& r) { s.bind(i, to_string(r.verdict)); }},
    {"probability_complete", &member<&PredictionRow::probability_complete>},
    {"analysis_id", &analysis_id<PredictionRow>},
};

constexpr Field<ParasiticRow> kParasiticFields[] = {
    {"run_id", &run_id<ParasiticRow>},
    {"time_s", &member<&ParasiticRow::time_s>},
    {"i_p_a", &member<&ParasiticRow::i_p_a>},
    {"R_p_ohm", &member<&ParasiticRow::R_p_ohm>},
    {"R_p_median_ohm", &member<&ParasiticRow::R_p_median_ohm>},
    {"analysis_id", &analysis_id<ParasiticRow>},
    {"episode",  // 0: not known (NULL)
     [](Statement& s, int i, const RowKeys&, const ParasiticRow& r) {
       s.bind(i, r.episode > 0 ? std::optional<std::int64_t>(r.episode) : std::nullopt);
     }},
};

constexpr Field<EventRow> kEventFields[] = {
    {"run_id", &run_id<EventRow>},
    {"time_s", &member<&EventRow::time_s>},
    {"kind", [](Statement& s, int i, const RowKeys&, const EventRow& e) { s.bind(i, to_string(e.kind)); }},
    {"detail", &member<&EventRow::detail>},
    {"analysis_id", &analysis_id<EventRow>},
};

constexpr Field<StepRow> kStepFields[] = {
    {"run_id", &run_id<StepRow>},
    {"step_index", [](Statement& s, int i, const RowKeys&, const StepRow& r) { s.bind(i, std::int64_t{r.index}); }},
    {"name", &member<&StepRow::name>},
    {"kind", [](Statement& s, int i, const RowKeys&, const StepRow& r) { s.bind(i, to_string(r.kind)); }},
    {"started_s", &member<&StepRow::started_s>},
    {"ended_s", &member<&StepRow::ended_s>},
    {"end_reason", &member<&StepRow::end_reason>},
    {"charge_c", &member<&StepRow::charge_c>},
};

}  // namespace

std::span<const Field<SampleRow>> sample_fields() { return kSampleFields; }
std::span<const Field<EstimateRow>> estimate_fields() { return kEstimateFields; }
std::span<const Field<PredictionRow>> prediction_fields() { return kPredictionFields; }
std::span<const Field<ParasiticRow>> parasitic_fields() { return kParasiticFields; }
std::span<const Field<EventRow>> event_fields() { return kEventFields; }
std::span<const Field<StepRow>> step_fields() { return kStepFields; }

template <typename Row>
std::vector<const Field<Row>*> in_table_order(std::string_view table_name, std::span<const Field<Row>> fields) {
  const Table& t = table(table_name);
  std::vector<const Field<Row>*> out;
  for (const Column& c : t.columns) {
    const Field<Row>* found = nullptr;
    for (const Field<Row>& f : fields) {
      if (f.column == c.name) found = &f;
    }
    if (found == nullptr) {
      throw std::logic_error(fmt::format("{}.{} is described (store/tables.cc) but its row gives no value for it "
                                         "(store/row_fields.cc)",
                                         table_name, c.name));
    }
    out.push_back(found);
  }
  for (const Field<Row>& f : fields) {
    if (t.index_of(f.column) < 0) {
      throw std::logic_error(fmt::format("store/row_fields.cc gives {}.{}, which the table's description "
                                         "(store/tables.cc) does not have",
                                         table_name, f.column));
    }
  }
  return out;
}

template std::vector<const Field<SampleRow>*> in_table_order(std::string_view, std::span<const Field<SampleRow>>);
template std::vector<const Field<EstimateRow>*> in_table_order(std::string_view, std::span<const Field<EstimateRow>>);
template std::vector<const Field<PredictionRow>*> in_table_order(std::string_view,
                                                                 std::span<const Field<PredictionRow>>);
template std::vector<const Field<ParasiticRow>*> in_table_order(std::string_view,
                                                                std::span<const Field<ParasiticRow>>);
template std::vector<const Field<EventRow>*> in_table_order(std::string_view, std::span<const Field<EventRow>>);
template std::vector<const Field<StepRow>*> in_table_order(std::string_view, std::span<const Field<StepRow>>);

}  // namespace hilstand::store
