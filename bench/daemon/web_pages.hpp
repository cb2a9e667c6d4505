#pragma once
// What api_bench.cpp runs beside its timed clients for BM_StatusGetWithPages: an instrument
// at work (Workload) and web pages watching it (Pages), and the socket helpers both use.
// Header-only: api_bench.cpp is its one user.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <sys/un.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <deque>
#include <lidar/proto/framer.hpp>
#include <lidar/proto/message.hpp>
#include <lidar/proto/methods.hpp>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace lidar::bench {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using namespace std::chrono_literals;

inline std::string errno_text(const char* what) {
    return std::string(what) + ": " + std::strerror(errno);
}

// A connected Unix stream socket to `path`, or -1 (errno set).
inline int connect_unix(const std::string& path) {
    sockaddr_un address{};
    address.sun_family = AF_UNIX;
    if (path.size() >= sizeof address.sun_path) {
        errno = ENAMETOOLONG;
        return -1;
    }
    std::memcpy(address.sun_path, path.c_str(), path.size() + 1);
    const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd < 0) return -1;
    if (::connect(fd, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0) {
        const int saved = errno;
        ::close(fd);
        errno = saved;
        return -1;
    }
    return fd;
}

// A free TCP port on loopback (for the daemon's web listener).
inline int free_port() {
    const int s = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a);
    socklen_t len = sizeof a;
    ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &len);
    ::close(s);
    return ntohs(a.sin_port);
}

// An instrument at work while it is watched: homed, armed, then focus calibrations back to
// back (each step an acquisition: profile.acquired, operation.progress, state changes), over
// a Unix-socket session of its own on its own thread.
class Workload {
  public:
    explicit Workload(const std::string& socket) : socket_(socket) {
        thread_ = std::thread([this] { run(); });
    }
    ~Workload() {
        stop_ = true;
        thread_.join();
    }
    Workload(const Workload&) = delete;
    Workload& operator=(const Workload&) = delete;
    [[nodiscard]] int calibrations() const noexcept { return done_; }
    [[nodiscard]] std::string error() const { return error_; }

  private:
    void run() {
        try {
            const int fd = connect_unix(socket_);
            if (fd < 0) throw std::runtime_error(errno_text("connect"));
            timeval timeout{1, 0};
            ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
            lidar::proto::LineFramer framer(1 << 24);
            std::int64_t id = 1;
            // Sends a request; returns once a line containing `until` has arrived.
            const auto call = [&](const std::string& method, const std::string& until) {
                const std::string line = lidar::proto::request_line(id++, method, nullptr);
                if (::send(fd, line.data(), line.size(), MSG_NOSIGNAL) < 0)
                    throw std::runtime_error(errno_text("send"));
                std::array<char, 16384> buf{};
                while (!stop_) {
                    while (auto l = framer.next()) {
                        if (l->find(until) != std::string::npos) {
                            if (l->find("\"error\":{") != std::string::npos && until != "operation.done")
                                throw std::runtime_error(method + ": " + *l);
                            return;
                        }
                    }
                    const ssize_t n = ::recv(fd, buf.data(), buf.size(), 0);
                    if (n == 0) throw std::runtime_error("the daemon closed the workload session");
                    if (n > 0) framer.append(std::string_view(buf.data(), static_cast<std::size_t>(n)));
                }
            };
            call("stage.home", "stage.move_done");
            call("laser.arm", "\"result\"");
            while (!stop_) {
                call("focus.calibrate", "operation.done");
                ++done_;
            }
            ::close(fd);
        } catch (const std::exception& e) {
            error_ = e.what();
        }
    }

    std::string socket_;
    std::thread thread_;
    std::atomic<bool> stop_{false};
    std::atomic<int> done_{0};
    std::string error_;
};

// `count` web pages, each as the page in web/src/app.js behaves (docs/WEB.md, "What the page
// asks of the daemon"): a WebSocket subscribed to every notification and to the pushed data
// (status.data, profile.data, focus.scan); on connecting the status, history, monitor,
// latest profile, last scan and capture efficiency; then, as the daemon pushes everything
// else, only the capture efficiency after a calibration.
// All of them on one thread (Boost.Beast, asynchronous), beside the timed clients.
class Pages {
  public:
    Pages(int port, int count) {
        for (int i = 0; i < count; ++i) pages_.push_back(std::make_shared<Page>(io_, port, *this));
        for (auto& p : pages_) p->start();
        thread_ = std::thread([this] { io_.run(); });
    }
    ~Pages() {
        asio::post(io_, [this] {
            for (auto& p : pages_) p->stop();
        });
        work_.reset();
        thread_.join();
    }
    Pages(const Pages&) = delete;
    Pages& operator=(const Pages&) = delete;
    // Messages and bytes the pages have received; connected pages; the first error.
    [[nodiscard]] std::uint64_t messages() const noexcept { return messages_; }
    [[nodiscard]] std::uint64_t bytes() const noexcept { return bytes_; }
    [[nodiscard]] int connected() const noexcept { return connected_; }
    [[nodiscard]] std::string error() const {
        std::lock_guard lock(mutex_);
        return error_;
    }

  private:
    class Page : public std::enable_shared_from_this<Page> {
      public:
        Page(asio::io_context& io, int port, Pages& owner)
            : ws_(io), timer_(io), port_(port), owner_(owner) {}
        void start() {
            auto self = shared_from_this();
            const tcp::endpoint ep(asio::ip::make_address("127.0.0.1"),
                                   static_cast<unsigned short>(port_));
            ws_.next_layer().async_connect(ep, [self](beast::error_code ec) {
                if (ec) return self->fail("connect", ec);
                self->ws_.async_handshake("127.0.0.1:" + std::to_string(self->port_), "/api",
                                          [self](beast::error_code hec) {
                                              if (hec) return self->fail("handshake", hec);
                                              ++self->owner_.connected_;
                                              self->on_open();
                                          });
            });
        }
        void stop() {
            stopped_ = true;
            timer_.cancel();
            beast::error_code ec;
            beast::get_lowest_layer(ws_).close(ec);
        }

      private:
        void on_open() {
            // As the page: every notification but operation.progress and profile.acquired
            // (status.data and profile.data carry them), and the data sent only by name.
            std::string names = "{\"events\":[";
            for (const auto& n : lidar::proto::kNotifications) {
                if (n.name == "operation.progress" || n.name == "profile.acquired") continue;
                if (names.back() != '[') names += ",";
                names += "\"" + std::string(n.name) + "\"";
            }
            send("events.subscribe", names + "]}");
            send("status.get", "{}");
            send("focus.history", "{\"limit\":50}");
            send("monitor.get", "{}");
            send("profile.latest", "{}");
            send("focus.last_scan", "{}");
            send("model.efficiency", efficiency_params());
            read();
            tick();
        }
        static std::string efficiency_params() {
            std::string z = "{\"z_m\":[";
            for (int i = 0; i < 200; ++i) {
                if (i) z += ",";
                z += std::to_string(10.0 * std::pow(2000.0, i / 199.0));
            }
            return z + "]}";
        }
        void tick() {
            timer_.expires_after(1s);
            auto self = shared_from_this();
            timer_.async_wait([self](beast::error_code ec) {
                if (ec || self->stopped_) return;
                // The page's once-a-second rule: the status, the profiles and the
                // calibration's record and scan come pushed (status.data, profile.data,
                // operation.done, focus.scan); after a calibration it asks for the capture
                // efficiency at the new offset.
                if (self->want_calibration_) self->send("model.efficiency", efficiency_params());
                self->want_calibration_ = false;
                self->tick();
            });
        }
        void send(const std::string& method, const std::string& params) {
            outbox_.push_back("{\"jsonrpc\":\"2.0\",\"id\":" + std::to_string(next_id_++) +
                              ",\"method\":\"" + method + "\",\"params\":" + params + "}");
            if (!writing_) write_next();
        }
        void write_next() {
            if (outbox_.empty() || stopped_) {
                writing_ = false;
                return;
            }
            writing_ = true;
            auto self = shared_from_this();
            ws_.async_write(asio::buffer(outbox_.front()), [self](beast::error_code ec, std::size_t) {
                if (ec) return self->fail("write", ec);
                self->outbox_.pop_front();
                self->write_next();
            });
        }
        void read() {
            auto self = shared_from_this();
            ws_.async_read(buffer_, [self](beast::error_code ec, std::size_t n) {
                if (ec) return self->fail("read", ec);
                ++self->owner_.messages_;
                self->owner_.bytes_ += n;
                const std::string text = beast::buffers_to_string(self->buffer_.data());
                self->buffer_.consume(self->buffer_.size());
                // A notification's name is all the page needs to decide what to re-read.
                const auto method = text.find("\"method\":\"");
                if (method != std::string::npos) {
                    const std::string name = text.substr(method + 10, text.find('"', method + 10) - method - 10);
                    if (name == "operation.done" && text.find("\"kind\":\"calibrate\"") != std::string::npos)
                        self->want_calibration_ = true;
                }
                self->read();
            });
        }
        void fail(const char* what, beast::error_code ec) {
            if (stopped_) return;
            std::lock_guard lock(owner_.mutex_);
            if (owner_.error_.empty()) owner_.error_ = std::string("page: ") + what + ": " + ec.message();
        }

        websocket::stream<tcp::socket> ws_;
        asio::steady_timer timer_;
        int port_;
        Pages& owner_;
        beast::flat_buffer buffer_;
        std::deque<std::string> outbox_;
        bool writing_ = false;
        bool stopped_ = false;
        bool want_calibration_ = false;
        std::int64_t next_id_ = 1;
    };

    asio::io_context io_;
    std::optional<asio::executor_work_guard<asio::io_context::executor_type>> work_{
        asio::make_work_guard(io_)};
    std::vector<std::shared_ptr<Page>> pages_;
    std::thread thread_;
    std::atomic<std::uint64_t> messages_{0};
    std::atomic<std::uint64_t> bytes_{0};
    std::atomic<int> connected_{0};
    mutable std::mutex mutex_;
    std::string error_;
};

}  // namespace lidar::bench
