// The pure parts of the server: request targets, run ids, listen addresses, tokens.

#include <gtest/gtest.h>

#include <set>

#include "web/listen_address.h"
#include "web/request_target.h"
#include "web/token.h"

namespace hilstand::web {
namespace {

TEST(RequestTarget, SplitsThePathAndDecodesTheQuery) {
  std::string error;
  const auto t = parse_target("/events?run=12&token=ab%2Fc+d&run=13&flag", error);
  ASSERT_TRUE(t) << error;
  EXPECT_EQ(t->path, "/events");
  EXPECT_EQ(*t->param("run"), "12");  // the first of a repeated name
  EXPECT_EQ(*t->param("token"), "ab/c d");
  EXPECT_EQ(*t->param("flag"), "");
  EXPECT_EQ(t->param("other"), nullptr);
  EXPECT_FALSE(parse_target("events", error));
  EXPECT_FALSE(parse_target("/x?a=%zz", error));
  EXPECT_FALSE(parse_target("/x?a=%4", error));
  EXPECT_FALSE(parse_target("/%", error));
}

TEST(RequestTarget, RunIdsAreWholeNumbersOnly) {
  EXPECT_EQ(parse_run_id("42"), 42);
  EXPECT_FALSE(parse_run_id(""));
  EXPECT_FALSE(parse_run_id("-1"));
  EXPECT_FALSE(parse_run_id("+1"));
  EXPECT_FALSE(parse_run_id("4x"));
  EXPECT_FALSE(parse_run_id("99999999999999999999"));
}

TEST(ListenAddress, DefaultsToLoopbackAndSaysWhatIsWrong) {
  std::string error;
  auto a = parse_listen_address("8080", error);
  ASSERT_TRUE(a) << error;
  EXPECT_EQ(a->host, "127.0.0.1");
  EXPECT_EQ(a->port, 8080);
  EXPECT_TRUE(a->loopback());
  a = parse_listen_address("localhost:0", error);
  ASSERT_TRUE(a) << error;
  EXPECT_EQ(a->host, "127.0.0.1");
  a = parse_listen_address("[::1]:9000", error);
  ASSERT_TRUE(a) << error;
  EXPECT_EQ(a->host, "::1");
  EXPECT_TRUE(a->loopback());
  a = parse_listen_address("0.0.0.0:80", error);
  ASSERT_TRUE(a) << error;
  EXPECT_FALSE(a->loopback());
  a = parse_listen_address("127.0.0.2:80", error);
  ASSERT_TRUE(a);
  EXPECT_TRUE(a->loopback());
  for (const char* bad : {"", "x", "70000", "host.example:80", "::1:80", "[::1]", "127.0.0.1:", "1.2.3.4:-1"}) {
    error.clear();
    EXPECT_FALSE(parse_listen_address(bad, error)) << bad;
    EXPECT_NE(error.find("[HOST:]PORT"), std::string::npos) << bad << ": " << error;
  }
}

TEST(Token, IsRandomHexAndComparedWhole) {
  std::set<std::string> seen;
  for (int i = 0; i < 50; ++i) {
    const std::string t = make_token();
    EXPECT_EQ(t.size(), 32u);
    EXPECT_EQ(t.find_first_not_of("0123456789abcdef"), std::string::npos);
    seen.insert(t);
  }
  EXPECT_EQ(seen.size(), 50u);
  const std::string t = make_token();
  EXPECT_TRUE(token_matches(t, t));
  std::string other = t;
  other.back() = other.back() == 'a' ? 'b' : 'a';
  EXPECT_FALSE(token_matches(other, t));
  EXPECT_FALSE(token_matches(t.substr(0, 31), t));
  EXPECT_FALSE(token_matches(t + "0", t));
  EXPECT_FALSE(token_matches("", t));
  EXPECT_FALSE(token_matches("", ""));  // no token configured matches nothing
}

}  // namespace
}  // namespace hilstand::web
