#pragma once
// LicelDigitizer's private state and its I/O coroutines, shared by digitizer.cpp (open,
// acquire, close) and push.cpp (push mode). Included by those two files only: it pulls in
// Boost.Asio.
#include <lidar/drivers/licel/digitizer.hpp>

#include "licel/profile.hpp"
#include "licel/protocol.hpp"

// GCC's -Wnull-dereference fires inside Asio's scheduler after inlining (a null check of
// the io_context's implementation that the optimiser cannot see through); it is not a
// defect of this file, so it is silenced for this translation unit only.
#pragma GCC diagnostic ignored "-Wnull-dereference"
#include <atomic>
#include <boost/asio/co_spawn.hpp>
#include <boost/asio/connect.hpp>
#include <boost/asio/detached.hpp>
#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/read_until.hpp>
#include <boost/asio/redirect_error.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <boost/asio/write.hpp>
#include <cmath>
#include <cstdio>
#include <future>
#include <map>
#include <mutex>
#include <stdexcept>
#include <thread>

namespace lidar::drivers::licel {

namespace asio = boost::asio;
using asio::ip::tcp;
using boost::system::error_code;

// "licel 10.0.0.2:2055 TR0", or "... TR0+TR3" for several recorders.
inline std::string describe_source(const std::string& host, std::uint16_t port,
                                   const std::vector<unsigned>& recorders) {
    std::string s = "licel " + host + ":" + std::to_string(port) + " ";
    for (std::size_t i = 0; i < recorders.size(); ++i)
        s += (i > 0 ? "+TR" : "TR") + std::to_string(recorders[i]);
    return s;
}

inline std::string strip_terminator(std::string_view s) {
    return std::string(s.substr(0, s.size() >= 2 ? s.size() - 2 : 0));
}

struct LicelDigitizer::Impl {
    Impl(LicelSettings s, Post p)
        : settings(std::move(s)),
          post(std::move(p)),
          work(asio::make_work_guard(io)),
          socket(io),
          deadline(io),
          poll_timer(io),
          source(describe_source(settings.host, settings.port, recorders)),
          push_socket(io),
          push_deadline(io),
          thread([this] { io.run(); }) {}

    // ---- State shared with callers (guarded by mutex) ---------------------------------
    const LicelSettings settings;
    const Post post;
    mutable std::mutex mutex;
    DeviceState state = DeviceState::unconfigured;
    bool acquiring = false;
    std::uint64_t profiles = 0;
    std::optional<Error> fault;
    std::optional<LicelRecorderType> type;
    std::size_t clipped_bins = 0;
    OpenHandler open_done;         // set while an open() runs
    ProfileHandler acquire_done;   // set while an acquire() runs
    std::uint64_t generation = 0;  // advanced by close()
    std::atomic<bool> cancel_requested{false};

    // ---- I/O thread only ------------------------------------------------------------
    asio::io_context io;
    asio::executor_work_guard<asio::io_context::executor_type> work;
    tcp::socket socket;
    asio::steady_timer deadline;    // the timeout of the current read, write or connect
    asio::steady_timer poll_timer;  // the wait between STAT? polls
    std::uint64_t deadline_seq = 0;
    bool deadline_hit = false;
    std::string rx;  // bytes received and not yet consumed
    // The channels read and, per recorder they use (ascending), its bit widths (TRTYPE?).
    const std::vector<LicelChannel> channels = settings.effective_channels();
    const std::vector<unsigned> recorders = recorders_of(channels);
    std::map<unsigned, RecorderBits> bits;
    const std::string source;

    // ---- Push mode (push.cpp) -----------------------------------------------------------
    tcp::socket push_socket;
    asio::steady_timer push_deadline;  // the timeout of the push socket's connect and reads
    bool push_deadline_hit = false;
    std::uint64_t push_deadline_seq = 0;
    ProfileHandler push_frame;  // set while push mode runs (guarded by mutex)
    std::atomic<bool> push_stop{false};
    asio::awaitable<void> run_push(std::uint32_t shots, std::chrono::milliseconds frame_timeout,
                                   std::uint64_t gen);
    asio::awaitable<Error> do_push(std::uint32_t shots, std::chrono::milliseconds frame_timeout,
                                   std::uint64_t gen);
    void arm_push_deadline(std::chrono::milliseconds timeout);

    std::thread thread;  // last: starts once everything above exists

    // Any thread. Completes the pending open/acquire once; no lock held while posting.
    void complete_open(Status s) {
        OpenHandler h;
        {
            std::lock_guard lock(mutex);
            h = std::move(open_done);
            open_done = nullptr;
        }
        if (h) post([h = std::move(h), s = std::move(s)]() mutable { h(std::move(s)); });
    }
    void complete_acquire(Result<AcquiredProfile> r) {
        ProfileHandler h;
        {
            std::lock_guard lock(mutex);
            h = std::move(acquire_done);
            acquire_done = nullptr;
            acquiring = false;
            if (r.ok()) ++profiles;
        }
        if (h) post([h = std::move(h), r = std::move(r)]() mutable { h(std::move(r)); });
    }

    // Caller holds `mutex`. Why an acquisition or push mode of `shots` shots cannot start
    // now, or nothing.
    std::optional<Error> refuse_start(std::uint32_t shots,
                                      std::chrono::milliseconds timeout) const {
        if (open_done || acquire_done || push_frame)
            return make_error(errc::busy, source + ": another operation is running");
        if (state == DeviceState::error) {
            return make_error(errc::faulted, source + ": in its error state" +
                                                 (fault ? " (" + fault->message + ")" : "") +
                                                 "; open() again");
        }
        if (state != DeviceState::active) return make_error(errc::not_open, source + ": not open");
        if (shots < protocol::kMinShots || shots > protocol::kMaxShots) {
            return make_error(licel_errc::shots_out_of_range,
                              source + ": " + std::to_string(shots) +
                                  " shots requested; a recorder sums 2 .. 65534 shots");
        }
        if (timeout.count() <= 0)
            return make_error(errc::invalid_argument, source + ": timeout must be > 0 ms");
        return std::nullopt;
    }

    bool alive(std::uint64_t gen) {
        std::lock_guard lock(mutex);
        return gen == generation;
    }

    // I/O thread. A link-level failure: the link is dropped and the driver enters its error
    // state (until open()). Refusals of the controller (licel_category) keep the link.
    Error fail_link(std::uint64_t gen, Error e) {
        if (e.code.category() == licel_category() || e.code == errc::cancelled) return e;
        error_code ignored;
        socket.close(ignored);
        rx.clear();
        std::lock_guard lock(mutex);
        if (gen == generation) {
            state = DeviceState::error;
            fault = e;
        }
        return e;
    }

    // I/O thread. Arms the deadline of one I/O step; its expiry cancels the socket's
    // operations, which then end with operation_aborted and deadline_hit set.
    void arm_deadline(std::chrono::milliseconds timeout) {
        const std::uint64_t seq = ++deadline_seq;
        deadline_hit = false;
        deadline.expires_after(timeout);
        deadline.async_wait([this, seq](const error_code& ec) {
            if (ec || seq != deadline_seq) return;
            deadline_hit = true;
            error_code ignored;
            socket.cancel(ignored);
        });
    }
    void disarm_deadline() {
        ++deadline_seq;
        deadline.cancel();
    }

    Error io_error(const error_code& ec, const std::string& what, std::uint64_t gen) {
        if (!alive(gen) || (ec == asio::error::operation_aborted && !deadline_hit)) {
            return make_error(errc::cancelled, source + ": " + what + ": cancelled");
        }
        if (ec == asio::error::operation_aborted && deadline_hit) {
            return make_error(errc::timeout, source + ": " + what + ": no answer within " +
                                                 std::to_string(settings.read_timeout.count()) +
                                                 " ms");
        }
        if (ec == asio::error::not_found) {
            return make_error(errc::protocol, source + ": " + what + ": reply longer than " +
                                                  std::to_string(protocol::kMaxReplyBytes) +
                                                  " bytes without CR LF");
        }
        return make_error(errc::disconnected, source + ": " + what + ": " + ec.message());
    }

    // I/O thread. Sends one command with the read deadline armed (left armed for the
    // reply); the error, or nothing. Bytes nobody asked for mean the stream is out of step.
    asio::awaitable<std::optional<Error>> send(const std::string& command, const std::string& name,
                                               std::uint64_t gen) {
        if (!rx.empty()) {
            co_return make_error(errc::protocol, source + ": " + std::to_string(rx.size()) +
                                                     " unexpected bytes before '" + name + "'");
        }
        error_code ec;
        arm_deadline(settings.read_timeout);
        co_await asio::async_write(socket, asio::buffer(command),
                                   asio::redirect_error(asio::use_awaitable, ec));
        if (ec) {
            disarm_deadline();
            co_return io_error(ec, "sending '" + name + "'", gen);
        }
        co_return std::nullopt;
    }

    // I/O thread. Sends one command and reads its one-line reply (without CR LF).
    asio::awaitable<Result<std::string>> transact(std::string command, std::uint64_t gen) {
        const std::string name = strip_terminator(command);
        if (auto failed = co_await send(command, name, gen)) co_return *failed;
        error_code ec;
        // Choice: a reply ends at LF, with or without the CR before it (Licel's library also
        // ends one at a lone CR, which cannot be told from a CR LF split across two
        // segments without waiting; no controller is known to send one).
        const std::size_t n = co_await asio::async_read_until(
            socket, asio::dynamic_buffer(rx, protocol::kMaxReplyBytes), '\n',
            asio::redirect_error(asio::use_awaitable, ec));
        disarm_deadline();
        if (ec) co_return io_error(ec, "reply to '" + name + "'", gen);
        if (!alive(gen)) co_return make_error(errc::cancelled, source + ": closed");
        std::size_t end = n - 1;
        if (end > 0 && rx[end - 1] == '\r') --end;
        std::string reply = rx.substr(0, end);
        rx.erase(0, n);
        co_return reply;
    }

    asio::awaitable<Status> command_executed(std::string command, std::uint64_t gen) {
        co_return co_await command_replied(std::move(command), "executed", gen);
    }

    // A command whose reply must hold `phrase` (appended text is tolerated).
    asio::awaitable<Status> command_replied(std::string command, std::string phrase,
                                            std::uint64_t gen) {
        const std::string name = strip_terminator(command);
        auto reply = co_await transact(std::move(command), gen);
        if (!reply) co_return reply.error();
        auto s = protocol::expect_reply(reply.value(), name, phrase);
        if (!s) co_return make_error(s.error().code, source + ": " + s.error().message);
        co_return Status{};
    }

    // I/O thread. DATA? for `words` words: exactly 2 * words bytes come back.
    asio::awaitable<Result<std::vector<std::uint16_t>>> read_block(unsigned recorder, char memory,
                                                                   protocol::Dataset dataset,
                                                                   std::uint32_t words,
                                                                   std::uint64_t gen) {
        const std::string command = protocol::data_command(recorder, words, dataset, memory);
        const std::string name = strip_terminator(command);
        if (auto failed = co_await send(command, name, gen)) co_return *failed;
        error_code ec;
        std::vector<std::uint8_t> bytes(2 * static_cast<std::size_t>(words));
        const std::size_t got = co_await asio::async_read(
            socket, asio::buffer(bytes), asio::redirect_error(asio::use_awaitable, ec));
        disarm_deadline();
        if (ec) {
            co_return io_error(ec,
                               "data of '" + name + "' (" + std::to_string(got) + " of " +
                                   std::to_string(bytes.size()) + " bytes)",
                               gen);
        }
        if (!alive(gen)) co_return make_error(errc::cancelled, source + ": closed");
        auto decoded = protocol::decode_words(bytes);
        if (!decoded) co_return decoded.error();
        auto all = std::move(decoded).value();
        // Word 0 is not valid (programming manual, subsec. 5.2): drop it.
        all.erase(all.begin());
        co_return all;
    }

    // ---- open -------------------------------------------------------------------------
    asio::awaitable<void> run_open(std::uint64_t gen) {
        Status s = co_await do_open(gen);
        if (!alive(gen)) co_return;  // close() already completed the handler
        if (!s) s = fail_link(gen, s.error());
        {
            std::lock_guard lock(mutex);
            if (s) {
                state = DeviceState::active;
                fault.reset();
            } else if (state != DeviceState::error) {
                // A refusal (unknown recorder) leaves nothing usable either.
                state = DeviceState::error;
                fault = s.error();
                error_code ignored;
                socket.close(ignored);
            }
        }
        complete_open(std::move(s));
    }

    asio::awaitable<Status> do_open(std::uint64_t gen) {
        error_code ec;
        socket.close(ec);
        rx.clear();
        tcp::resolver resolver(io);
        arm_deadline(settings.connect_timeout);
        const auto endpoints =
            co_await resolver.async_resolve(settings.host, std::to_string(settings.port),
                                            asio::redirect_error(asio::use_awaitable, ec));
        if (ec) {
            disarm_deadline();
            if (ec == asio::error::operation_aborted && deadline_hit) {
                co_return make_error(errc::timeout,
                                     source + ": name lookup took longer than " +
                                         std::to_string(settings.connect_timeout.count()) + " ms");
            }
            co_return make_error(errc::disconnected, source + ": cannot resolve: " + ec.message());
        }
        co_await asio::async_connect(socket, endpoints,
                                     asio::redirect_error(asio::use_awaitable, ec));
        disarm_deadline();
        if (ec) {
            if (!alive(gen)) co_return make_error(errc::cancelled, source + ": closed");
            if (ec == asio::error::operation_aborted && deadline_hit) {
                co_return make_error(errc::timeout,
                                     source + ": no connection within " +
                                         std::to_string(settings.connect_timeout.count()) + " ms");
            }
            co_return make_error(errc::disconnected, source + ": cannot connect: " + ec.message());
        }
        socket.set_option(tcp::no_delay(true), ec);
        for (const unsigned r : recorders) {
            if (auto st = co_await open_recorder(r, gen); !st) co_return st;
        }
        co_return Status{};
    }

    // I/O thread. One recorder at open(): SELECT, STAT? (installed?), TRTYPE? (bit
    // widths), then the input range of its analog channels and the discriminator of its
    // photon-counting ones.
    asio::awaitable<Status> open_recorder(unsigned r, std::uint64_t gen) {
        if (auto st = co_await command_executed(protocol::select_command(r), gen); !st) {
            co_return st;
        }
        // The controller selects any number; STAT? tells whether a recorder is there.
        auto present = co_await transact(protocol::status_command(), gen);
        if (!present) co_return present.error();
        if (auto st = protocol::parse_status(present.value()); !st) {
            const auto code =
                st.error().code == errc::protocol ? licel_errc::no_such_recorder : st.error().code;
            co_return make_error(code, source + ": recorder " + std::to_string(r) +
                                           " is not installed: " + st.error().message);
        }
        auto reply = co_await transact(protocol::trtype_command(), gen);
        if (!reply) co_return reply.error();
        auto parsed = protocol::parse_trtype(reply.value());
        if (!parsed)
            co_return make_error(parsed.error().code, source + ": " + parsed.error().message);
        const auto& t = parsed.value();
        RecorderBits b{settings.adc_bits != 0 ? settings.adc_bits : t.adc_bits, t.pc_bits};
        if (b.adc_bits != 12 && b.adc_bits != 16) {
            co_return make_error(errc::not_supported,
                                 source + ": recorder " + std::to_string(r) + " has " +
                                     std::to_string(b.adc_bits) +
                                     "-bit ADC; the driver reads 12- and 16-bit recorders");
        }
        bits[r] = b;
        // The configuration is the truth: the input range and the discriminator are set.
        for (const auto& c : channels) {
            if (c.recorder != r) continue;
            if (!c.photon_counting) {
                const auto range = protocol::range_command(c.input_range_mv);
                if (auto st = co_await command_replied(
                        *range, protocol::range_reply_phrase(c.input_range_mv), gen);
                    !st) {
                    co_return st;
                }
            } else if (c.discriminator >= 0) {
                if (auto st = co_await command_replied(
                        protocol::threshold_command(c.threshold_high), "Damping", gen);
                    !st) {
                    co_return st;
                }
                if (auto st = co_await command_replied(
                        protocol::discriminator_command(static_cast<unsigned>(c.discriminator)),
                        "set to", gen);
                    !st) {
                    co_return st;
                }
            }
        }
        if (r == recorders.front()) {
            std::lock_guard lock(mutex);
            type = LicelRecorderType{t.adc_bits, t.pc_bits, t.fifo_length, t.bin_width, t.id};
        }
        co_return Status{};
    }

    // ---- acquire ----------------------------------------------------------------------
    asio::awaitable<void> run_acquire(AcquisitionRequest request, std::uint64_t gen) {
        Result<AcquiredProfile> r = co_await do_acquire(request, gen);
        if (!alive(gen)) co_return;
        if (!r) {
            if (cancel_requested.load() && r.error().code == errc::cancelled) {
                // keep the link: the recorder was stopped before the error was reported
            } else {
                (void)fail_link(gen, r.error());
            }
        }
        complete_acquire(std::move(r));
    }

    // Stops the recorder after a cancel() or a timeout, so that it is idle again; the
    // outcome does not change the error already decided.
    asio::awaitable<Status> stop_recorder(std::uint64_t gen) {
        co_return co_await command_executed(protocol::stop_command(), gen);
    }

    Error cancelled_error() const {
        return make_error(errc::cancelled, source + ": acquisition cancelled");
    }

    // I/O thread. STAT? of one recorder (selected first when there are several).
    asio::awaitable<Result<protocol::RecorderStatus>> status_of(unsigned r, bool several,
                                                                std::uint64_t gen) {
        if (several) {
            if (auto s = co_await command_executed(protocol::select_command(r), gen); !s)
                co_return s.error();
        }
        auto reply = co_await transact(protocol::status_command(), gen);
        if (!reply) co_return reply.error();
        auto st = protocol::parse_status(reply.value());
        if (!st) co_return make_error(st.error().code, source + ": " + st.error().message);
        co_return st.value();
    }

    // I/O thread. STOP, or MSTOP on every recorder.
    asio::awaitable<Status> stop_all(bool several, std::uint64_t gen) {
        if (!several) co_return co_await stop_recorder(gen);
        if (auto s = co_await command_executed(protocol::select_command(recorders), gen); !s)
            co_return s;
        co_return co_await command_executed(protocol::multi_stop_command(), gen);
    }

    asio::awaitable<Result<AcquiredProfile>> do_acquire(AcquisitionRequest request,
                                                        std::uint64_t gen) {
        const auto give_up = std::chrono::steady_clock::now() + request.timeout;
        const std::uint32_t shots = request.shots;
        const bool several = recorders.size() > 1;
        // Several recorders start together on one trigger: SELECT a,b and the M... commands.
        for (const unsigned r : recorders) {
            if (auto s = co_await command_executed(protocol::select_command(r), gen); !s)
                co_return s.error();
            if (auto s = co_await command_executed(protocol::set_max_shots_command(shots), gen);
                !s) {
                co_return s.error();
            }
        }
        if (several) {
            if (auto s = co_await command_executed(protocol::select_command(recorders), gen); !s)
                co_return s.error();
        }
        // Commands chosen by a conditional are named first: GCC 12 destroys the temporary of
        // a conditional expression twice when it is an argument of a co_await'ed call.
        std::string clear = several ? protocol::multi_clear_command() : protocol::clear_command();
        if (auto s = co_await command_executed(std::move(clear), gen); !s) co_return s.error();
        if (cancel_requested.load()) co_return cancelled_error();
        std::string start = several ? protocol::multi_start_command() : protocol::start_command();
        if (auto s = co_await command_executed(std::move(start), gen); !s) co_return s.error();
        AcquiredProfile p;
        p.start = std::chrono::system_clock::now();
        // Poll until every recorder has left its armed state with the shots.
        for (;;) {
            bool running = false;
            std::uint32_t least = shots;
            for (const unsigned r : recorders) {
                auto st = co_await status_of(r, several, gen);
                if (!st) co_return st.error();
                if (st.value().armed && st.value().shots < shots) running = true;
                least = std::min(least, st.value().shots);
            }
            if (!running) break;
            if (cancel_requested.load()) {
                (void)co_await stop_all(several, gen);
                co_return cancelled_error();
            }
            if (std::chrono::steady_clock::now() >= give_up) {
                (void)co_await stop_all(several, gen);
                co_return make_error(errc::timeout, source + ": " + std::to_string(least) + " of " +
                                                        std::to_string(shots) + " shots after " +
                                                        std::to_string(request.timeout.count()) +
                                                        " ms");
            }
            error_code ec;
            poll_timer.expires_after(settings.poll_period);
            co_await poll_timer.async_wait(asio::redirect_error(asio::use_awaitable, ec));
            if (!alive(gen)) co_return make_error(errc::cancelled, source + ": closed");
            if (cancel_requested.load()) {
                (void)co_await stop_all(several, gen);
                co_return cancelled_error();
            }
        }
        p.end = std::chrono::system_clock::now();
        if (auto s = co_await stop_all(several, gen); !s) co_return s.error();
        // Choice: STAT? gives the shots summed in the memory read below. (Some Licel client
        // code subtracts 2 "clearing cycles" from it; the public record does not say which
        // firmware does that, so the driver takes the count as reported.)
        std::map<unsigned, std::uint32_t> got;
        for (const unsigned r : recorders) {
            auto st = co_await status_of(r, several, gen);
            if (!st) co_return st.error();
            if (st.value().shots == 0) {
                co_return make_error(errc::protocol, source + ": recorder " + std::to_string(r) +
                                                         " reports 0 shots after STOP");
            }
            got[r] = st.value().shots;
        }
        const std::uint32_t words = settings.bins + 1;  // + the invalid word 0
        std::size_t clipped = 0;
        for (const auto& c : channels) {
            const RecorderBits b = bits.at(c.recorder);
            const std::uint32_t n = got.at(c.recorder);
            std::vector<std::vector<std::uint16_t>> blocks;
            const std::vector<protocol::Dataset> datasets = channel_datasets(c, b, n);
            for (const auto d : datasets) {
                auto block = co_await read_block(c.recorder, c.memory, d, words, gen);
                if (!block) co_return block.error();
                blocks.push_back(std::move(block).value());
            }
            std::size_t channel_clipped = 0;
            auto made = channel_from_blocks(c, b, n, blocks, channel_clipped);
            if (!made)
                co_return make_error(made.error().code, source + ": " + made.error().message);
            clipped += channel_clipped;
            p.channels.push_back(std::move(made).value());
        }
        set_first_channel_views(p);
        p.bin_width_m = settings.bin_width_m;
        p.first_bin_range_m = settings.first_bin_range_m;
        p.wavelength_nm = channels.front().wavelength_nm;
        p.source = source;
        {
            std::lock_guard lock(mutex);
            clipped_bins = clipped;
        }
        co_return p;
    }

    // I/O thread. Drops the link and completes whatever runs with errc::cancelled.
    void close_on_io_thread() {
        OpenHandler open_h;
        ProfileHandler acq_h;
        ProfileHandler push_h;
        {
            std::lock_guard lock(mutex);
            ++generation;
            open_h = std::move(open_done);
            open_done = nullptr;
            acq_h = std::move(acquire_done);
            acquire_done = nullptr;
            push_h = std::move(push_frame);
            push_frame = nullptr;
            acquiring = false;
            if (state != DeviceState::finalized) state = DeviceState::unconfigured;
            fault.reset();
        }
        error_code ignored;
        disarm_deadline();
        poll_timer.cancel();
        socket.close(ignored);
        push_socket.close(ignored);
        rx.clear();
        if (push_h) {
            post([h = std::move(push_h), src = source]() {
                h(make_error(errc::cancelled, src + ": closed during push mode"));
            });
        }
        if (open_h) {
            post([h = std::move(open_h), src = source]() {
                h(make_error(errc::cancelled, src + ": closed while opening"));
            });
        }
        if (acq_h) {
            post([h = std::move(acq_h), src = source]() {
                h(make_error(errc::cancelled, src + ": closed during the acquisition"));
            });
        }
    }

    void close() noexcept {
        cancel_requested = true;
        if (thread.get_id() == std::this_thread::get_id()) {
            close_on_io_thread();
            return;
        }
        try {
            std::promise<void> done;
            auto fut = done.get_future();
            asio::post(io, [this, &done] {
                close_on_io_thread();
                done.set_value();
            });
            fut.wait();
        } catch (...) {
            // Allocation failure while queueing: nothing better to do than leave the link.
        }
    }
};

}  // namespace lidar::drivers::licel
