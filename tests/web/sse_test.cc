// The event-stream frames the server writes and the parser the tests read them with.

#include <gtest/gtest.h>

#include "web/sse.h"

namespace hilstand::web {
namespace {

TEST(SseFrame, NamesTheEventAndGivesEachLineOfDataItsOwnField) {
  EXPECT_EQ(sse_frame("rows", "{\"a\":1}"), "event: rows\ndata: {\"a\":1}\n\n");
  EXPECT_EQ(sse_frame("x", "one\ntwo\r\nthree\rfour"), "event: x\ndata: one\ndata: two\ndata: three\ndata: four\n\n");
  EXPECT_EQ(sse_frame("x", ""), "event: x\ndata: \n\n");
  EXPECT_THROW(sse_frame("two\nlines", "d"), std::invalid_argument);
  EXPECT_THROW(sse_frame("a:b", "d"), std::invalid_argument);
  EXPECT_THROW(sse_frame("", "d"), std::invalid_argument);
  EXPECT_EQ(sse_comment("keep\nalive"), ": keep alive\n\n");
}

TEST(SseParser, ReadsFramesSplitAnywhereWithAnyLineEnd) {
  const std::string stream = sse_frame("overview", "{\"runs\":[]}") + sse_comment("keep-alive") + "retry: 2000\n\n" +
                             "event: rows\r\ndata: a\r\ndata:b\r\n\r\n" + "data: plain\r\r" + sse_frame("x", "1\n2");
  // Byte by byte, as a slow network may deliver it.
  SseParser p;
  std::vector<SseEvent> got;
  for (char c : stream) {
    for (auto& e : p.feed(std::string(1, c))) got.push_back(e);
  }
  ASSERT_EQ(got.size(), 4u);
  EXPECT_EQ(got[0].name, "overview");
  EXPECT_EQ(got[0].data, "{\"runs\":[]}");
  EXPECT_EQ(got[1].name, "rows");
  EXPECT_EQ(got[1].data, "a\nb");
  EXPECT_EQ(got[2].name, "message");
  EXPECT_EQ(got[2].data, "plain");
  EXPECT_EQ(got[3].data, "1\n2");
  // All at once: the same events.
  SseParser q;
  const auto all = q.feed(stream);
  ASSERT_EQ(all.size(), got.size());
  for (std::size_t k = 0; k < all.size(); ++k) EXPECT_EQ(all[k].data, got[k].data);
}

TEST(SseParser, AnEventIsNotDispatchedBeforeItsBlankLine) {
  SseParser p;
  EXPECT_TRUE(p.feed("event: rows\ndata: {}\n").empty());
  EXPECT_EQ(p.feed("\n").size(), 1u);
}

}  // namespace
}  // namespace hilstand::web
