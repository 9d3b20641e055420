// A report opened in headless Chromium (Debian's `chromium`, installed by
// tools/setup-deps): every chart drew its data, and a screenshot is kept as a
// test artefact in <build>/test-artefacts/report/.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>

#include "campaign_fixture.h"
#include "real_campaign.h"
#include "report/fit_report.h"
#include "report/html_report.h"
#include "report/report_data.h"

namespace hilstand::report {
namespace {

namespace fs = std::filesystem;

std::string chromium_path() {
  if (const char* env = std::getenv("HILSTAND_CHROMIUM")) return env;
  for (const char* p : {"/usr/bin/chromium", "/usr/bin/chromium-browser"}) {
    if (fs::exists(p)) return p;
  }
  return {};
}

std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Runs headless Chromium with a fresh profile and no network features; returns its exit status.
int run_chromium(const std::string& chromium, const fs::path& profile, const std::string& args,
                 const fs::path& stdout_path) {
  const std::string cmd = fmt::format(
      "timeout 120 '{}' --headless --no-sandbox --disable-gpu --disable-quic --no-first-run "
      "--disable-background-networking --disable-component-update --disable-sync --disable-extensions "
      "--hide-scrollbars --user-data-dir='{}' {} > '{}' 2>'{}.stderr'",
      chromium, profile.string(), args, stdout_path.string(), stdout_path.string());
  return std::system(cmd.c_str());
}

// The page's DOM after its script ran (?selftest), kept at dom_path; false
// with `why` when Chromium failed or the script did not finish.
bool selftest_dom(const std::string& chromium, const fs::path& profile, const fs::path& html, const fs::path& dom_path,
                  std::string& dom, std::string& why) {
  const int status = run_chromium(
      chromium, profile, fmt::format("--virtual-time-budget=30000 --dump-dom 'file://{}?selftest'", html.string()),
      dom_path);
  dom = read_file(dom_path);
  if (status != 0) {
    why = fmt::format("Chromium exited with {}:\n{}", status, read_file(dom_path.string() + ".stderr"));
    return false;
  }
  if (dom.find("data-report-ready=\"1\"") == std::string::npos) {
    why = "the page's script did not finish; Chromium said:\n" + read_file(dom_path.string() + ".stderr");
    return false;
  }
  return true;
}

struct Chart {
  long points = -1, series = -1, ink = -1, breaks = -1;
};

std::map<std::string, Chart> charts_in(const std::string& dom) {
  std::map<std::string, Chart> out;
  const std::regex div(R"(<div class="figure"[^>]*>)");
  auto attr = [](const std::string& tag, const std::string& name) -> std::string {
    std::smatch m;
    if (std::regex_search(tag, m, std::regex(name + R"(="([^"]*)\")"))) return m[1];
    return {};
  };
  for (auto it = std::sregex_iterator(dom.begin(), dom.end(), div); it != std::sregex_iterator(); ++it) {
    const std::string tag = it->str();
    Chart c;
    const auto p = attr(tag, "data-points-drawn"), s = attr(tag, "data-series-drawn"), k = attr(tag, "data-ink-pixels");
    if (const auto b = attr(tag, "data-line-breaks"); !b.empty()) c.breaks = std::stol(b);
    if (!p.empty()) c.points = std::stol(p);
    if (!s.empty()) c.series = std::stol(s);
    if (!k.empty()) c.ink = std::stol(k);
    out[attr(tag, "data-chart")] = c;
  }
  return out;
}

// What a browser test needs: Chromium, the artefacts directory kept after the
// test, and a scratch directory of its own.
struct BrowserSetup {
  std::string chromium;
  fs::path artefacts, tmp;
};
BrowserSetup browser_setup(const std::string& name) {
  BrowserSetup b;
  b.chromium = chromium_path();
  b.artefacts = fs::path(HILSTAND_BINARY_DIR) / "test-artefacts" / "report";
  fs::create_directories(b.artefacts);
  b.tmp = fs::temp_directory_path() / fmt::format("hilstand-{}-{}", name, ::getpid());
  fs::remove_all(b.tmp);
  fs::create_directories(b.tmp);
  return b;
}
constexpr const char* kNoChromium =
    "Chromium is not installed: run tools/setup-deps (Debian package chromium) or set HILSTAND_CHROMIUM to its path";

TEST(BrowserTest, EveryChartDrawsItsDataInHeadlessChromium) {
  const BrowserSetup b = browser_setup("browser-test");
  ASSERT_FALSE(b.chromium.empty()) << kNoChromium;
  const std::string& chromium = b.chromium;
  const fs::path& artefacts = b.artefacts;
  const fs::path& tmp = b.tmp;

  // A real campaign of `hilstand run` on the simulated stand: the first 360 s
  // of the sample flight, nominal and with 1 ohm from 120 s (which reaches the
  // 17 V cut-off), with the live prognoser's estimates and predictions.
  const auto real = hilstand::testing::run_real_campaign(tmp / "campaign", 360, {std::nullopt, 1.0}, 120);
  ASSERT_EQ(real.exit_status, 0) << real.log;
  const std::string db = real.db_path;
  const ReportData data = load_report_data(db, {{}, 1});
  ASSERT_EQ(data.runs.size(), 2u);
  ASSERT_TRUE(data.runs[1].cutoff_time_s.has_value()) << "the 1 ohm run did not reach the cut-off";
  struct {
    std::vector<std::int64_t> run_ids;
    std::vector<std::size_t> sample_counts;
  } campaign;
  for (const auto& r : data.runs) {
    campaign.run_ids.push_back(r.info.id);
    campaign.sample_counts.push_back(r.samples.time_s.size());
  }
  const fs::path html = artefacts / "report.html";
  {
    std::ofstream out(html, std::ios::binary | std::ios::trunc);
    write_html_report(data, {"hilstand browser test", "hilstand test"}, out);
  }

  std::string dom, why;
  ASSERT_TRUE(selftest_dom(chromium, tmp / "profile-dom", html, artefacts / "report.dom.html", dom, why)) << why;

  const auto charts = charts_in(dom);
  const auto n0 = static_cast<long>(campaign.sample_counts[0]), n1 = static_cast<long>(campaign.sample_counts[1]);
  std::vector<std::string> expected = {"campaign-voltage", "campaign-soc", "campaign-pred-soc", "campaign-pred-eod",
                                       "campaign-rp"};
  for (auto id : campaign.run_ids) {
    for (const char* c : {"voltage", "soc", "pred-soc", "pred-eod", "probability", "power", "energy"}) {
      expected.push_back(fmt::format("run{}-{}", id, c));
    }
  }
  // The live analysis records parasitic estimates from detection on: only the 1 ohm run has them.
  ASSERT_TRUE(data.runs[0].parasitic.time_s.empty());
  ASSERT_FALSE(data.runs[1].parasitic.time_s.empty());
  expected.push_back(fmt::format("run{}-parasitic-current", campaign.run_ids[1]));
  expected.push_back(fmt::format("run{}-parasitic-resistance", campaign.run_ids[1]));
  for (const auto& id : expected) {
    auto it = charts.find(id);
    ASSERT_NE(it, charts.end()) << "no chart " << id;
    EXPECT_GT(it->second.points, 0) << id;
    EXPECT_GT(it->second.series, 0) << id;
    EXPECT_GT(it->second.ink, 100) << id << ": the canvas has (almost) nothing drawn on it";
  }
  EXPECT_EQ(charts.size(), expected.size());
  // Every sample of both packs is drawn: no downsampling at this size.
  EXPECT_EQ(charts.at(fmt::format("run{}-voltage", campaign.run_ids[0])).points, 2 * n0);
  EXPECT_EQ(charts.at(fmt::format("run{}-voltage", campaign.run_ids[1])).points, 2 * n1);
  EXPECT_EQ(charts.at("campaign-voltage").points, 2 * (n0 + n1));
  EXPECT_EQ(charts.at(fmt::format("run{}-soc", campaign.run_ids[0])).points, 2 * 3 * n0);  // mean and +-2 sigma

  const fs::path png = artefacts / "report.png";
  fs::remove(png);
  run_chromium(chromium, tmp / "profile-shot",
               fmt::format("--virtual-time-budget=30000 --window-size=1300,2600 --screenshot='{}' 'file://{}'",
                           png.string(), html.string()),
               artefacts / "report.screenshot.log");
  ASSERT_TRUE(fs::exists(png)) << read_file(artefacts / "report.screenshot.log.stderr");
  EXPECT_GT(fs::file_size(png), 30000u) << "the screenshot is nearly empty";
  fs::remove_all(tmp);
}

// A load that comes and goes (two episodes, nothing between): the parasitic
// charts break their lines between the episodes instead of drawing a ramp
// across the 20 s when no load was connected; the voltage chart has no gap.
TEST(BrowserTest, TheParasiticChartsBreakTheirLinesBetweenTwoEpisodes) {
  const BrowserSetup b = browser_setup("browser-episodes");
  ASSERT_FALSE(b.chromium.empty()) << kNoChromium;
  const std::string db = (b.tmp / "results.db").string();
  const std::int64_t id = testing::write_two_load_run(db);
  const fs::path html = b.artefacts / "episodes.html";
  {
    std::ofstream out(html, std::ios::binary | std::ios::trunc);
    write_html_report(load_report_data(db, {{id}, std::nullopt}), {"hilstand browser test", "hilstand test"}, out);
  }
  std::string dom, why;
  ASSERT_TRUE(selftest_dom(b.chromium, b.tmp / "profile-dom", html, b.artefacts / "episodes.dom.html", dom, why)) << why;
  const auto charts = charts_in(dom);
  for (const char* c : {"parasitic-current", "parasitic-resistance"}) {
    const auto it = charts.find(fmt::format("run{}-{}", id, c));
    ASSERT_NE(it, charts.end()) << c;
    EXPECT_EQ(it->second.breaks, 1) << c;
    EXPECT_EQ(it->second.points > 0, true) << c;
  }
  // Every estimate is drawn: 201 rows in the first episode, 101 in the second.
  EXPECT_EQ(charts.at(fmt::format("run{}-parasitic-current", id)).points, 302);
  EXPECT_EQ(charts.at(fmt::format("run{}-voltage", id)).breaks, 0);
  fs::remove_all(b.tmp);
}

// The fit report (hilstand fit --report): both figures of every data set draw
// their points, decimated when a set is long, in headless Chromium.
TEST(BrowserTest, TheFitReportDrawsEveryDataSet) {
  const BrowserSetup b = browser_setup("fit-browser-test");
  ASSERT_FALSE(b.chromium.empty()) << kNoChromium;
  const std::string& chromium = b.chromium;
  const fs::path& artefacts = b.artefacts;
  const fs::path& tmp = b.tmp;
  FitReportData data;
  data.title = "fit browser test";
  data.generated_by = "hilstand test";
  data.solver = "test";
  for (std::size_t rows : {500u, 50000u}) {
    FitReportSet s;
    s.name = fmt::format("set of {}", rows);
    for (std::size_t k = 0; k < rows; ++k) {
      const double t = 0.1 * static_cast<double>(k);
      s.time_s.push_back(t);
      s.measured_v.push_back(20.0 - 2.0 * static_cast<double>(k) / static_cast<double>(rows) + 0.002 * std::sin(t));
      s.modelled_v.push_back(20.0 - 2.0 * static_cast<double>(k) / static_cast<double>(rows));
    }
    data.sets.push_back(std::move(s));
  }
  data.params.push_back({"q_max", "C", 1.0, 1.1, 0.01, true, ""});
  const fs::path html = artefacts / "fit.html";
  {
    std::ofstream out(html, std::ios::binary | std::ios::trunc);
    write_fit_report(data, out);
  }
  std::string dom, why;
  ASSERT_TRUE(selftest_dom(chromium, tmp / "profile", html, artefacts / "fit.dom.html", dom, why)) << why;
  std::map<std::string, std::pair<long, long>> figures;  // id -> points, ink
  const std::regex div(R"re(<div class="figure" id="(fit-[a-z]+-[0-9]+)" data-points-drawn="([0-9]+)" data-ink-pixels="([0-9]+)")re");
  for (auto it = std::sregex_iterator(dom.begin(), dom.end(), div); it != std::sregex_iterator(); ++it) {
    figures[(*it)[1]] = {std::stol((*it)[2]), std::stol((*it)[3])};
  }
  ASSERT_EQ(figures.size(), 4u) << dom.substr(0, 3000);
  EXPECT_EQ(figures["fit-voltage-0"].first, 2 * 500);  // short: every row, measured and modelled
  EXPECT_EQ(figures["fit-residual-0"].first, 500);
  EXPECT_GT(figures["fit-voltage-1"].first, 2 * 1000);  // long: decimated, not to nothing
  EXPECT_LE(figures["fit-voltage-1"].first, 2 * 4000 + 20);
  for (const auto& [id, f] : figures) EXPECT_GT(f.second, 100) << id << ": nothing drawn on the canvas";
  EXPECT_NE(dom.find("of its 50000 rows drawn"), std::string::npos);
  fs::remove_all(tmp);
}

}  // namespace
}  // namespace hilstand::report
