#pragma once
// hilstand reprocess on PostgreSQL: a new analysis of a run and its rows
// written in one transaction, as store::ResultsStore::write_analysis does on
// SQLite (the same checks, the same rows), the rows in multi-row INSERTs.

#include <cstdint>

#include "pg/pg_connection.h"
#include "records/records.h"

namespace hilstand::pg {

// Returns the new analysis's id. Throws StoreError (nothing written) for an
// unknown run, a run that has not ended, or a name the run already has.
std::int64_t write_analysis(Connection& db, const AnalysisHeader& header, const AnalysisRows& rows);

}  // namespace hilstand::pg
