#pragma once
// PROVISIONAL (pg-read branch): the lead's tests/support/pg_server.h replaces
// this on merge. A throwaway PostgreSQL cluster for the tests: initdb in a
// temporary directory, a server on a private loopback port (as the postgres
// user when run as root), trust authentication.

#include <pwd.h>
#include <signal.h>
#include <sys/socket.h>
#include <netinet/in.h>
#include <unistd.h>

#include <fmt/format.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <thread>

namespace hilstand::test {

class TestPostgres {
 public:
  TestPostgres() {
    dir_ = std::filesystem::temp_directory_path() / fmt::format("hilstand-pg-{}-{}", ::getpid(), counter()++);
    std::filesystem::create_directories(dir_);
    port_ = free_port();
    if (::geteuid() == 0) {
      const passwd* pw = ::getpwnam("postgres");
      if (!pw) throw std::runtime_error("running as root and there is no postgres user to run the server");
      std::filesystem::permissions(dir_, std::filesystem::perms::all);
      as_ = "su postgres -s /bin/sh -c ";
    }
    sh(fmt::format("{}/initdb -D {} -A trust -U postgres --no-sync > {}/initdb.log 2>&1", bin(), data(), dir_.string()));
    start();
  }
  ~TestPostgres() {
    try {
      stop();
    } catch (...) {
    }
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  TestPostgres(const TestPostgres&) = delete;
  TestPostgres& operator=(const TestPostgres&) = delete;

  std::string url(const std::string& dbname, const std::string& user = "postgres") const {
    return fmt::format("postgresql://{}@127.0.0.1:{}/{}", user, port_, dbname);
  }
  int port() const { return port_; }

  void start() {
    sh(fmt::format("{}/pg_ctl -D {} -w -l {}/server.log -o \"-p {} -k {} -c listen_addresses=127.0.0.1 -c fsync=off\" "
                   "start > /dev/null",
                   bin(), data(), dir_.string(), port_, dir_.string()));
  }
  void stop() { sh(fmt::format("{}/pg_ctl -D {} -w -m fast stop > /dev/null 2>&1", bin(), data())); }
  void kill() { sh(fmt::format("{}/pg_ctl -D {} -m immediate stop > /dev/null 2>&1", bin(), data())); }

  // Runs `sql` with psql as the superuser in `dbname`.
  void psql(const std::string& dbname, const std::string& sql) const {
    const std::filesystem::path f = dir_ / "cmd.sql";
    std::ofstream(f) << sql;
    std::filesystem::permissions(f, std::filesystem::perms::all);
    const int rc = std::system(fmt::format("psql -q -v ON_ERROR_STOP=1 -h 127.0.0.1 -p {} -U postgres -d {} -f {} "
                                           "> {}/psql.log 2>&1",
                                           port_, dbname, f.string(), dir_.string())
                                   .c_str());
    if (rc != 0) throw std::runtime_error(fmt::format("psql failed: {}", sql));
  }

 private:
  static int& counter() {
    static int n = 0;
    return n;
  }
  static std::string bin() { return "/usr/lib/postgresql/15/bin"; }
  std::string data() const { return (dir_ / "data").string(); }
  void sh(const std::string& cmd) const {
    const std::string line = as_.empty() ? cmd : as_ + "'" + cmd + "'";
    if (std::system(line.c_str()) != 0) throw std::runtime_error("failed: " + line);
  }
  static int free_port() {
    const int s = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a);
    socklen_t n = sizeof a;
    ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &n);
    ::close(s);
    return ntohs(a.sin_port);
  }

  std::filesystem::path dir_;
  int port_ = 0;
  std::string as_;
};

}  // namespace hilstand::test
