#pragma once
// LicelDigitizer: a Licel transient recorder behind a Licel Ethernet controller, over its
// TCP/IP command protocol (Licel "Ethernet Controller - Programming manual", sec. 9.1;
// the wire format is documented in drivers/src/licel/protocol.hpp).
//
// open(): connect (connect_timeout), "SELECT <recorder>", "STAT?" (the controller selects
// any number; a recorder that is not installed does not answer with its shots), "TRTYPE?"
// (ADC and counter bit widths, unless adc_bits is set), "RANGE" (the input range), and
// "THRESHOLD" and "DISC" when a discriminator level is configured. Replies may carry
// appended text, and end at LF with or without CR. acquire(shots): SELECT, SETMAXSHOTS <shots> (the
// recorder leaves its armed state by itself after that many shots), CLEAR, START, then
// "STAT?" every poll_period until the recorder is no longer armed and has the shots, STOP,
// a last STAT? for the shot count, then one DATA? block per data set (LSW and MSW for the
// analog channel, PHO for photon counting, PHM when the sums need their high bits). The
// profile: photon counts summed over the shots; analog mean mV per shot
// (sum / shots * input_range_mV / 2^adc_bits).
//
// Threads: the driver runs its own Boost.Asio io_context on its own thread (created by the
// constructor, joined by the destructor); every public function may be called from any
// thread, returns at once, and completes through the Post given at construction. Every
// read and the connect have a timeout (read_timeout, connect_timeout); after a timeout or
// a lost link the driver is in its error state and open() reconnects.
// Do not destroy the driver inside one of its own completion handlers when Post runs them
// inline (run_inline()): they run on the driver's thread, which the destructor joins.
// Errors: the constructor throws std::invalid_argument for bad settings (naming the field);
// everything else completes with a Result (licel/error.hpp says which category when).
#include <chrono>
#include <cstdint>
#include <lidar/drivers/digitizer.hpp>
#include <lidar/drivers/executor.hpp>
#include <lidar/drivers/licel/error.hpp>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace lidar::drivers::licel {

// One channel of a multi-channel instrument: an input of a transient recorder.
struct LicelChannel {
    std::string name;       // unique; empty: "<wavelength><polarisation>-<pc|an>-TR<recorder>"
    unsigned recorder = 0;  // 0..15
    char memory = 'A';      // 'A'..'D'
    bool photon_counting = true;
    double wavelength_nm = 532.0;  // (100, 20000) nm
    char polarisation = 'o';       // o, p, s, r or l
    unsigned pmt_voltage_v = 0;    // recorded in the files; 0..3000 V
    // Photon counting: the discriminator level, set at open() when >= 0 (-1: as set).
    int discriminator = -1;
    bool threshold_high = false;
    // Analog: the recorder's input range, set at open(): 500, 100 or 20 mV.
    double input_range_mv = 500.0;
};

struct LicelSettings {
    std::string host;                // controller address or name; required
    std::uint16_t port = 2055;       // command port (the documented default)
    unsigned recorder = 0;           // transient recorder number on the controller's bus, 0..15
    std::uint32_t bins = 4096;       // range bins to read, 1 .. 32767
    double input_range_mv = 500.0;   // analog full scale, set at open(): 500, 100 or 20 mV
    unsigned adc_bits = 0;           // 12 or 16; 0: as the recorder reports (TRTYPE?)
    bool analog = true;              // read the analog channel (LSW/MSW)
    bool photon_counting = true;     // read the photon-counting channel (PHO)
    double bin_width_m = 3.75;       // c dt / 2 of the recorder's sampling rate, (0, 1000] m
    double first_bin_range_m = 0.0;  // range of bin 0's leading edge (trigger delay), >= 0
    double wavelength_nm = 532.0;    // of this channel, (100, 20000) nm; reported only
    char memory = 'A';               // 'A' or 'B'
    // The photon-counting discriminator, set at open() when >= 0: level 0..63 in the low
    // or the high (damped) threshold range; -1 leaves the recorder as it is set.
    int discriminator = -1;
    bool threshold_high = false;
    // The channels read, in this order, on one or more recorders. Empty: the channels of
    // `recorder` that `analog` and `photon_counting` choose, with input_range_mv,
    // discriminator, threshold_high, memory and wavelength_nm above. A recorder's analog
    // channels share its input range and its photon-counting channels its discriminator.
    std::vector<LicelChannel> channels;
    std::chrono::milliseconds connect_timeout{3000};  // > 0
    std::chrono::milliseconds read_timeout{2000};     // each reply and data block, > 0
    std::chrono::milliseconds poll_period{50};        // STAT? interval while armed, > 0

    // Throws std::invalid_argument("licel.<field> = <value>: must be <allowed>").
    void validate() const;
    // `channels`, or the channels the single-recorder keys describe; names filled in.
    [[nodiscard]] std::vector<LicelChannel> effective_channels() const;
};

// What TRTYPE? said at the last open().
struct LicelRecorderType {
    unsigned adc_bits = 0;
    unsigned pc_bits = 0;
    std::uint32_t fifo_length = 0;
    double bin_width = 0.0;  // as the controller reports it (unit: see protocol.hpp)
    std::string id;
};

class LicelDigitizer final : public Digitizer {
  public:
    // Throws std::invalid_argument (settings.validate()). Starts the driver's thread; does
    // not connect (open() does).
    LicelDigitizer(LicelSettings settings, Post post);
    // Ends any operation with errc::cancelled (through Post), closes the link, joins.
    ~LicelDigitizer() override;

    void open(OpenHandler done) override;
    void close() noexcept override;
    void acquire(const AcquisitionRequest& request, ProfileHandler done) override;
    void cancel() noexcept override;
    [[nodiscard]] DigitizerStatus status() const override;
    // Device: open() again (reconnect) when in the error state.
    void recover(Done done) override;
    // "licel 10.0.0.2:2055 TR0".
    [[nodiscard]] std::string describe() const override;

    // Continuous acquisition in the controller's push mode, on an open driver: the
    // recorder acquires `shots` shots over and over and sends each acquisition unasked on
    // the push port (the command port + 1), so nothing is polled and no shot is lost between
    // acquisitions. "MPUSH <shots> <recorder> <bins+1> LSW|MSW|PC|PHM <memory>..." for the
    // channels read (PHM when the sums need it). `frame` receives every acquisition as a
    // profile (its `end` the time it arrived, its `start` that of the previous one), then
    // exactly one error that ends push mode: errc::cancelled after stop_push() or close(),
    // errc::timeout when no frame comes within frame_timeout, errc::protocol for a frame
    // without its delimiter, errc::disconnected for a lost link (the driver then is in its
    // error state, as after a failed acquire()), a refusal of the controller. stop_push()
    // sends SLAVE, which ends push mode on the controller. While push mode runs, acquire()
    // and open() are busy. Any thread; `frame` runs through Post.
    void start_push(std::uint32_t shots, std::chrono::milliseconds frame_timeout,
                    ProfileHandler frame);
    void stop_push() noexcept;

    // Any thread. The recorder type read at open() (nullopt before a successful open).
    [[nodiscard]] std::optional<LicelRecorderType> recorder_type() const;
    // Any thread. Bins whose analog clip flag was set in the last profile.
    [[nodiscard]] std::size_t last_clipped_bins() const;
    [[nodiscard]] const LicelSettings& settings() const noexcept;

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace lidar::drivers::licel
