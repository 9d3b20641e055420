#pragma once
// Where each row type's fields meet the columns of its table, as the table is
// described (store/tables.h): one entry per field, by column name, binding the
// field to a parameter of an INSERT. A writer looks the entries up in its
// table's column order when it is made, so its INSERT follows the
// description, and a column the description has but no entry gives (or an
// entry for a column it lacks) stops the writer at once with a message naming
// both. The entries are templates on the sink they bind into: an SQLite
// Statement (store/row_writer.h) or the PostgreSQL engine's parameter row
// (drivers/pg/pg_analysis_writer.cc). Internal to the store and that engine.
//
// A sink has bind(int index, T) for double, std::int64_t, std::string_view,
// std::string and std::optional<std::int64_t>; a parameter it is not given is
// NULL.

#include <fmt/format.h>

#include <cmath>
#include <cstdint>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "records/records.h"
#include "store/tables.h"

namespace hilstand::store {

// What a row does not hold itself: the run it belongs to, and the analysis.
struct RowKeys {
  std::int64_t run = 0;
  std::optional<std::int64_t> analysis;
};

// Binds the field to parameter `index` (1-based) of an INSERT of its table.
template <typename Sink, typename Row>
struct Field {
  std::string_view column;
  void (*bind)(Sink&, int index, const RowKeys&, const Row&);
};

namespace row_fields {

template <typename T>
struct ClassOf;
template <typename C, typename V>
struct ClassOf<V C::*> {
  using type = C;
};

// A field bound as it is. A double that is NaN (kNoValue) is left unbound:
// the statement clears its bindings after every row, so it is NULL without a
// call (most of a sample's eight pack columns are).
template <typename Sink, auto M>
void member(Sink& s, int i, const RowKeys&, const typename ClassOf<decltype(M)>::type& r) {
  if constexpr (std::is_same_v<std::remove_cvref_t<decltype(r.*M)>, double>) {
    if (std::isnan(r.*M)) return;
  }
  s.bind(i, r.*M);
}
template <typename Sink, typename Row>
void run_id(Sink& s, int i, const RowKeys& k, const Row&) {
  s.bind(i, k.run);
}
template <typename Sink, typename Row>
void analysis_id(Sink& s, int i, const RowKeys& k, const Row&) {
  s.bind(i, k.analysis);
}

template <typename Sink, std::size_t K>
void pack_voltage(Sink& s, int i, const RowKeys&, const SampleRow& r) {
  if (!std::isnan(r.pack_voltage_v[K])) s.bind(i, r.pack_voltage_v[K]);  // NULL unbound, as member's
}

template <typename Sink>
inline constexpr Field<Sink, SampleRow> kSampleFields[] = {
    {"run_id", &run_id<Sink, SampleRow>},
    {"time_s", &member<Sink, &SampleRow::time_s>},
    {"set_current_a", &member<Sink, &SampleRow::set_current_a>},
    {"cycler_current_a", &member<Sink, &SampleRow::cycler_current_a>},
    {"battery_current_a", &member<Sink, &SampleRow::battery_current_a>},
    {"string_voltage_v", &member<Sink, &SampleRow::string_voltage_v>},
    {"relay_closed",
     [](Sink& s, int i, const RowKeys&, const SampleRow& r) { s.bind(i, std::int64_t{r.relay_closed ? 1 : 0}); }},
    {"parasitic_resistance_ohm", &member<Sink, &SampleRow::parasitic_resistance_ohm>},
    {"pack1_voltage_v", &pack_voltage<Sink, 0>},
    {"pack2_voltage_v", &pack_voltage<Sink, 1>},
    {"pack3_voltage_v", &pack_voltage<Sink, 2>},
    {"pack4_voltage_v", &pack_voltage<Sink, 3>},
    {"pack5_voltage_v", &pack_voltage<Sink, 4>},
    {"pack6_voltage_v", &pack_voltage<Sink, 5>},
    {"pack7_voltage_v", &pack_voltage<Sink, 6>},
    {"pack8_voltage_v", &pack_voltage<Sink, 7>},
};

template <typename Sink>
inline constexpr Field<Sink, EstimateRow> kEstimateFields[] = {
    {"run_id", &run_id<Sink, EstimateRow>},
    {"time_s", &member<Sink, &EstimateRow::time_s>},
    {"pack", [](Sink& s, int i, const RowKeys&, const EstimateRow& r) { s.bind(i, std::int64_t{r.pack}); }},
    {"soc", &member<Sink, &EstimateRow::soc>},
    {"soc_std", &member<Sink, &EstimateRow::soc_std>},
    {"voltage_est_v", &member<Sink, &EstimateRow::voltage_est_v>},
    {"innovation_v", &member<Sink, &EstimateRow::innovation_v>},
    {"nis", &member<Sink, &EstimateRow::nis>},
    {"analysis_id", &analysis_id<Sink, EstimateRow>},
};

template <typename Sink>
inline constexpr Field<Sink, PredictionRow> kPredictionFields[] = {
    {"run_id", &run_id<Sink, PredictionRow>},
    {"time_s", &member<Sink, &PredictionRow::time_s>},
    {"pack",  // none: the string's prediction
     [](Sink& s, int i, const RowKeys&, const PredictionRow& r) {
       s.bind(i, r.pack ? std::optional<std::int64_t>(*r.pack) : std::nullopt);
     }},
    {"soc_eom_min", &member<Sink, &PredictionRow::soc_eom_min>},
    {"soc_eom_median", &member<Sink, &PredictionRow::soc_eom_median>},
    {"soc_eom_max", &member<Sink, &PredictionRow::soc_eom_max>},
    {"eod_time_min_s", &member<Sink, &PredictionRow::eod_time_min_s>},
    {"eod_time_median_s", &member<Sink, &PredictionRow::eod_time_median_s>},
    {"eod_time_max_s", &member<Sink, &PredictionRow::eod_time_max_s>},
    {"verdict", [](Sink& s, int i, const RowKeys&, const PredictionRow& r) { s.bind(i, to_string(r.verdict)); }},
    {"probability_complete", &member<Sink, &PredictionRow::probability_complete>},
    {"analysis_id", &analysis_id<Sink, PredictionRow>},
};

template <typename Sink>
inline constexpr Field<Sink, ParasiticRow> kParasiticFields[] = {
    {"run_id", &run_id<Sink, ParasiticRow>},
    {"time_s", &member<Sink, &ParasiticRow::time_s>},
    {"i_p_a", &member<Sink, &ParasiticRow::i_p_a>},
    {"R_p_ohm", &member<Sink, &ParasiticRow::R_p_ohm>},
    {"R_p_median_ohm", &member<Sink, &ParasiticRow::R_p_median_ohm>},
    {"analysis_id", &analysis_id<Sink, ParasiticRow>},
    {"episode",  // 0: not known (NULL)
     [](Sink& s, int i, const RowKeys&, const ParasiticRow& r) {
       s.bind(i, r.episode > 0 ? std::optional<std::int64_t>(r.episode) : std::nullopt);
     }},
};

template <typename Sink>
inline constexpr Field<Sink, EventRow> kEventFields[] = {
    {"run_id", &run_id<Sink, EventRow>},
    {"time_s", &member<Sink, &EventRow::time_s>},
    {"kind", [](Sink& s, int i, const RowKeys&, const EventRow& e) { s.bind(i, to_string(e.kind)); }},
    {"detail", &member<Sink, &EventRow::detail>},
    {"analysis_id", &analysis_id<Sink, EventRow>},
};

template <typename Sink>
inline constexpr Field<Sink, StepRow> kStepFields[] = {
    {"run_id", &run_id<Sink, StepRow>},
    {"step_index", [](Sink& s, int i, const RowKeys&, const StepRow& r) { s.bind(i, std::int64_t{r.index}); }},
    {"name", &member<Sink, &StepRow::name>},
    {"kind", [](Sink& s, int i, const RowKeys&, const StepRow& r) { s.bind(i, to_string(r.kind)); }},
    {"started_s", &member<Sink, &StepRow::started_s>},
    {"ended_s", &member<Sink, &StepRow::ended_s>},
    {"end_reason", &member<Sink, &StepRow::end_reason>},
    {"charge_c", &member<Sink, &StepRow::charge_c>},
};

static_assert(kMaxPacksPerString == 8, "one pack<N>_voltage_v field per pack of a string");

}  // namespace row_fields

template <typename Sink>
std::span<const Field<Sink, SampleRow>> sample_fields() { return row_fields::kSampleFields<Sink>; }
template <typename Sink>
std::span<const Field<Sink, EstimateRow>> estimate_fields() { return row_fields::kEstimateFields<Sink>; }
template <typename Sink>
std::span<const Field<Sink, PredictionRow>> prediction_fields() { return row_fields::kPredictionFields<Sink>; }
template <typename Sink>
std::span<const Field<Sink, ParasiticRow>> parasitic_fields() { return row_fields::kParasiticFields<Sink>; }
template <typename Sink>
std::span<const Field<Sink, EventRow>> event_fields() { return row_fields::kEventFields<Sink>; }
template <typename Sink>
std::span<const Field<Sink, StepRow>> step_fields() { return row_fields::kStepFields<Sink>; }

// The entries of `fields` in the described column order of `table`; throws
// std::logic_error for a described column with no entry, or an entry for a
// column the table lacks.
template <typename Sink, typename Row>
std::vector<const Field<Sink, Row>*> in_table_order(std::string_view table_name,
                                                    std::span<const Field<Sink, Row>> fields) {
  const Table& t = table(table_name);
  std::vector<const Field<Sink, Row>*> out;
  for (const Column& c : t.columns) {
    const Field<Sink, Row>* found = nullptr;
    for (const Field<Sink, Row>& f : fields) {
      if (f.column == c.name) found = &f;
    }
    if (found == nullptr) {
      throw std::logic_error(fmt::format("{}.{} is described (store/tables.cc) but its row gives no value for it "
                                         "(store/row_fields.h)",
                                         table_name, c.name));
    }
    out.push_back(found);
  }
  for (const Field<Sink, Row>& f : fields) {
    if (t.index_of(f.column) < 0) {
      throw std::logic_error(fmt::format("store/row_fields.h gives {}.{}, which the table's description "
                                         "(store/tables.cc) does not have",
                                         table_name, f.column));
    }
  }
  return out;
}

// "a, b, c" of those entries' columns.
template <typename Sink, typename Row>
std::string column_list(const std::vector<const Field<Sink, Row>*>& ordered) {
  std::string out;
  for (const Field<Sink, Row>* f : ordered) {
    if (!out.empty()) out += ", ";
    out += f->column;
  }
  return out;
}

}  // namespace hilstand::store
