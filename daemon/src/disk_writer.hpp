#pragma once
// DiskWriter: every file the daemon writes (state files, recorded profiles) goes through
// here, in order, on a thread of its own, so that a slow disk (an SD card's fsync can take
// seconds) neither stalls the event loop nor trips the watchdog.
//
// Nothing acknowledged is dropped:
// - Each write reports its first outcome once, through `then` on the event loop: nullopt
//   when it is on disk (the write functions fsync the file and its directory), or the
//   error text. Callers report completion to clients only from `then`, and say
//   "persisted": false with the error when it failed.
// - A failed write (full disk, I/O error) is kept, in memory, and tried again with a
//   backoff (1 s doubling to 30 s) until it succeeds; a write queued under the same key
//   replaces a waiting retry of that key (a newer stage reference supersedes an older one).
//   The listener hears of the first failure of each write and of each retried write that
//   then landed, so that clients can be told (storage.error / storage.written).
// - What is kept waiting is bounded by the bytes its jobs declare: can_accept() tells
//   callers when to refuse new work (a recording acquisition) instead of dropping it.
//
// Threads: every member but the constructor's arguments' functions runs on the event
// loop; `write` functions run on the disk thread, one at a time, in submission order, and
// may throw (std::exception: the write failed). Fault injection (delay, ENOSPC) is for
// simulated instruments and tests: it acts on the disk thread before each write.
#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/thread_pool.hpp>
#include <chrono>
#include <cstddef>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

namespace lidar::daemon {

class DiskWriter {
  public:
    using Outcome = std::optional<std::string>;  // nullopt: on disk; else why not
    struct Job {
        std::string what;          // "saving the calibration", for logs and events
        std::string key;           // jobs with the same non-empty key supersede waiting retries
        std::size_t bytes = 0;     // memory held while the job waits (for the bound)
        // Disk thread; throws on failure. Called again for each retry, so it must be
        // idempotent (an atomic rewrite, or a new file under a name it chooses).
        std::function<void()> write;
        std::function<void(Outcome)> then;  // loop, once, after the first attempt
    };
    enum class EventKind { failed, written };
    using Listener = std::function<void(EventKind, const std::string& what, const std::string& error)>;

    static constexpr std::size_t max_waiting_bytes = 256U << 20U;

    explicit DiskWriter(boost::asio::io_context& io);
    ~DiskWriter();  // join()
    DiskWriter(const DiskWriter&) = delete;
    DiskWriter& operator=(const DiskWriter&) = delete;

    void set_listener(Listener listener) { listener_ = std::move(listener); }
    void submit(Job job);
    // False while the jobs in flight and waiting for a retry hold more than
    // max_waiting_bytes - bytes.
    [[nodiscard]] bool can_accept(std::size_t bytes) const;
    [[nodiscard]] std::size_t pending() const noexcept { return in_flight_; }
    [[nodiscard]] std::size_t waiting_for_retry() const;
    // The error of the last failed write while any write waits for a retry, else empty.
    [[nodiscard]] std::string last_error() const;
    // Descriptions of the writes still waiting for a retry.
    [[nodiscard]] std::vector<std::string> waiting() const;

    // Lets every queued write land, tries each waiting retry once more (on this thread),
    // then stops the disk thread. Returns what is still not on disk. Any thread once the
    // loop no longer runs; safe to call twice.
    std::vector<std::string> join();

    // Fault injection (simulated instruments, tests): every write first waits `delay_s`
    // and, while `full` is set, fails with ENOSPC as a full file system would.
    void inject(double delay_s, bool full) noexcept {
        delay_s_ = delay_s;
        full_ = full;
    }
    [[nodiscard]] double injected_delay_s() const noexcept { return delay_s_; }
    [[nodiscard]] bool injected_full() const noexcept { return full_; }

  private:
    // A write that failed and waits for its retry. Shared by the disk thread (which adds
    // and removes them) and the loop (which re-submits them).
    struct Unsaved {
        std::shared_ptr<Job> job;
        std::vector<std::string> superseded;  // waiting writes of the same key it replaced
    };
    void attempt(std::shared_ptr<Job> job, std::vector<std::string> superseded, bool is_retry);
    // Runs on the disk thread: injected faults, then the write. The error text, if any.
    Outcome run_on_disk(const std::function<void()>& write) const;
    void schedule_retry();
    void retry_now();

    boost::asio::io_context& io_;
    boost::asio::thread_pool disk_{1};
    Listener listener_;
    std::size_t in_flight_ = 0;        // loop
    std::size_t in_flight_bytes_ = 0;  // loop
    mutable std::mutex mutex_;         // guards unsaved_, unsaved_bytes_, last_error_
    std::vector<Unsaved> unsaved_;
    std::size_t unsaved_bytes_ = 0;
    std::string last_error_;
    std::chrono::milliseconds backoff_{1000};  // loop
    boost::asio::steady_timer retry_timer_;
    bool retry_scheduled_ = false;  // loop
    std::atomic<bool> joined_{false};  // read by the disk thread
    std::atomic<double> delay_s_{0.0};
    std::atomic<bool> full_{false};
};

}  // namespace lidar::daemon
