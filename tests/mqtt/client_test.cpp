// lidar::mqtt::Client (client.hpp): what waits for an absent broker is bounded, and against a
// real Mosquitto the birth, a clean stop's last message and the last will arrive.
#include <gtest/gtest.h>

#include <boost/asio/io_context.hpp>
#include <lidar/mqtt/client.hpp>
#include <mosquitto_broker.hpp>

namespace {

using namespace std::chrono_literals;
using lidar::mqtt::Client;
using lidar::mqtt::ClientOptions;
using lidar::mqtt::Message;
using lidar::testing::MosquittoBroker;

// Runs `io` until `done` or `limit`.
template <typename F>
bool run_until(boost::asio::io_context& io, F done, std::chrono::milliseconds limit = 5s) {
    const auto until = std::chrono::steady_clock::now() + limit;
    while (!done() && std::chrono::steady_clock::now() < until) {
        io.restart();
        io.run_for(20ms);
    }
    return done();
}

TEST(MqttClient, WithoutABrokerEventsWaitInABoundedQueueAndStateIsNotKept) {
    boost::asio::io_context io;
    ClientOptions o;
    o.port = lidar::testing::free_port();  // nothing listens there
    o.queue_size = 3;
    o.client_id = "queue-test";
    Client c(io, o);
    c.start();
    for (int i = 0; i < 10; ++i) c.publish(Message{"t/event", std::to_string(i), false});
    c.publish(Message{"t/state", "x", true});  // the birth republishes state: not queued
    EXPECT_EQ(c.queued(), 3U);
    EXPECT_EQ(c.dropped(), 7U);
    EXPECT_TRUE(run_until(io, [&] { return !c.last_error().empty(); }));
    EXPECT_FALSE(c.connected());
    EXPECT_NE(c.last_error().find("refused"), std::string::npos) << c.last_error();
    c.stop();
    c.publish(Message{"t/event", "after stop", false});
    EXPECT_EQ(c.queued(), 3U);
}

TEST(MqttClient, AgainstMosquittoTheBirthTheQueueAndTheLastMessagesArrive) {
    if (!MosquittoBroker::available()) GTEST_SKIP() << MosquittoBroker::missing();
    MosquittoBroker broker;
    ASSERT_EQ(broker.start(), "");
    boost::asio::io_context io;
    std::vector<std::pair<std::string, std::string>> seen;
    ClientOptions so;
    so.port = broker.port();
    so.client_id = "observer";
    Client observer(io, so);
    observer.on_connect = [&] { observer.subscribe("dev/#", 1); };
    observer.on_message = [&](std::string t, std::string p) { seen.emplace_back(std::move(t), std::move(p)); };
    observer.start();
    ASSERT_TRUE(run_until(io, [&] { return observer.connected(); }));
    run_until(io, [] { return false; }, 200ms);  // SUBACK

    ClientOptions o;
    o.port = broker.port();
    o.client_id = "device";
    o.will = Message{"dev/$state", "lost", true};
    Client dev(io, o);
    int births = 0;
    dev.on_connect = [&] {
        ++births;
        dev.publish_now(Message{"dev/$state", "ready", true});
    };
    // Queued before the connection: sent after the birth, in order.
    dev.publish(Message{"dev/event", "1", false});
    dev.publish(Message{"dev/event", "2", false});
    dev.start();
    const auto has = [&](const std::string& t, const std::string& p) {
        for (const auto& [topic, payload] : seen)
            if (topic == t && payload == p) return true;
        return false;
    };
    ASSERT_TRUE(run_until(io, [&] { return has("dev/event", "2"); }));
    EXPECT_EQ(births, 1);
    EXPECT_EQ(dev.connections(), 1U);
    std::vector<std::string> order;
    for (const auto& [topic, payload] : seen) order.push_back(topic + "=" + payload);
    ASSERT_GE(order.size(), 3U);
    EXPECT_EQ(order[0], "dev/$state=ready");
    EXPECT_EQ(order[1], "dev/event=1");
    EXPECT_EQ(order[2], "dev/event=2");
    // Many at once (more than may be unacknowledged): all of them, in order.
    for (int i = 0; i < 500; ++i) dev.publish(Message{"dev/burst", std::to_string(i), false});
    ASSERT_TRUE(run_until(io, [&] { return has("dev/burst", "499"); }));
    int expected = 0;
    for (const auto& [topic, payload] : seen) {
        if (topic != "dev/burst") continue;
        EXPECT_EQ(payload, std::to_string(expected));
        ++expected;
    }
    EXPECT_EQ(expected, 500);
    EXPECT_EQ(dev.dropped(), 0U);
    // A clean stop: its last message, not the will.
    dev.stop(Message{"dev/$state", "disconnected", true});
    ASSERT_TRUE(run_until(io, [&] { return has("dev/$state", "disconnected"); }));
    run_until(io, [] { return false; }, 300ms);
    EXPECT_FALSE(has("dev/$state", "lost")) << broker.log();
}

}  // namespace
