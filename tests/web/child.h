#pragma once
// The live view's tests and benchmarks: build/bin/hilstand as a child
// (tests/support/child.h), the address it prints read back, a short experiment.

#include <fmt/format.h>

#include <chrono>
#include <fstream>
#include <regex>
#include <string>

#include "support/child.h"
#include "support/paths.h"

namespace hilstand::web::testing {

using hilstand::testing::binary;
using hilstand::testing::Child;
using hilstand::testing::read_text;
using hilstand::testing::source;

// The live view's address, once `child` has printed it ("http://127.0.0.1:PORT/?token=...");
// empty after `timeout` or when it ends first.
inline std::string wait_for_url(Child& child, std::chrono::milliseconds timeout) {
  return child.wait_for_output(std::regex(R"(http://127\.0\.0\.1:[0-9]+/\?token=[0-9a-f]+)"), timeout);
}

// "http://127.0.0.1:PORT/?token=T" -> PORT and T.
inline unsigned short url_port(const std::string& url) {
  const auto colon = url.find(':', 7);
  return static_cast<unsigned short>(std::stoi(url.substr(colon + 1)));
}
inline std::string url_token(const std::string& url) { return url.substr(url.find("token=") + 6); }

// A short experiment on the simulated rig: the first `seconds` of the paper's
// sample flight, 1 ohm across the packs from `parasitic_at_s`, a prediction
// every 5 s; written into `dir` with absolute paths.
inline std::string short_experiment(const std::string& dir, double seconds, double parasitic_at_s) {
  std::ifstream in(source("profiles/currents/edge540-sample-b12.csv"));
  std::string line, csv;
  std::getline(in, line);
  csv = line + "\n";
  while (std::getline(in, line)) {
    if (std::stod(line.substr(0, line.find(','))) > seconds + 1e-6) break;
    csv += line + "\n";
  }
  std::ofstream(fmt::format("{}/profile.csv", dir)) << csv;
  std::string text = read_text(source("experiments/paper-rp1.toml"));
  text = std::regex_replace(text, std::regex("\"\\.\\./profiles/currents/[^\"]*\""), fmt::format("\"{}/profile.csv\"", dir));
  text = std::regex_replace(text, std::regex("\"\\.\\./profiles/"), fmt::format("\"{}", source("profiles/")));
  text = std::regex_replace(text, std::regex("at = \\{ value = 200,"), fmt::format("at = {{ value = {},", parasitic_at_s));
  text = std::regex_replace(text, std::regex("prediction_interval = \\{ value = [0-9.]+"), "prediction_interval = { value = 5");
  const std::string path = fmt::format("{}/experiment.toml", dir);
  std::ofstream(path) << text;
  return path;
}

}  // namespace hilstand::web::testing
