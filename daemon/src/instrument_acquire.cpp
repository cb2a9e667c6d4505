// Acquisitions and their raw-data files (instrument.hpp).
#include <filesystem>
#include <numeric>

#include "instrument_internal.hpp"
#include "licel_record.hpp"
#include "time_text.hpp"

namespace lidar::daemon {

void Instrument::write_on_disk(std::string what, std::string key, std::size_t bytes,
                               std::function<void()> write,
                               std::function<void(DiskWriter::Outcome)> then) {
    DiskWriter::Job job;
    job.what = std::move(what);
    job.key = std::move(key);
    job.bytes = bytes;
    job.write = std::move(write);
    job.then = std::move(then);
    disk_.submit(std::move(job));
}

// Starts the train if it does not run (the trigger refuses when not armed or inhibited),
// acquires `shots`, and records the profile when asked.
void Instrument::run_acquisition(
    std::uint32_t shots, bool record,
    std::function<void(drivers::Result<drivers::AcquiredProfile>)> done) {
    const auto t = dev_->trigger->status();
    const bool dark = op_ && op_->dark;
    if (!t.firing && !dark) {
        if (Status st = dev_->trigger->start(cfg_.acquisition.rate_hz); !st) {
            done(st.error());
            return;
        }
        if (op_) op_->started_train = true;
    }
    const double time_scale = dev_->time_scale();
    const double rate = dev_->trigger->status().rate_hz > 0.0 ? dev_->trigger->status().rate_hz
                                                              : cfg_.acquisition.rate_hz;
    const double seconds = shots / (rate * time_scale);
    drivers::AcquisitionRequest req;
    req.shots = shots;
    req.dark = dark;
    req.timeout = std::chrono::milliseconds(
        static_cast<std::int64_t>(1000.0 * (cfg_.acquisition.timeout_margin * seconds + 5.0)));
    dev_->digitizer->acquire(req, [this, record, rate, dark,
                                   done](drivers::Result<drivers::AcquiredProfile> p) {
        // An operation that fits needs the configured channel in every profile.
        if (p && op_ && op_->kind != OperationKind::acquire) {
            try {
                (void)select_channel(p.value(), cfg_.calibration.channel);
            } catch (const std::invalid_argument& e) {
                p = drivers::make_error(drivers::errc::invalid_argument, e.what());
            }
        }
        if (p) remember_profile(p.value());
        if (p && record && cfg_.acquisition.record) {
            LicelRecordContext meta;
            meta.site = cfg_.site;
            // The laser's rate as it fired, not the configured one.
            meta.laser_rate_hz = rate;
            meta.dark = dark;
            // For channels that do not carry their recorder's range and bits (the simulated
            // digitizer's analog channel): what the configuration says.
            if (dev_->recorder.analog_input_range_mv) {
                meta.analog_input_range_mv = *dev_->recorder.analog_input_range_mv;
                if (dev_->recorder.adc_bits != 0) meta.adc_bits = dev_->recorder.adc_bits;
            } else if (const auto* a = std::get_if<model::AnalogDetector>(&cfg_.scene.detector())) {
                meta.analog_input_range_mv = a->input_range_mV;
                meta.adc_bits = a->adc_bits;
            }
            meta.stage_position_um = dev_->stage->snapshot(Axis::z).position_um.value_or(0.0);
            // The operation completes once its file is on disk, or with the reason it is not
            // ("file" null, "file_error"): the profile is then kept and written later.
            auto written = std::make_shared<std::string>();
            // Copied before p is moved below (the order of the arguments' evaluation is
            // unspecified).
            auto profile = std::make_shared<const drivers::AcquiredProfile>(p.value());
            if (op_ && op_->kind == OperationKind::acquire) {
                op_->saving = true;  // measured: only the file is left
                if (op_->started_train) {
                    dev_->trigger->stop();
                    op_->started_train = false;
                }
            }
            auto write = [this, written, profile, meta] {
                std::filesystem::create_directories(store_.dir() / "profiles");
                *written = write_licel_file(store_.dir() / "profiles", *profile, meta).string();
            };
            write_on_disk(
                "recording the profile of " + iso_time(profile->start), "", profile_bytes(*profile),
                std::move(write),
                [this, written, done, p = std::move(p)](DiskWriter::Outcome failed) mutable {
                    last_profile_file_ = failed ? "" : *written;
                    last_profile_error_ = failed.value_or("");
                    done(std::move(p));
                });
            return;
        }
        last_profile_file_.clear();
        last_profile_error_.clear();
        done(std::move(p));
    });
}

proto::Result<json::object> Instrument::acquire(std::optional<std::uint32_t> shots,
                                                std::optional<bool> record, bool dark,
                                                SessionId origin) {
    if (auto refused = refuse_new_operation()) return *refused;
    const auto t = dev_->trigger->status();
    if (dark) {
        // No pulse may leave during a dark measurement: the train must be stopped, and it
        // stays so (laser.start is refused while an operation runs).
        if (t.firing) {
            return rpc(proto::kBusy, "the pulse train runs: laser.stop first (a dark "
                                     "measurement fires no pulse)");
        }
    } else {
        if (!t.armed) return rpc(proto::kSafetyInterlock, "laser not armed: laser.arm first");
        if (t.inhibited) return rpc(proto::kSafetyInterlock, "laser inhibit asserted");
    }
    const std::uint32_t n = shots.value_or(cfg_.acquisition.shots);
    if (record.value_or(true) && cfg_.acquisition.record) {
        if (auto refused = refuse_recording()) return *refused;
    }
    const std::uint64_t id = begin_operation(OperationKind::acquire, origin);
    op_->dark = dark;
    progress(0.0, dark ? "acquiring a dark profile" : "acquiring", n / (cfg_.acquisition.rate_hz * dev_->time_scale()));
    run_acquisition(
        n, record.value_or(true), [this, id](drivers::Result<drivers::AcquiredProfile> p) {
            if (!op_ || op_->id != id) return;
            if (!p) {
                if (is_digitizer_link_fault(p.error())) {
                    latch_fault(p.error(), "digitizer");
                    return;
                }
                finish_operation(p.error().code == drivers::errc::inhibited ||
                                         p.error().code == drivers::errc::not_armed
                                     ? trigger_rpc(p.error())
                                     : device_rpc(p.error()));
                return;
            }
            const auto& prof = p.value();
            json::object r;
            r["shots"] = prof.shots;
            r["dark"] = op_->dark;
            r["bins"] = std::max(prof.photon_counts.size(), prof.analog_mv.size());
            r["bin_width_m"] = prof.bin_width_m;
            r["position_um"] = optional_number(dev_->stage->snapshot(Axis::z).position_um);
            r["photon_counts_total"] =
                std::accumulate(prof.photon_counts.begin(), prof.photon_counts.end(), 0.0);
            r["file"] =
                last_profile_file_.empty() ? json::value(nullptr) : json::value(last_profile_file_);
            r["file_error"] = last_profile_error_.empty() ? json::value(nullptr)
                                                          : json::value(last_profile_error_);
            r["start"] = iso_time(prof.start);
            r["end"] = iso_time(prof.end);
            finish_operation(std::move(r));
        });
    json::object r;
    r["operation"] = id;
    return r;
}

std::optional<RpcError> Instrument::refuse_recording() const {
    if (disk_.can_accept(std::size_t{1} << 20U)) return std::nullopt;
    return rpc(proto::kDeviceError,
               fmt::format("storage: {} write(s) wait for the disk ({}): a recorded acquisition "
                           "would not fit in memory; free space, or acquire with record false",
                           disk_.waiting_for_retry() + disk_.pending(), disk_.last_error()));
}

}  // namespace lidar::daemon
