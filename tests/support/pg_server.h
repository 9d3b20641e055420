#pragma once
// A throwaway PostgreSQL server for the tests: initdb into a temporary
// directory, a private port on 127.0.0.1 (and a Unix socket in that
// directory), trust authentication for connections from this machine only,
// stopped and removed with the object. Needs Debian's `postgresql` package
// (the server binaries under /usr/lib/postgresql/<version>/bin). PostgreSQL
// refuses to run as root, so as root the cluster belongs to, and runs as, the
// package's `postgres` user.
//
// Tests that need a server make their own, so they can stop, kill and
// restart it, and never touch a server someone else runs.

#include <fmt/format.h>
#include <netinet/in.h>
#include <pwd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <random>
#include <stdexcept>
#include <string>

#include "support/shell_command.h"

namespace hilstand::testing {

class TestPostgres {
 public:
  // Creates and starts the cluster. Throws std::runtime_error with initdb's
  // or the server's log when either fails.
  TestPostgres() {
    bin_ = find_bindir();
    std::mt19937_64 rng(std::random_device{}());
    dir_ = std::filesystem::temp_directory_path() / fmt::format("hilstand-pg-{:x}", rng());
    std::filesystem::create_directories(dir_);
    if (geteuid() == 0) {
      const passwd* pw = getpwnam("postgres");
      if (!pw) throw std::runtime_error("running as root needs the postgres user (Debian's postgresql package)");
      run_as_ = "runuser -u postgres -- ";
      if (chown(dir_.c_str(), pw->pw_uid, pw->pw_gid) != 0) throw std::runtime_error("chown of the cluster directory");
    }
    port_ = free_port();
    const auto init = run_shell(fmt::format("{}{}/initdb -D {}/data -U postgres --auth=trust -E UTF8 --no-locale "
                                            "--no-instructions",
                                            run_as_, bin_, dir_.string()));
    if (init.status != 0) throw std::runtime_error("initdb failed: " + init.output);
    // Loopback only; a small server that starts in a second.
    std::ofstream conf(dir_ / "data" / "postgresql.conf", std::ios::app);
    conf << fmt::format(
        "listen_addresses = '127.0.0.1'\nport = {}\nunix_socket_directories = '{}'\nmax_connections = 60\n"
        "shared_buffers = 32MB\nfsync = on\nsynchronous_commit = on\n",
        port_, dir_.string());
    conf.close();
    start();
  }
  ~TestPostgres() {
    stop_quietly();
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  TestPostgres(const TestPostgres&) = delete;
  TestPostgres& operator=(const TestPostgres&) = delete;

  int port() const { return port_; }
  // A database on this server (created by create_database), as a URL.
  std::string url(const std::string& dbname = "postgres", const std::string& user = "postgres") const {
    return fmt::format("postgresql://{}@127.0.0.1:{}/{}", user, port_, dbname);
  }
  // psql's -c, as the superuser; its output (throws when it fails).
  std::string psql(const std::string& sql, const std::string& dbname = "postgres") const {
    const auto r = run_shell(fmt::format("{}/psql -X -q -t -A -v ON_ERROR_STOP=1 -h 127.0.0.1 -p {} -U postgres -d {} -c {}",
                                         client_bindir(), port_, dbname, shell_quote(sql)));
    if (r.status != 0) throw std::runtime_error("psql failed: " + r.output);
    return r.output;
  }
  void create_database(const std::string& dbname) const { psql(fmt::format("CREATE DATABASE \"{}\"", dbname)); }

  void start() {
    const auto r = run_shell(fmt::format("{}{}/pg_ctl -D {}/data -l {}/log -w -t 60 start", run_as_, bin_,
                                         dir_.string(), dir_.string()));
    if (r.status != 0) throw std::runtime_error("the test server did not start: " + r.output + "\n" + log());
    running_ = true;
  }
  // A clean shutdown (connections are closed, the server checkpoints).
  void stop() { ctl("stop -m fast"); }
  // As a crash: every server process ends at once, without a checkpoint, so
  // the next start runs crash recovery from the WAL.
  void kill() { ctl("stop -m immediate"); }
  std::string log() const {
    std::ifstream in(dir_ / "log");
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

 private:
  void ctl(const std::string& what) {
    const auto r = run_shell(fmt::format("{}{}/pg_ctl -D {}/data -w -t 60 {}", run_as_, bin_, dir_.string(), what));
    if (r.status != 0) throw std::runtime_error("pg_ctl " + what + " failed: " + r.output);
    running_ = false;
  }
  void stop_quietly() {
    if (running_) run_shell(fmt::format("{}{}/pg_ctl -D {}/data -w -t 30 stop -m immediate", run_as_, bin_, dir_.string()));
    running_ = false;
  }
  static std::string find_bindir() {
    namespace fs = std::filesystem;
    std::string best;
    std::error_code ec;
    for (const auto& d : fs::directory_iterator("/usr/lib/postgresql", ec)) {
      if (fs::exists(d.path() / "bin" / "initdb") && d.path().string() > best) best = d.path().string();
    }
    if (best.empty()) {
      throw std::runtime_error("no PostgreSQL server found under /usr/lib/postgresql: install Debian's postgresql "
                               "package (tools/setup-deps does)");
    }
    return best + "/bin";
  }
  std::string client_bindir() const { return bin_; }
  static std::string shell_quote(const std::string& s) {
    std::string q = "'";
    for (const char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return q + "'";
  }
  // A port nobody listens on now (the kernel's pick for port 0).
  static int free_port() {
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t len = sizeof a;
    if (fd < 0 || bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
        getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
      throw std::runtime_error("no free port on 127.0.0.1");
    }
    const int port = ntohs(a.sin_port);
    close(fd);
    return port;
  }

  std::string bin_;
  std::filesystem::path dir_;
  std::string run_as_;
  int port_ = 0;
  bool running_ = false;
};

}  // namespace hilstand::testing
