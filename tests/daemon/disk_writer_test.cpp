// DiskWriter: writes land in order, a failed one is reported once and retried until it
// lands, a newer write under the same key supersedes a waiting one, and join() gives each
// waiting write one last try and says what is still not on disk.
#include "disk_writer.hpp"

#include <gtest/gtest.h>

#include <boost/asio/io_context.hpp>
#include <chrono>
#include <stdexcept>
#include <string>
#include <vector>

namespace lidar::daemon {
namespace {

using namespace std::chrono_literals;

struct Events {
    std::vector<std::string> failed;
    std::vector<std::string> written;
    DiskWriter::Listener listener() {
        return [this](DiskWriter::EventKind k, const std::string& what, const std::string&) {
            (k == DiskWriter::EventKind::failed ? failed : written).push_back(what);
        };
    }
};

// Runs the loop until `done` holds or `limit` passes.
template <class Done>
bool run_until(boost::asio::io_context& io, Done done, std::chrono::milliseconds limit = 10s) {
    const auto until = std::chrono::steady_clock::now() + limit;
    while (!done() && std::chrono::steady_clock::now() < until) {
        io.restart();
        io.run_for(20ms);
    }
    return done();
}

DiskWriter::Job job(std::string what, std::string key, std::function<void()> write,
                    std::function<void(DiskWriter::Outcome)> then = {}) {
    DiskWriter::Job j;
    j.what = std::move(what);
    j.key = std::move(key);
    j.bytes = 100;
    j.write = std::move(write);
    j.then = std::move(then);
    return j;
}

TEST(DiskWriter, AFailedWriteIsReportedOnceAndRetriedUntilItLands) {
    boost::asio::io_context io;
    DiskWriter w(io);
    Events events;
    w.set_listener(events.listener());
    int attempts = 0;
    std::vector<DiskWriter::Outcome> outcomes;
    w.submit(job("record", "", [&] {
        if (++attempts < 3) throw std::runtime_error("No space left on device");
    }, [&](DiskWriter::Outcome o) { outcomes.push_back(o); }));
    ASSERT_TRUE(run_until(io, [&] { return !events.written.empty(); }));
    EXPECT_EQ(attempts, 3);
    ASSERT_EQ(outcomes.size(), 1U);  // the first outcome only
    ASSERT_TRUE(outcomes[0].has_value());
    EXPECT_NE(outcomes[0]->find("No space"), std::string::npos);
    EXPECT_EQ(events.failed, std::vector<std::string>{"record"});
    EXPECT_EQ(events.written, std::vector<std::string>{"record"});
    EXPECT_EQ(w.waiting_for_retry(), 0U);
    EXPECT_TRUE(w.last_error().empty());
}

TEST(DiskWriter, WritesLandInTheOrderTheyCame) {
    boost::asio::io_context io;
    DiskWriter w(io);
    std::vector<int> order;
    std::vector<int> then_order;
    for (int i = 0; i < 20; ++i)
        w.submit(job("w" + std::to_string(i), "", [&order, i] { order.push_back(i); },
                     [&then_order, i](DiskWriter::Outcome o) {
                         EXPECT_FALSE(o.has_value());
                         then_order.push_back(i);
                     }));
    EXPECT_EQ(w.pending(), 20U);
    ASSERT_TRUE(run_until(io, [&] { return then_order.size() == 20; }));
    for (int i = 0; i < 20; ++i) {
        EXPECT_EQ(order[static_cast<std::size_t>(i)], i);
        EXPECT_EQ(then_order[static_cast<std::size_t>(i)], i);
    }
    EXPECT_EQ(w.pending(), 0U);
}

TEST(DiskWriter, ANewerWriteUnderTheSameKeySupersedesAWaitingOne) {
    boost::asio::io_context io;
    DiskWriter w(io);
    Events events;
    w.set_listener(events.listener());
    w.inject(0.0, true);  // a full disk
    std::string on_disk;
    bool a_done = false, b_done = false;
    w.submit(job("reference A", "stage.json", [&] { on_disk = "A"; },
                 [&](DiskWriter::Outcome o) { a_done = o.has_value(); }));
    ASSERT_TRUE(run_until(io, [&] { return a_done; }));
    EXPECT_EQ(w.waiting_for_retry(), 1U);
    w.submit(job("reference B", "stage.json", [&] { on_disk = "B"; },
                 [&](DiskWriter::Outcome o) { b_done = o.has_value(); }));
    ASSERT_TRUE(run_until(io, [&] { return b_done; }));
    EXPECT_EQ(w.waiting(), std::vector<std::string>{"reference B"});
    w.inject(0.0, false);
    ASSERT_TRUE(run_until(io, [&] { return events.written.size() == 2; }));
    EXPECT_EQ(on_disk, "B");
    EXPECT_EQ(events.written, (std::vector<std::string>{"reference B", "reference A"}));
    EXPECT_EQ(w.waiting_for_retry(), 0U);
}

TEST(DiskWriter, JoinTriesEachWaitingWriteOnceMoreAndSaysWhatIsLeft) {
    boost::asio::io_context io;
    DiskWriter w(io);
    int good_attempts = 0;
    bool failed_once = false;
    w.submit(job("comes good", "", [&] {
        if (++good_attempts == 1) throw std::runtime_error("EIO");
    }, [&](DiskWriter::Outcome o) { failed_once = o.has_value(); }));
    w.submit(job("never", "", [] { throw std::runtime_error("EIO"); }));
    ASSERT_TRUE(run_until(io, [&] { return failed_once && w.pending() == 0; }));
    EXPECT_EQ(w.join(), std::vector<std::string>{"never"});
    EXPECT_EQ(good_attempts, 2);
}

TEST(DiskWriter, WaitingBytesAreBounded) {
    boost::asio::io_context io;
    DiskWriter w(io);
    w.inject(0.0, true);
    auto big = job("big", "", [] {});
    big.bytes = DiskWriter::max_waiting_bytes - 10;
    bool done = false;
    big.then = [&](DiskWriter::Outcome) { done = true; };
    EXPECT_TRUE(w.can_accept(1000));
    w.submit(std::move(big));
    ASSERT_TRUE(run_until(io, [&] { return done; }));
    EXPECT_FALSE(w.can_accept(1000));
    EXPECT_TRUE(w.can_accept(10));
}

}  // namespace
}  // namespace lidar::daemon
