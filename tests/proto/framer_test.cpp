// LineFramer: lines split across chunks, several per chunk, and lines that grow too long.
#include <gtest/gtest.h>

#include <lidar/proto/framer.hpp>
#include <string>
#include <string_view>
#include <vector>

namespace lidar::proto {
namespace {

std::vector<std::string> drain(LineFramer& f) {
    std::vector<std::string> lines;
    while (auto l = f.next()) lines.push_back(*l);
    return lines;
}

TEST(Framer, LineSplitAcrossChunks) {
    LineFramer f;
    f.append("{\"jsonrpc\":");
    EXPECT_TRUE(drain(f).empty());
    f.append("\"2.0\"");
    EXPECT_TRUE(drain(f).empty());
    f.append("}\n{\"a\"");
    EXPECT_EQ(drain(f), std::vector<std::string>{"{\"jsonrpc\":\"2.0\"}"});
    f.append(":1}\n");
    EXPECT_EQ(drain(f), std::vector<std::string>{"{\"a\":1}"});
    EXPECT_EQ(f.pending_bytes(), 0U);
}

TEST(Framer, SeveralLinesInOneChunkCarriageReturnsAndEmptyLines) {
    LineFramer f;
    f.append("one\ntwo\r\n\n\r\nthree\nfour");
    EXPECT_EQ(drain(f), (std::vector<std::string>{"one", "two", "three"}));
    EXPECT_EQ(f.pending_bytes(), 4U);
    f.append("\n");
    EXPECT_EQ(drain(f), std::vector<std::string>{"four"});
}

TEST(Framer, ViewsGiveTheSameLinesWithoutCopies) {
    LineFramer f(16);
    f.append("one\ntwo\r\n\n\r\nthr");
    std::vector<std::string> lines;
    while (auto l = f.next_view()) lines.emplace_back(*l);
    EXPECT_EQ(lines, (std::vector<std::string>{"one", "two"}));
    f.append("ee\n0123456789abcdef\n");
    auto three = f.next_view();
    ASSERT_TRUE(three);
    EXPECT_EQ(*three, "three");
    auto longest = f.next_view();
    ASSERT_TRUE(longest);
    EXPECT_EQ(*longest, "0123456789abcdef");
    EXPECT_FALSE(f.next_view());
    f.append("0123456789abcdefg");
    EXPECT_FALSE(f.next_view());
    EXPECT_TRUE(f.oversized());
}

TEST(Framer, ByteAtATime) {
    LineFramer f(16);
    const std::string stream = "abc\ndefghij\nk\n";
    std::vector<std::string> lines;
    for (const char c : stream) {
        f.append(std::string_view(&c, 1));
        for (auto& l : drain(f)) lines.push_back(l);
    }
    EXPECT_EQ(lines, (std::vector<std::string>{"abc", "defghij", "k"}));
    EXPECT_FALSE(f.oversized());
}

TEST(Framer, LineOfExactlyTheMaximumIsAccepted) {
    LineFramer f(8);
    f.append("12345678");
    EXPECT_TRUE(drain(f).empty());
    EXPECT_FALSE(f.oversized()) << "8 bytes without newline yet: not over the maximum";
    f.append("\n");
    EXPECT_EQ(drain(f), std::vector<std::string>{"12345678"});
}

// Found by fuzzing (tests/fuzz/corpus/proto_message/regression-crlf-split): the lines of
// a stream must not depend on where its reads end.
TEST(Framer, LineOfExactlyTheMaximumIsAcceptedWhenItsCrAndLfArriveApart) {
    LineFramer f(8);
    f.append("12345678\r");
    EXPECT_TRUE(drain(f).empty());
    EXPECT_FALSE(f.oversized()) << "the CR may belong to the CR LF";
    f.append("\n");
    EXPECT_EQ(drain(f), std::vector<std::string>{"12345678"});

    LineFramer g(8);
    g.append("12345678\r");
    g.append("x");
    EXPECT_TRUE(drain(g).empty());
    EXPECT_TRUE(g.oversized()) << "the CR was part of a 10-byte line";

    // The fuzzer's input: "\r\r\n" is the 1-byte line "\r", in one read or in two.
    LineFramer h(1);
    std::vector<std::string> lines;
    for (const std::string_view read :
         {std::string_view("\0", 1), std::string_view("\n\r\r"), std::string_view("\n")}) {
        h.append(read);
        for (auto& l : drain(h)) lines.push_back(l);
    }
    EXPECT_EQ(lines, (std::vector<std::string>{std::string(1, '\0'), "\r"}));
    EXPECT_FALSE(h.oversized());
}

TEST(Framer, OversizedWithoutNewline) {
    LineFramer f(8);
    f.append("ok\n123456789");
    EXPECT_EQ(drain(f), std::vector<std::string>{"ok"}) << "lines before it still come out";
    EXPECT_TRUE(f.oversized());
    f.append("\nlater\n");
    EXPECT_TRUE(drain(f).empty()) << "nothing after an oversized line";
    EXPECT_TRUE(f.oversized());
}

TEST(Framer, OversizedLineWhoseNewlineArrivesInTheSameChunk) {
    LineFramer f(8);
    f.append("1234567890\nshort\n");
    EXPECT_TRUE(drain(f).empty());
    EXPECT_TRUE(f.oversized());
}

TEST(Framer, BufferDoesNotGrowWithReturnedLines) {
    LineFramer f(64);
    for (int i = 0; i < 10000; ++i) {
        f.append("{\"jsonrpc\":\"2.0\",\"method\":\"m\"}\n");
        EXPECT_EQ(drain(f).size(), 1U);
    }
    EXPECT_EQ(f.pending_bytes(), 0U);
    EXPECT_FALSE(f.oversized());
}

}  // namespace
}  // namespace lidar::proto
