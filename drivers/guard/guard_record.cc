#include "guard/guard_record.h"

#include <fcntl.h>
#include <unistd.h>

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <sstream>

namespace hilstand::guard {

std::string format_record(const GuardRecord& r) {
  return fmt::format("run: {}\nstand: {}\nlost_at: {}\naction: {}\nopen_ms: {:.3f}\nok: {}\n", r.run_id, r.stand,
                     r.lost_at, r.action, r.open_ms, r.ok ? "yes" : "no");
}

bool parse_record(const std::string& text, GuardRecord& out) {
  std::istringstream in(text);
  std::string line;
  bool has_run = false;
  while (std::getline(in, line)) {
    const auto colon = line.find(": ");
    if (colon == std::string::npos) continue;
    const std::string key = line.substr(0, colon), value = line.substr(colon + 2);
    try {
      if (key == "run") {
        out.run_id = std::stoll(value);
        has_run = true;
      } else if (key == "stand") {
        out.stand = value;
      } else if (key == "lost_at") {
        out.lost_at = value;
      } else if (key == "action") {
        out.action = value;
      } else if (key == "open_ms") {
        out.open_ms = std::stod(value);
      } else if (key == "ok") {
        out.ok = value == "yes";
      }
    } catch (const std::exception&) {
      return false;  // a number that is not one: not a record of ours
    }
  }
  return has_run;
}

bool write_record(const std::filesystem::path& path, const GuardRecord& r) {
  std::error_code ec;
  std::filesystem::create_directories(path.parent_path(), ec);
  const std::string tmp = path.string() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return false;
  const std::string text = format_record(r);
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n <= 0) {
      ::close(fd);
      return false;
    }
    done += static_cast<std::size_t>(n);
  }
  const bool synced = ::fsync(fd) == 0;
  ::close(fd);
  if (!synced || std::rename(tmp.c_str(), path.c_str()) != 0) return false;
  // The rename itself durable: the directory synced too.
  const int dir = ::open(path.parent_path().c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    (void)::fsync(dir);
    ::close(dir);
  }
  return true;
}

std::vector<GuardRecord> read_records(const std::filesystem::path& dir) {
  std::vector<std::filesystem::path> files;
  std::error_code ec;
  for (auto it = std::filesystem::directory_iterator(dir, ec); !ec && it != std::filesystem::directory_iterator();
       it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.rfind("guardian-", 0) == 0 && it->path().extension() == ".txt") files.push_back(it->path());
  }
  std::sort(files.begin(), files.end());
  std::vector<GuardRecord> records;
  for (const auto& f : files) {
    std::ifstream in(f);
    std::stringstream text;
    text << in.rdbuf();
    GuardRecord r;
    if (parse_record(text.str(), r)) {
      r.file = f.filename().string();
      r.seen = r.file.size() > 9 && r.file.ends_with(".seen.txt");
      records.push_back(std::move(r));
    }
  }
  return records;
}

void mark_seen(const std::filesystem::path& file) {
  const std::string name = file.filename().string();
  if (name.ends_with(".seen.txt") || !name.ends_with(".txt")) return;
  std::error_code ec;
  std::filesystem::rename(file, file.parent_path() / (name.substr(0, name.size() - 4) + ".seen.txt"), ec);
}

std::filesystem::path records_dir_for(const std::string& db_path) {
  return std::filesystem::absolute(db_path).string() + ".guardian";
}

std::string describe(const GuardRecord& r) {
  const std::string run = r.run_id > 0 ? fmt::format("run {}", r.run_id) : std::string("a run not yet begun");
  return fmt::format("{} on {}: the controller was lost at {}; the guardian {} ({:.1f} ms){}", run, r.stand, r.lost_at,
                     r.action, r.open_ms, r.ok ? "" : " -- NOT every command went out: check the stand");
}

std::string utc_now_iso() {
  const auto now = std::chrono::system_clock::now();
  const std::time_t t = std::chrono::system_clock::to_time_t(now);
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count() % 1000;
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S", &tm);
  return fmt::format("{}.{:03d}Z", buf, static_cast<int>(ms));
}

}  // namespace hilstand::guard
