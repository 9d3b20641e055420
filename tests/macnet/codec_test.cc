#include "macnet/codec.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <vector>

namespace hilstand::macnet {
namespace {

using ::testing::HasSubstr;

std::vector<Frame> drain(JsonFramer& f) {
  std::vector<Frame> out;
  for (;;) {
    Frame fr = f.next();
    if (fr.status == FrameStatus::kNeedMore) return out;
    out.push_back(std::move(fr));
  }
}

const char* kReq = R"({"jsonrpc":"2.0","method":"MacNet","params":{"FClass":4,"FNum":7,"Chan":3},"id":1987})";

TEST(RequestFramer, FindsRequestsWithNoDelimiterBackToBack) {
  RequestFramer f;
  f.feed(std::string(kReq) + kReq);
  auto frames = drain(f);
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[0].status, FrameStatus::kGood);
  EXPECT_EQ(frames[0].text, kReq);
  EXPECT_EQ(frames[1].text, kReq);
  EXPECT_EQ(f.buffered_bytes(), 0u);
}

TEST(RequestFramer, AcceptsPrettyPrintedJsonLikePymacnet) {
  const std::string pretty = Json::parse(kReq).dump(4);
  ASSERT_NE(pretty.find('\n'), std::string::npos);
  RequestFramer f;
  f.feed("\r\n  " + pretty + "\n" + pretty);
  auto frames = drain(f);
  ASSERT_EQ(frames.size(), 2u);
  auto parsed = parse_request(frames[1].text);
  ASSERT_TRUE(parsed.ok()) << parsed.error.message;
  EXPECT_EQ(parsed.value->params["Chan"], 3);
}

TEST(RequestFramer, IgnoresBracesAndEscapedQuotesInsideStrings) {
  const std::string tricky = R"({"jsonrpc":"2.0","method":"MacNet","params":{"TestName":"a}b{\"}}\\"},"id":1})";
  RequestFramer f;
  f.feed(tricky);
  auto frames = drain(f);
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(frames[0].text, tricky);
  auto parsed = parse_request(frames[0].text);
  ASSERT_TRUE(parsed.ok());
  EXPECT_EQ(parsed.value->params["TestName"], "a}b{\"}}\\");
}

TEST(RequestFramer, JoinsARequestSplitIntoSingleBytes) {
  RequestFramer f;
  std::vector<Frame> frames;
  for (char c : std::string(kReq)) {
    f.feed(std::string_view(&c, 1));
    for (auto& fr : drain(f)) frames.push_back(fr);
  }
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(frames[0].text, kReq);
}

TEST(RequestFramer, TruncatedRequestWaitsForMore) {
  RequestFramer f;
  const std::string req(kReq);
  f.feed(req.substr(0, req.size() - 1));
  EXPECT_TRUE(drain(f).empty());
  f.feed("}");
  auto frames = drain(f);
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(frames[0].text, req);
}

TEST(RequestFramer, ReportsGarbageOnceAndResynchronisesOnNextBrace) {
  RequestFramer f;
  f.feed(std::string("hello\x01\xff") + kReq);
  auto frames = drain(f);
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[0].status, FrameStatus::kBad);
  EXPECT_THAT(frames[0].error, HasSubstr("7 byte(s)"));
  EXPECT_EQ(frames[1].status, FrameStatus::kGood);
  EXPECT_EQ(frames[1].text, kReq);
}

TEST(RequestFramer, StrayClosingBraceIsGarbage) {
  RequestFramer f;
  f.feed(std::string("}") + kReq);
  auto frames = drain(f);
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[0].status, FrameStatus::kBad);
  EXPECT_EQ(frames[1].text, kReq);
}

TEST(RequestFramer, OversizedRequestIsDroppedAndTheNextOneStillFramed) {
  RequestFramer f(128);
  const std::string big = R"({"jsonrpc":"2.0","params":{"x":")" + std::string(500, 'a') + R"("},"id":1})";
  // Arrives in pieces, so the limit is hit before the object ends.
  f.feed(big.substr(0, 200));
  auto first = drain(f);
  ASSERT_EQ(first.size(), 1u);
  EXPECT_EQ(first[0].status, FrameStatus::kBad);
  EXPECT_THAT(first[0].error, HasSubstr("longer than 128 bytes"));
  EXPECT_LE(f.buffered_bytes(), 128u);  // memory stays bounded
  f.feed(big.substr(200) + kReq);
  auto rest = drain(f);
  ASSERT_EQ(rest.size(), 1u);
  EXPECT_EQ(rest[0].status, FrameStatus::kGood);
  EXPECT_EQ(rest[0].text, kReq);
}

TEST(RequestFramer, OversizedRequestArrivingWholeIsRefused) {
  RequestFramer f(64);
  f.feed(R"({"x":")" + std::string(100, 'b') + R"("})");
  auto frames = drain(f);
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(frames[0].status, FrameStatus::kBad);
}

TEST(RequestFramer, DeepNestingIsRefused) {
  RequestFramer f;
  f.feed(std::string(100, '[').insert(0, "{\"a\":") + std::string(100, ']') + "}" + kReq);
  auto frames = drain(f);
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[0].status, FrameStatus::kBad);
  EXPECT_THAT(frames[0].error, HasSubstr("nested deeper"));
  EXPECT_EQ(frames[1].text, kReq);
}

TEST(ReplyFramer, SplitsRepliesAcrossSplitAndMergedReadsWhereverTheCrLfIsCut) {
  const std::string a = encode_result(1, {{"FClass", 1}, {"FNum", 2}});
  const std::string b = encode_result(2, {{"FClass", 4}, {"FNum", 7}});
  ASSERT_EQ(a.substr(a.size() - 2), "\r\n");
  ReplyFramer f;
  const std::string stream = a + b;
  f.feed(stream.substr(0, a.size() - 3));  // the closing brace not yet here
  EXPECT_TRUE(drain(f).empty());
  f.feed(stream.substr(a.size() - 3, 2));  // the brace and \r: the reply is whole
  auto first = drain(f);
  ASSERT_EQ(first.size(), 1u);
  EXPECT_EQ(first[0].text, a.substr(0, a.size() - 2));
  f.feed(stream.substr(a.size() - 1));  // \n, then the second reply
  auto rest = drain(f);
  ASSERT_EQ(rest.size(), 1u);
  EXPECT_EQ(parse_reply(rest[0].text).value->id, 2);
  EXPECT_EQ(f.buffered_bytes(), 0u);
}

TEST(ReplyFramer, AcceptsBareLineFeedAndSkipsBlankLines) {
  ReplyFramer f;
  f.feed("\r\n\n{\"jsonrpc\":\"2.0\",\"result\":{},\"id\":5}\n");
  auto frames = drain(f);
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(parse_reply(frames[0].text).value->id, 5);
}

TEST(ReplyFramer, OversizedReplyIsReportedOnceThenFramingRecovers) {
  ReplyFramer f(64);
  const std::string big = R"({"jsonrpc":"2.0","result":{"x":")" + std::string(100, 'z') + R"("},"id":1})" + "\r\n";
  f.feed(big.substr(0, 80));
  auto first = drain(f);
  ASSERT_EQ(first.size(), 1u);
  EXPECT_EQ(first[0].status, FrameStatus::kBad);
  EXPECT_THAT(first[0].error, HasSubstr("reply longer than 64 bytes"));
  EXPECT_LE(f.buffered_bytes(), 64u);
  f.feed(big.substr(80) + encode_result(9, Json::object()));
  auto rest = drain(f);
  ASSERT_EQ(rest.size(), 1u);
  EXPECT_EQ(rest[0].status, FrameStatus::kGood);
  EXPECT_EQ(parse_reply(rest[0].text).value->id, 9);
}

// A server that pretty-prints: the reply spans lines, "\r\n" ends only the whole reply.
const char* kPrettyReply =
    "{\n  \"id\": 1987,\n  \"result\": {\n    \"Voltage\": 41,\n    \"Note\": \"a } and a { and \\\"}\\\" in a "
    "string\",\n    \"Reserved\": [1, [2.5, {\"x\": null}]],\n    \"Chan\": 0,\n    \"FNum\": 7.0,\n    \"FClass\": "
    "4.0\n  },\n  \"jsonrpc\": \"2.0\"\n}\r\n";

TEST(ReplyFramer, TakesAReplyPrettyPrintedOverSeveralLinesWhole) {
  ReplyFramer f;
  f.feed(std::string(kPrettyReply) + kPrettyReply);
  auto frames = drain(f);
  ASSERT_EQ(frames.size(), 2u);
  for (const auto& fr : frames) {
    ASSERT_EQ(fr.status, FrameStatus::kGood) << fr.error;
    auto parsed = parse_reply(fr.text);
    ASSERT_TRUE(parsed.ok()) << parsed.error.message;
    EXPECT_EQ(parsed.value->id, 1987);
    EXPECT_EQ((*parsed.value->result)["Voltage"], 41);
    EXPECT_EQ((*parsed.value->result)["Note"], "a } and a { and \"}\" in a string");
  }
  EXPECT_EQ(f.buffered_bytes(), 0u);
}

TEST(ReplyFramer, JoinsAPrettyPrintedReplyArrivingOneByteAtATime) {
  ReplyFramer f;
  std::vector<Frame> frames;
  for (char c : std::string(kPrettyReply)) {
    f.feed(std::string_view(&c, 1));
    for (auto& fr : drain(f)) frames.push_back(fr);
  }
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(frames[0].status, FrameStatus::kGood);
  EXPECT_TRUE(parse_reply(frames[0].text).ok());
}

TEST(ReplyFramer, ALineEndInsideAReplyIsNotItsEnd) {
  // Cut after its first line, the reply is incomplete, not a bad frame.
  ReplyFramer f;
  const std::string pretty(kPrettyReply);
  f.feed(pretty.substr(0, pretty.find('\n') + 1));
  EXPECT_TRUE(drain(f).empty());
  f.feed(pretty.substr(pretty.find('\n') + 1));
  auto frames = drain(f);
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(frames[0].status, FrameStatus::kGood);
}

TEST(ReplyFramer, GarbageLineBeforeAReplyIsReportedOnce) {
  ReplyFramer f;
  f.feed(std::string("\x01garbage\r\n") + kPrettyReply);
  auto frames = drain(f);
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[0].status, FrameStatus::kBad);
  EXPECT_THAT(frames[0].error, HasSubstr("garbage before a reply"));
  EXPECT_EQ(frames[1].status, FrameStatus::kGood);
}

TEST(ReplyFramer, GarbageWithABraceAndAnUnclosedStringDoesNotSwallowTheReply) {
  // A '{' in the garbage opens no message: the line end inside its unclosed
  // string, or a letter no JSON has, is where the garbage is known.
  for (const std::string& garbage : {std::string("\x01\xfe}{garbage\"\xff\r\n"), std::string("{garbage\r\n")}) {
    ReplyFramer f;
    f.feed(garbage + kPrettyReply);
    auto frames = drain(f);
    ASSERT_EQ(frames.size(), 2u) << garbage;
    EXPECT_EQ(frames[0].status, FrameStatus::kBad);
    EXPECT_THAT(frames[0].error, HasSubstr("garbage before a reply"));
    ASSERT_EQ(frames[1].status, FrameStatus::kGood);
    EXPECT_EQ(parse_reply(frames[1].text).value->id, 1987);
  }
}

TEST(ReplyFramer, ClearForgetsAHalfReceivedReply) {
  ReplyFramer f;
  f.feed("{\"jsonrpc\":\"2.0\",\"result\":{\"a\":\"x}");  // cut inside a string
  EXPECT_TRUE(drain(f).empty());
  f.clear();  // the link was closed and reopened
  f.feed(encode_result(3, Json::object()));
  auto frames = drain(f);
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(parse_reply(frames[0].text).value->id, 3);
}

TEST(Codec, IntegerValueTakesWholeFloatsAndRefusesTheRest) {
  EXPECT_EQ(integer_value(Json(2)), 2);
  EXPECT_EQ(integer_value(Json(2.0)), 2);
  EXPECT_EQ(integer_value(Json(-3.0)), -3);
  EXPECT_EQ(integer_value(Json(2.5)), std::nullopt);
  EXPECT_EQ(integer_value(Json("2")), std::nullopt);
  EXPECT_EQ(integer_value(Json(nullptr)), std::nullopt);
  EXPECT_EQ(integer_value(Json(1e300)), std::nullopt);
}

TEST(Codec, AReplyIdWrittenAsAWholeFloatIsThatInteger) {
  auto parsed = parse_reply(R"({"id":7.0,"result":{},"jsonrpc":"2.0"})");
  ASSERT_TRUE(parsed.ok()) << parsed.error.message;
  EXPECT_TRUE(parsed.value->id.is_number_integer());
  EXPECT_EQ(parsed.value->id, 7);
  EXPECT_FALSE(parse_reply(R"({"id":7.5,"result":{},"jsonrpc":"2.0"})").ok());
  auto error = parse_reply(R"({"jsonrpc":"2.0","error":{"message":"Invalid FClass","code":-32602.0},"id":4})");
  ASSERT_TRUE(error.ok()) << error.error.message;
  EXPECT_EQ(error.value->error->code, rpc_code::kInvalidParams);
}

TEST(Codec, RequestRoundTrip) {
  Request r{42, "MacNet", macnet_params(6, 8, 0, {{"Current", 1.5}, {"ChMode", "D"}})};
  const std::string wire = encode_request(r);
  EXPECT_EQ(wire.find('\n'), std::string::npos);
  auto parsed = parse_request(wire);
  ASSERT_TRUE(parsed.ok());
  EXPECT_EQ(parsed.value->id, 42);
  EXPECT_EQ(parsed.value->method, "MacNet");
  EXPECT_DOUBLE_EQ(parsed.value->params["Current"].get<double>(), 1.5);
  auto fn = parse_function(parsed.value->params);
  ASSERT_TRUE(fn.ok());
  EXPECT_EQ(fn.value->fclass, 6);
  EXPECT_EQ(fn.value->fnum, 8);
  EXPECT_EQ(fn.value->chan, 0);
}

TEST(Codec, JsonRpcErrorRoundTrip) {
  const std::string wire = encode_error(7, {rpc_code::kInvalidParams, "Invalid FClass", {{"FClass", 99}}});
  auto parsed = parse_reply(wire.substr(0, wire.size() - 2));
  ASSERT_TRUE(parsed.ok());
  ASSERT_TRUE(parsed.value->error.has_value());
  EXPECT_FALSE(parsed.value->result.has_value());
  EXPECT_EQ(parsed.value->error->code, rpc_code::kInvalidParams);
  EXPECT_EQ(parsed.value->error->message, "Invalid FClass");
  EXPECT_EQ(parsed.value->error->data["FClass"], 99);
}

TEST(Codec, ParseErrorOnBadJsonAndIdRecoveredWhenPossible) {
  auto bad = parse_request(R"({"jsonrpc":"2.0","method":"MacNet" "id":1})");  // missing comma, as in the manual
  EXPECT_FALSE(bad.ok());
  EXPECT_EQ(bad.error.code, rpc_code::kParseError);
  auto no_method = parse_request(R"({"jsonrpc":"2.0","id":12})");
  EXPECT_FALSE(no_method.ok());
  EXPECT_EQ(no_method.error.code, rpc_code::kInvalidRequest);
  EXPECT_EQ(no_method.id, 12);
  auto wrong_version = parse_request(R"({"jsonrpc":"1.0","method":"MacNet","id":3})");
  EXPECT_FALSE(wrong_version.ok());
  EXPECT_THAT(wrong_version.error.message, HasSubstr("2.0"));
}

TEST(Codec, ParseFunctionNamesTheMissingKey) {
  auto missing = parse_function(Json{{"FClass", 4}});
  EXPECT_FALSE(missing.ok());
  EXPECT_THAT(missing.error.message, HasSubstr("FNum"));
  auto wrong = parse_function(Json{{"FClass", "4"}, {"FNum", 7}});
  EXPECT_THAT(wrong.error.message, HasSubstr("FClass"));
}

TEST(Codec, RejectsRepliesWithoutIdOrWithBothResultAndError) {
  EXPECT_FALSE(parse_reply(R"({"jsonrpc":"2.0","result":{}})").ok());
  EXPECT_FALSE(parse_reply(R"({"jsonrpc":"2.0","result":{},"error":{"code":1,"message":"x"},"id":1})").ok());
  EXPECT_FALSE(parse_reply(R"({"jsonrpc":"2.0","error":"oops","id":1})").ok());
  EXPECT_FALSE(parse_reply("[1,2]").ok());
  EXPECT_FALSE(parse_reply("\xff\xfe garbage").ok());
}

TEST(Codec, EncodingInvalidUtf8DoesNotThrow) {
  Request r{1, "MacNet", {{"TestName", std::string("\xff\xfe")}}};
  EXPECT_NO_THROW(encode_request(r));
}

// NaN, infinities and overflowing numbers are marked outside strings only, so
// the reply parses and its reader can name the field; everything else is kept.
TEST(Codec, MarksNonFiniteNumbersOutsideStringsOnly) {
  EXPECT_EQ(mark_non_finite_numbers(R"({"a":1.5,"b":"NaN","c":true,"d":null,"e":1e-999})"), std::nullopt);
  const auto marked = mark_non_finite_numbers(R"({"v":NaN,"w":[1,-Infinity,1e999],"s":"x NaN \" inf","i":-inf})");
  ASSERT_TRUE(marked.has_value());
  const Json j = Json::parse(*marked);
  const std::string m(kNonFiniteMarker);
  EXPECT_EQ(j["v"], m + "NaN");
  EXPECT_EQ(j["w"][0], 1);
  EXPECT_EQ(j["w"][1], m + "-Infinity");
  EXPECT_EQ(j["w"][2], m + "1e999");
  EXPECT_EQ(j["s"], "x NaN \" inf");
  EXPECT_EQ(j["i"], m + "-inf");
  // A whole reply: it did not parse before marking, and does after.
  const std::string reply = R"({"jsonrpc":"2.0","result":{"Voltage":NaN},"id":7})";
  EXPECT_FALSE(parse_reply(reply).ok());
  const auto parsed = parse_reply(*mark_non_finite_numbers(reply));
  ASSERT_TRUE(parsed.ok());
  EXPECT_EQ(parsed.id, 7);
}

}  // namespace
}  // namespace hilstand::macnet
