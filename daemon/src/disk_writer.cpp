// The daemon's ordered, retrying file writer (see disk_writer.hpp).
#include "disk_writer.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <boost/asio/post.hpp>
#include <cerrno>
#include <system_error>
#include <thread>

namespace lidar::daemon {

namespace asio = boost::asio;

namespace {
constexpr std::chrono::milliseconds first_backoff{1000};
constexpr std::chrono::milliseconds longest_backoff{30000};
}  // namespace

DiskWriter::DiskWriter(asio::io_context& io) : io_(io), retry_timer_(io) {}

DiskWriter::~DiskWriter() { (void)join(); }

DiskWriter::Outcome DiskWriter::run_on_disk(const std::function<void()>& write) const {
    if (const double delay = delay_s_.load(); delay > 0.0)
        std::this_thread::sleep_for(std::chrono::duration<double>(delay));
    try {
        if (full_.load())
            throw std::system_error(ENOSPC, std::generic_category(),
                                    "write: injected full disk");
        write();
        return std::nullopt;
    } catch (const std::exception& e) {
        return std::string(e.what());
    }
}

void DiskWriter::submit(Job job) {
    auto shared = std::make_shared<Job>(std::move(job));
    std::vector<std::string> superseded;
    if (!shared->key.empty()) {
        std::lock_guard lock(mutex_);
        for (auto it = unsaved_.begin(); it != unsaved_.end();) {
            if (it->job->key == shared->key) {
                superseded.push_back(it->job->what);
                superseded.insert(superseded.end(), it->superseded.begin(), it->superseded.end());
                unsaved_bytes_ -= it->job->bytes;
                it = unsaved_.erase(it);
            } else {
                ++it;
            }
        }
    }
    attempt(std::move(shared), std::move(superseded), false);
}

void DiskWriter::attempt(std::shared_ptr<Job> job, std::vector<std::string> superseded,
                         bool is_retry) {
    ++in_flight_;
    in_flight_bytes_ += job->bytes;
    auto on_disk = [this, job, superseded = std::move(superseded), is_retry]() mutable {
        Outcome outcome = run_on_disk(job->write);
        bool first_failure = false;
        {
            std::lock_guard lock(mutex_);
            const auto it = std::find_if(unsaved_.begin(), unsaved_.end(),
                                         [&](const Unsaved& u) { return u.job == job; });
            if (outcome) {
                last_error_ = *outcome;
                if (it == unsaved_.end()) {
                    unsaved_.push_back({job, superseded});
                    unsaved_bytes_ += job->bytes;
                    first_failure = !is_retry;
                }
            } else {
                if (it != unsaved_.end()) {
                    superseded.insert(superseded.end(), it->superseded.begin(),
                                      it->superseded.end());
                    unsaved_bytes_ -= job->bytes;
                    unsaved_.erase(it);
                }
                if (unsaved_.empty()) last_error_.clear();
            }
        }
        if (joined_) return;  // the loop is gone: join() reports what is left
        asio::post(io_, [this, job, outcome, superseded = std::move(superseded), is_retry,
                         first_failure] {
            --in_flight_;
            in_flight_bytes_ -= job->bytes;
            if (outcome) {
                if (first_failure) {
                    spdlog::error("{} failed: {} (kept in memory, retried until it succeeds)",
                                  job->what, *outcome);
                    if (listener_) listener_(EventKind::failed, job->what, *outcome);
                }
                schedule_retry();
            } else {
                if (is_retry) {
                    spdlog::info("{}: written after an earlier failure", job->what);
                    if (listener_) listener_(EventKind::written, job->what, {});
                }
                for (const auto& what : superseded) {
                    spdlog::info("{}: superseded by a newer write that landed", what);
                    if (listener_) listener_(EventKind::written, what, {});
                }
                if (waiting_for_retry() == 0) backoff_ = first_backoff;
            }
            if (!is_retry && job->then) job->then(outcome);
        });
    };
    if (joined_) {
        // After join() there is no disk thread: write here, report nothing (no loop).
        on_disk();
        return;
    }
    asio::post(disk_, std::move(on_disk));
}

void DiskWriter::schedule_retry() {
    if (retry_scheduled_ || joined_) return;
    retry_scheduled_ = true;
    retry_timer_.expires_after(backoff_);
    backoff_ = std::min(backoff_ * 2, longest_backoff);
    retry_timer_.async_wait([this](boost::system::error_code ec) {
        retry_scheduled_ = false;
        if (ec || joined_) return;
        retry_now();
    });
}

void DiskWriter::retry_now() {
    std::vector<std::shared_ptr<Job>> jobs;
    {
        std::lock_guard lock(mutex_);
        for (const auto& u : unsaved_) jobs.push_back(u.job);
    }
    for (auto& job : jobs) attempt(std::move(job), {}, true);
}

bool DiskWriter::can_accept(std::size_t bytes) const {
    std::lock_guard lock(mutex_);
    const std::size_t held = in_flight_bytes_ + unsaved_bytes_;
    return held <= max_waiting_bytes && bytes <= max_waiting_bytes - held;
}

std::size_t DiskWriter::waiting_for_retry() const {
    std::lock_guard lock(mutex_);
    return unsaved_.size();
}

std::string DiskWriter::last_error() const {
    std::lock_guard lock(mutex_);
    return last_error_;
}

std::vector<std::string> DiskWriter::waiting() const {
    std::lock_guard lock(mutex_);
    std::vector<std::string> out;
    for (const auto& u : unsaved_) out.push_back(u.job->what);
    return out;
}

std::vector<std::string> DiskWriter::join() {
    if (!joined_) {
        joined_ = true;
        retry_timer_.cancel();
        disk_.join();
        // One more try for each write that waits, now, on this thread.
        std::vector<Unsaved> left;
        {
            std::lock_guard lock(mutex_);
            left.swap(unsaved_);
            unsaved_bytes_ = 0;
        }
        for (auto& u : left) {
            if (auto error = run_on_disk(u.job->write)) {
                std::lock_guard lock(mutex_);
                last_error_ = *error;
                unsaved_bytes_ += u.job->bytes;
                unsaved_.push_back(std::move(u));
            }
        }
    }
    return waiting();
}

}  // namespace lidar::daemon
