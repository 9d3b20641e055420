// Replays tests/sim/data/session-transcript.jsonl, byte for byte as a client
// sent it, against hilstand-sim in virtual time, and checks every reply: the
// transcript pins the wire format (field names, types, Result codes, "\r\n").
// Regenerate after a deliberate change with HILSTAND_UPDATE_TRANSCRIPT=1.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>

#include "sim_fixture.h"

namespace hilstand::simtest {
namespace {

const char* kTranscript = "tests/sim/data/session-transcript.jsonl";

// A short session: what a HIL run does first, then a few 10 Hz steps, a
// throttle rejection, a relay-free error, and a pretty-printed request with no
// delimiter (as pymacnet sends them).
std::vector<std::string> session_requests() {
  return {
      R"({"jsonrpc":"2.0","method":"MacNet","params":{"FClass":1,"FNum":2},"id":1})",
      R"({"jsonrpc":"2.0","method":"MacNet","params":{"FClass":6,"FNum":10,"Chan":0,"VSafeMax":43.0,"VSafeMin":34.0,"ISafeChg":5.0,"ISafeDis":60.0,"PBatSafeChg":200.0,"PBatSafeDis":2500.0},"id":2})",
      R"({"jsonrpc":"2.0","method":"MacNet","params":{"FClass":6,"FNum":7,"Chan":0,"TestName":"transcript","Current":20.0,"Voltage":65536,"Power":65536,"Resistance":0,"CurrentRange":4,"ChMode":"D","DataTime":0.1,"DataV":0,"DataI":0},"id":3})",
      R"({"jsonrpc":"2.0","method":"hilstand.sim","params":{"Advance_s":0.1},"id":4})",
      R"({"jsonrpc":"2.0","method":"MacNet","params":{"FClass":6,"FNum":8,"Chan":0,"Current":22.5,"ChMode":"D"},"id":5})",
      R"({"jsonrpc":"2.0","method":"MacNet","params":{"FClass":6,"FNum":8,"Chan":0,"Current":23.0,"ChMode":"D"},"id":6})",
      R"({"jsonrpc":"2.0","method":"MacNet","params":{"FClass":4,"FNum":7,"Chan":0},"id":7})",
      R"({"jsonrpc":"2.0","method":"MacNet","params":{"FClass":4,"FNum":4,"Chan":0},"id":8})",
      "{\n    \"jsonrpc\": \"2.0\",\n    \"method\": \"MacNet\",\n    \"params\": {\n        \"FClass\": 4,\n"
      "        \"FNum\": 1\n    },\n    \"id\": 9\n}",
      R"({"jsonrpc":"2.0","method":"MacNet","params":{"FClass":4,"FNum":7,"Chan":9},"id":10})",
      R"({"jsonrpc":"2.0","method":"MacNet","params":{"FClass":6,"FNum":3,"Chan":0},"id":11})",
      R"({"jsonrpc":"2.0","method":"MacNet","params":{"FClass":4,"FNum":7,"Chan":0},"id":12})",
      R"({"jsonrpc":"2.0","method":"MacNet","params":{"FClass":6,"FNum":5,"Chan":0},"id":13})",
      R"({"jsonrpc":"2.0","method":"MacNet","params":{"FNum":7,"Chan":0},"id":14})",
  };
}

// Equal JSON, numbers within a relative 1e-9 (the last bits of a float may
// differ between compilers; anything more is a change of behaviour).
bool same_json(const Json& a, const Json& b) {
  if (a.is_number() && b.is_number()) {
    const double x = a.get<double>(), y = b.get<double>();
    return std::abs(x - y) <= 1e-9 * std::max(1.0, std::max(std::abs(x), std::abs(y)));
  }
  if (a.type() != b.type()) return false;
  if (a.is_object()) {
    if (a.size() != b.size()) return false;
    for (auto it = a.begin(); it != a.end(); ++it) {
      if (!b.contains(it.key()) || !same_json(it.value(), b[it.key()])) return false;
    }
    return true;
  }
  if (a.is_array()) {
    if (a.size() != b.size()) return false;
    for (std::size_t i = 0; i < a.size(); ++i) {
      if (!same_json(a[i], b[i])) return false;
    }
    return true;
  }
  return a == b;
}

// Sends one request as raw bytes and returns the raw reply line.
std::string exchange(transport::ByteStream& link, const std::string& request) {
  EXPECT_TRUE(link.write(request, 1000ms).ok());
  std::string reply;
  while (reply.find("\r\n") == std::string::npos) {
    auto r = link.read_some(reply, 1000ms);
    if (!r.ok()) {
      ADD_FAILURE() << "no reply to " << request << ": " << r.message;
      break;
    }
  }
  return reply;
}

TEST(Transcript, ReplayGivesTheRecordedReplies) {
  auto sim = start_sim(stand_rig(), {"--virtual-time"});
  auto link = transport::make_stream(sim->addresses().cycler.at(0));
  ASSERT_TRUE(link->connect(1000ms).ok());
  const std::string path = source_path(kTranscript);

  if (std::getenv("HILSTAND_UPDATE_TRANSCRIPT")) {
    std::ofstream out(path);
    for (const auto& request : session_requests()) {
      out << Json{{"request", request}, {"reply", exchange(*link, request)}}.dump() << "\n";
    }
    GTEST_SKIP() << "wrote " << path;
  }

  std::ifstream in(path);
  ASSERT_TRUE(in) << "missing " << path << " (regenerate with HILSTAND_UPDATE_TRANSCRIPT=1)";
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    const Json entry = Json::parse(line);
    const std::string request = entry["request"];
    const std::string expected = entry["reply"];
    const std::string actual = exchange(*link, request);
    ++n;
    ASSERT_TRUE(actual.size() >= 2 && actual.substr(actual.size() - 2) == "\r\n") << actual;
    EXPECT_TRUE(same_json(Json::parse(actual), Json::parse(expected)))
        << "exchange " << n << "\nrequest:  " << request << "\nexpected: " << expected << "actual:   " << actual;
  }
  EXPECT_EQ(n, static_cast<int>(session_requests().size()));
}

TEST(Transcript, PinsTheFactsAClientReliesOn) {
  std::ifstream in(source_path(kTranscript));
  ASSERT_TRUE(in);
  std::vector<Json> replies;
  std::string line;
  while (std::getline(in, line)) replies.push_back(Json::parse(Json::parse(line)["reply"].get<std::string>()));
  ASSERT_EQ(replies.size(), session_requests().size());
  EXPECT_EQ(replies[0]["result"]["TestChannels"], 2);
  EXPECT_EQ(replies[2]["result"]["Result"], 0);   // (6,7) OK
  EXPECT_EQ(replies[4]["result"]["Result"], 0);   // (6,8) 100 ms after the start
  EXPECT_EQ(replies[5]["result"]["Result"], 3);   // (6,8) again at once: too fast
  // Discharge is negative; readings are sampled each physics step, so the
  // 22.5 A set point shows only after the next step.
  EXPECT_NEAR(replies[6]["result"]["Current"].get<double>(), -20.0, 0.03);
  EXPECT_EQ(replies[11]["result"]["Current"], 0.0);  // suspended: output off
  EXPECT_EQ(replies[7]["result"]["Len"], 3);
  EXPECT_EQ(replies[8]["id"], 9);                 // the pretty-printed request was framed
  EXPECT_EQ(replies[9]["error"]["code"], macnet::rpc_code::kInvalidParams);
  EXPECT_EQ(replies[11]["result"]["Stat"], 3);    // operator suspended
  EXPECT_EQ(replies[11]["result"]["RF2"], 192);
  EXPECT_TRUE(replies[13].contains("error"));     // FClass missing
}

}  // namespace
}  // namespace hilstand::simtest
