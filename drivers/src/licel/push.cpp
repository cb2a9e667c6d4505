// LicelDigitizer's push mode (digitizer.hpp, start_push): MPUSH on the command link, frames
// on a second connection to the push port. Runs on the driver's I/O thread like every
// other coroutine of digitizer_impl.hpp.
#include "licel/digitizer_impl.hpp"

// GCC 12 reports -Wmismatched-new-delete for the frame of the longest coroutine below:
// Asio's awaitable frames are allocated by awaitable_frame_base::operator new (its
// recycling allocator) and freed by the matching operator delete, which the warning fails
// to pair after inlining. Not a defect of this file; silenced for this translation unit.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

namespace lidar::drivers::licel {

namespace {

// The MPUSH request for every channel, its datasets in the order channel_datasets() gives.
protocol::PushRequest push_request(const std::vector<LicelChannel>& channels,
                                   const std::map<unsigned, RecorderBits>& bits, std::uint32_t bins,
                                   std::uint32_t shots) {
    protocol::PushRequest request;
    request.shots = shots;
    for (const auto& c : channels) {
        for (const auto d : channel_datasets(c, bits.at(c.recorder), shots))
            request.datasets.push_back({c.recorder, bins + 1, d, c.memory});  // + word 0
    }
    return request;
}

// One frame as a profile; each channel's shots are its last dataset's shot word.
Result<AcquiredProfile> frame_profile(const std::vector<LicelChannel>& channels,
                                      const std::map<unsigned, RecorderBits>& bits,
                                      std::uint32_t shots, protocol::PushFrame frame,
                                      std::size_t& clipped) {
    AcquiredProfile p;
    clipped = 0;
    std::size_t at = 0;
    for (const auto& c : channels) {
        const RecorderBits b = bits.at(c.recorder);
        const std::size_t n = channel_datasets(c, b, shots).size();
        std::vector<std::vector<std::uint16_t>> blocks;
        std::uint32_t got = 0;
        for (std::size_t k = 0; k < n; ++k, ++at) {
            auto block = std::move(frame.blocks[at]);
            block.erase(block.begin());  // word 0 is not valid, as in DATA?
            blocks.push_back(std::move(block));
            got = protocol::push_shots(frame.shot_words[at]);
        }
        if (got == 0)
            return make_error(errc::protocol, "channel " + c.name + ": a frame of 0 shots");
        // The datasets were chosen for the shots asked for; a frame of fewer shots is read
        // with the same layout.
        std::size_t channel_clipped = 0;
        auto made = channel_from_blocks(c, b, got, blocks, channel_clipped);
        if (!made && made.error().code == errc::protocol && got != shots) {
            return make_error(errc::protocol, "channel " + c.name + ": " + std::to_string(got) +
                                                  " shots where MPUSH asked for " +
                                                  std::to_string(shots));
        }
        if (!made) return made.error();
        clipped += channel_clipped;
        p.channels.push_back(std::move(made).value());
    }
    set_first_channel_views(p);
    return p;
}

}  // namespace

void LicelDigitizer::Impl::arm_push_deadline(std::chrono::milliseconds timeout) {
    const std::uint64_t seq = ++push_deadline_seq;
    push_deadline_hit = false;
    push_deadline.expires_after(timeout);
    push_deadline.async_wait([this, seq](const error_code& ec) {
        if (ec || seq != push_deadline_seq) return;
        push_deadline_hit = true;
        error_code ignored;
        push_socket.cancel(ignored);
    });
}

asio::awaitable<void> LicelDigitizer::Impl::run_push(std::uint32_t shots,
                                                     std::chrono::milliseconds frame_timeout,
                                                     std::uint64_t gen) {
    Error end = co_await do_push(shots, frame_timeout, gen);
    if (!alive(gen)) co_return;  // close() already completed the handler
    error_code ignored;
    ++push_deadline_seq;
    push_deadline.cancel();
    push_socket.close(ignored);
    if (end.code != errc::cancelled && end.code != errc::timeout &&
        end.code.category() != licel_category()) {
        end = fail_link(gen, end);
    }
    ProfileHandler h;
    {
        std::lock_guard lock(mutex);
        h = std::move(push_frame);
        push_frame = nullptr;
        acquiring = false;
    }
    if (h) post([h = std::move(h), e = std::move(end)]() { h(e); });
}

asio::awaitable<Error> LicelDigitizer::Impl::do_push(std::uint32_t shots,
                                                     std::chrono::milliseconds frame_timeout,
                                                     std::uint64_t gen) {
    error_code ec;
    // The push port first, so that the first frame finds the connection.
    const auto push_port = static_cast<std::uint16_t>(settings.port + protocol::kPushPortOffset);
    const std::string where = source + ": push port " + std::to_string(push_port);
    tcp::resolver resolver(io);
    arm_push_deadline(settings.connect_timeout);
    const auto endpoints = co_await resolver.async_resolve(
        settings.host, std::to_string(push_port), asio::redirect_error(asio::use_awaitable, ec));
    if (!ec) {
        co_await asio::async_connect(push_socket, endpoints,
                                     asio::redirect_error(asio::use_awaitable, ec));
    }
    const bool connect_timed_out = push_deadline_hit;
    ++push_deadline_seq;
    push_deadline.cancel();
    if (!alive(gen) || push_stop.load()) co_return make_error(errc::cancelled, where + ": stopped");
    if (ec) {
        co_return make_error(
            connect_timed_out ? errc::timeout : errc::disconnected,
            where + ": cannot connect: " +
                (connect_timed_out ? std::string("no connection within ") +
                                         std::to_string(settings.connect_timeout.count()) + " ms"
                                   : ec.message()));
    }
    push_socket.set_option(tcp::no_delay(true), ec);

    const protocol::PushRequest request = push_request(channels, bits, settings.bins, shots);
    if (auto s = co_await command_executed(protocol::mpush_command(request), gen); !s)
        co_return s.error();

    const std::size_t frame_bytes = protocol::push_frame_bytes(request.datasets);
    std::vector<std::uint8_t> bytes(frame_bytes);
    auto previous = std::chrono::system_clock::now();
    std::optional<Error> failure;
    while (!push_stop.load()) {
        arm_push_deadline(frame_timeout);
        const std::size_t got = co_await asio::async_read(
            push_socket, asio::buffer(bytes), asio::redirect_error(asio::use_awaitable, ec));
        const bool timed_out = push_deadline_hit;
        ++push_deadline_seq;
        push_deadline.cancel();
        if (!alive(gen)) co_return make_error(errc::cancelled, where + ": closed");
        if (push_stop.load()) break;
        if (ec) {
            if (timed_out) {
                failure = make_error(errc::timeout, where + ": no frame within " +
                                                        std::to_string(frame_timeout.count()) +
                                                        " ms (" + std::to_string(got) + " of " +
                                                        std::to_string(frame_bytes) + " bytes)");
                break;
            }
            co_return make_error(errc::disconnected, where + ": " + ec.message());
        }
        auto frame = protocol::parse_push_frame(bytes, request.datasets);
        if (!frame) {
            failure = make_error(errc::protocol, where + ": " + frame.error().message);
            break;
        }
        std::size_t clipped = 0;
        auto made = frame_profile(channels, bits, shots, std::move(frame).value(), clipped);
        if (!made) {
            failure = make_error(made.error().code, where + ": " + made.error().message);
            break;
        }
        AcquiredProfile p = std::move(made).value();
        p.bin_width_m = settings.bin_width_m;
        p.first_bin_range_m = settings.first_bin_range_m;
        p.wavelength_nm = channels.front().wavelength_nm;
        p.start = previous;
        p.end = previous = std::chrono::system_clock::now();
        p.source = source;
        ProfileHandler h;
        {
            std::lock_guard lock(mutex);
            clipped_bins = clipped;
            ++profiles;
            h = push_frame;
        }
        if (h) post([h = std::move(h), p = std::move(p)]() mutable { h(std::move(p)); });
    }
    // SLAVE ends push mode on the controller; its outcome does not hide an earlier failure.
    error_code ignored;
    push_socket.close(ignored);
    const Status slave = co_await command_executed(protocol::slave_command(), gen);
    if (failure) co_return *failure;
    if (!slave) co_return slave.error();
    co_return make_error(errc::cancelled, source + ": push mode stopped");
}

void LicelDigitizer::start_push(std::uint32_t shots, std::chrono::milliseconds frame_timeout,
                                ProfileHandler frame) {
    Impl& d = *impl_;
    std::optional<Error> refusal;
    std::uint64_t gen = 0;
    {
        std::lock_guard lock(d.mutex);
        refusal = d.refuse_start(shots, frame_timeout);
        if (!refusal) {
            d.push_frame = std::move(frame);
            d.acquiring = true;
            d.push_stop = false;
            gen = d.generation;
        }
    }
    if (refusal) {
        d.post([frame = std::move(frame), e = std::move(*refusal)]() { frame(e); });
        return;
    }
    asio::co_spawn(d.io, d.run_push(shots, frame_timeout, gen), asio::detached);
}

void LicelDigitizer::stop_push() noexcept {
    Impl& d = *impl_;
    d.push_stop = true;
    try {
        asio::post(d.io, [&d] {
            error_code ignored;
            d.push_socket.cancel(ignored);
        });
    } catch (...) {
        // The flag alone ends push mode after the next frame or its timeout.
    }
}

}  // namespace lidar::drivers::licel
