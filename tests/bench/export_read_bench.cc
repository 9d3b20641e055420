// How fast `hilstand inspect` reads a real-layout lab export, and in how much
// memory, side by side with pandas.read_csv on the same file. Prints its
// figures; asserts nothing.
//
//   build/bin/hilstand-bench-export-read [--mb 100,1000] [--dir DIR] [--no-pandas | --python PATH]
//
// For each size it writes a Maccor text export of that many megabytes into
// DIR (default: the temp directory; removed after): a preamble line, then 40
// tab-separated columns as Maccor writes them (Rec#, Cyc#, Step,
// Test (Sec), ..., Amps, Volts, State, DPt Time, VAR1..VAR15, an aux input and
// its unit), 10 Hz rows of a discharge with rests and charges. Then, each in a
// process of its own, measured by wait4:
//   - build/bin/hilstand inspect FILE: wall time of the whole command, its
//     peak resident memory;
//   - python3 with pandas: the time of pandas.read_csv(FILE, sep='\t',
//     skiprows=1) alone (Python's start and the import excluded), and the
//     process's peak resident memory.
// Without python3's pandas (Debian: python3-pandas) the pandas column says so.

#include <fcntl.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>
#include <vector>

extern char** environ;

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr const char* kHeader =
    "Rec#\tCyc#\tStep\tTest (Sec)\tStep (Sec)\tAmp-hr\tWatt-hr\tAmps\tVolts\tState\tES\tDPt Time\tLoop1\tLoop2\t"
    "Loop3\tLoop4\tACImp/Ohms\tDCIR/Ohms\tWF Chg Cap\tWF Dis Cap\tWF Chg E\tWF Dis E\tRange\tVAR1\tVAR2\tVAR3\t"
    "VAR4\tVAR5\tVAR6\tVAR7\tVAR8\tVAR9\tVAR10\tVAR11\tVAR12\tVAR13\tVAR14\tVAR15\tAux #1\t Units";

// A Maccor export of at least `bytes`: discharges at 3.2 A for an hour, each
// followed by a 10-minute rest and a charge at 1.6 A, logged at 10 Hz.
void write_export(const fs::path& path, std::uintmax_t bytes) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) throw std::runtime_error(fmt::format("cannot write {}", path.string()));
  std::string out = fmt::format(
      "Today's Date 12/24/2026  Date of Test:\t12/24/2026\t Filename:\tC:\\Data\\bench.010 Procedure: "
      "bench.000\tComment/Barcode: bench\r\n{}\r\n",
      kHeader);
  std::uintmax_t written = 0;
  double amp_hr = 0, watt_hr = 0, step_time = 0;
  int step = 1, cycle = 1;
  for (long rec = 1; written + out.size() < bytes; ++rec) {
    const double t = 0.1 * static_cast<double>(rec - 1);
    const double in_cycle = std::fmod(t, 3600.0 + 600.0 + 7200.0);
    const char state = in_cycle < 3600 ? 'D' : in_cycle < 4200 ? 'R' : 'C';
    const double amps = state == 'D' ? 3.2 : state == 'R' ? 0.0 : 1.6;
    const double volts = state == 'D' ? 4.1 - 0.8 * in_cycle / 3600 : state == 'R' ? 3.4 : 3.3 + 0.8 * (in_cycle - 4200) / 7200;
    const int new_step = state == 'D' ? 1 : state == 'R' ? 2 : 3;
    if (new_step != step) {
      step = new_step;
      step_time = 0;
      amp_hr = watt_hr = 0;
      if (step == 1) ++cycle;
    }
    step_time += 0.1;
    amp_hr += amps * 0.1 / 3600;
    watt_hr += amps * volts * 0.1 / 3600;
    fmt::format_to(std::back_inserter(out),
                   "{}\t{}\t{}\t{:.4f}\t{:.4f}\t{:.10f}\t{:.10f}\t{:.10f}\t{:.8f}\t{}\t1\t12/24/2026 09:{:02d}:{:02d}\t3\t"
                   "65501\t0\t0\t0.00000\t0.00000\tN/A\tN/A\tN/A\tN/A\t1\t0.00000\t0.00000\t0.00000\t0.00000\t0.00000\t"
                   "0.00000\t0.00000\t0.00000\t0.00000\t0.00000\t0.00000\t0.00000\t0.00000\t0.00000\t0.00000\t{:.5f}\t C  "
                   "\r\n",
                   rec, cycle, step, t, step_time, amp_hr, watt_hr, amps, volts, state,
                   static_cast<int>(t / 60) % 60, static_cast<int>(t) % 60, 25.0 + 0.001 * static_cast<double>(rec % 1000));
    if (out.size() > (1u << 20)) {
      written += std::fwrite(out.data(), 1, out.size(), f);
      out.clear();
    }
  }
  written += std::fwrite(out.data(), 1, out.size(), f);
  if (std::fclose(f) != 0) throw std::runtime_error(fmt::format("cannot write {}", path.string()));
}

struct Measured {
  int status = 0;
  double wall_s = 0;
  double peak_mb = 0;  // resident, from wait4
  std::string output;  // its standard output
};

// Runs argv with standard output into `out_path`, standard error inherited.
Measured measure(const std::vector<std::string>& args, const fs::path& out_path) {
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid = 0;
  const auto start = Clock::now();
  const int rc = posix_spawnp(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) throw std::runtime_error(fmt::format("cannot start {}: {}", args[0], std::strerror(rc)));
  int status = 0;
  rusage usage{};
  ::wait4(pid, &status, 0, &usage);
  Measured m;
  m.wall_s = std::chrono::duration<double>(Clock::now() - start).count();
  m.status = status;
  m.peak_mb = static_cast<double>(usage.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
  std::ifstream in(out_path);
  m.output.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  return m;
}

// The first of `candidates` that can import pandas; empty when none can.
std::string python_with_pandas(const std::vector<std::string>& candidates) {
  for (const auto& p : candidates) {
    if (std::system(fmt::format("'{}' -c 'import pandas' >/dev/null 2>&1", p).c_str()) == 0) return p;
  }
  return {};
}

std::vector<double> parse_sizes(const std::string& list) {
  std::vector<double> out;
  std::size_t start = 0;
  while (start < list.size()) {
    const std::size_t comma = list.find(',', start);
    out.push_back(std::stod(list.substr(start, comma == std::string::npos ? std::string::npos : comma - start)));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<double> sizes_mb{100, 1000};
  fs::path dir = fs::temp_directory_path();
  bool pandas = true;
  std::vector<std::string> pythons{"python3", "/usr/bin/python3"};  // a python3 first on PATH may lack Debian's pandas
  for (int k = 1; k < argc; ++k) {
    const std::string a = argv[k];
    if (a == "--mb" && k + 1 < argc) sizes_mb = parse_sizes(argv[++k]);
    else if (a == "--dir" && k + 1 < argc) dir = argv[++k];
    else if (a == "--no-pandas") pandas = false;
    else if (a == "--python" && k + 1 < argc) pythons = {argv[++k]};
    else {
      std::fprintf(stderr, "usage: %s [--mb 100,1000] [--dir DIR] [--no-pandas | --python PATH]\n", argv[0]);
      return 2;
    }
  }
  const std::string hilstand = std::string(HILSTAND_BINARY_DIR) + "/bin/hilstand";
  const std::string python = pandas ? python_with_pandas(pythons) : std::string();
  const bool with_pandas = !python.empty();
  if (pandas && !with_pandas) {
    fmt::print("pandas: not measured, {} cannot import pandas (Debian: python3-pandas)\n", fmt::join(pythons, " nor "));
  }
  if (with_pandas) fmt::print("pandas: {} {}\n", python, "(its read_csv timed alone, without Python's start)");
  const fs::path work = dir / fmt::format("hilstand-bench-export-read-{}", ::getpid());
  fs::create_directories(work);
  fmt::print("{:>8} {:>10} | {:>22} {:>14} | {:>22} {:>14}\n", "file MB", "rows", "hilstand inspect s",
             "peak RSS MB", "pandas.read_csv s", "peak RSS MB");
  int failures = 0;
  for (const double mb : sizes_mb) {
    const fs::path file = work / fmt::format("export-{:.0f}MB.txt", mb);
    write_export(file, static_cast<std::uintmax_t>(mb * 1e6));
    const double file_mb = static_cast<double>(fs::file_size(file)) / 1e6;
    const Measured h = measure({hilstand, "inspect", file.string()}, work / "inspect.out");
    std::string rows = "?";
    if (const auto at = h.output.find(" rows from line"); at != std::string::npos) {
      const auto comma = h.output.rfind(", ", at);
      if (comma != std::string::npos) rows = h.output.substr(comma + 2, at - comma - 2);
    }
    if (h.status != 0) {
      ++failures;
      fmt::print("hilstand inspect failed (status {}): {}\n", h.status, h.output);
    }
    std::string pandas_s = "-", pandas_mb = "-";
    if (with_pandas) {
      const Measured p = measure({python, "-c",
                                  "import sys, time, pandas\n"
                                  "t = time.perf_counter()\n"
                                  "f = pandas.read_csv(sys.argv[1], sep='\\t', skiprows=1)\n"
                                  "print(time.perf_counter() - t, len(f))\n",
                                  file.string()},
                                 work / "pandas.out");
      if (p.status == 0) {
        pandas_s = fmt::format("{:.3f}", std::stod(p.output));
        pandas_mb = fmt::format("{:.1f}", p.peak_mb);
      } else {
        pandas_s = fmt::format("failed ({})", p.status);
      }
    }
    fmt::print("{:>8.1f} {:>10} | {:>22.3f} {:>14.1f} | {:>22} {:>14}\n", file_mb, rows, h.wall_s, h.peak_mb, pandas_s,
               pandas_mb);
    std::fflush(stdout);
    fs::remove(file);
  }
  std::error_code ec;
  fs::remove_all(work, ec);
  return failures == 0 ? 0 : 1;
}
