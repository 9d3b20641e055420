#pragma once
// Everything a run will use, checked before anything is opened or energised.
// experiments::read_plan reads the files; this adds, for every run the plan
// makes (each value of a campaign's vary included), the stand as the run will
// drive it: the rig file as hilstand-sim loads it, the cycler and relay URIs
// as the transports parse them (nothing is connected), and each scheduled
// parasitic resistance as the relay bank makes it (relay::choose_channels
// within the bank's tolerance). `hilstand validate` and `hilstand run` both
// call read_checked_plan / load_checked_plan, so a file that validates is one
// the run accepts.

#include <string>
#include <vector>

#include "common/toml_reader.h"
#include "experiments/experiment.h"

namespace hilstand {

// Rig files already loaded, by path, or why one did not load: a plan of many
// runs on one rig (a channel list, --channels 1-256) loads it once.
struct RigFileCache;

// The stand problems of one run, each at the file, line and column of the key
// it comes from (StandSources); `file` names the file the run comes from (the
// campaign for a run its vary derived, else the experiment), for a problem
// without a line. `e` may be one read with problems (Loaded::partial): what
// was not read is not checked. `campaign`: the plan `e` is part of, whose
// rig, channels or vary override the experiment's keys.
std::vector<Diagnostic> check_stand(const experiments::Experiment& e, const std::string& file,
                                    RigFileCache* rigs = nullptr, const experiments::Campaign* campaign = nullptr);


// read_plan, then check_stand on every run the plan makes, the runs read with
// problems included (as far as they were read), so every problem of the files
// and of the stands is reported in one pass; `value` only when both found
// nothing. With `channels` (hilstand run --channels) the plan is first
// scheduled on them (experiments::schedule_on_channels). A campaign with a
// channels list is checked on every channel of it, since each experiment may
// run on any.
experiments::Loaded<experiments::Campaign> read_checked_plan(const std::string& path,
                                                             const std::vector<int>& channels = {});
// As read_checked_plan, throwing InputError listing every diagnostic.
experiments::Campaign load_checked_plan(const std::string& path, const std::vector<int>& channels = {});

}  // namespace hilstand
