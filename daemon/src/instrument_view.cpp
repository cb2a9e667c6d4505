// What the web page plots: the last profile, the last calibration's scan beside its fitted
// model, the monitor's recent cycles (instrument.hpp; proto/API.md, profile.latest,
// focus.last_scan, monitor.get, and the notifications profile.acquired and monitor.cycle).
#include <algorithm>
#include <cmath>

#include "instrument_internal.hpp"
#include "time_text.hpp"

namespace lidar::daemon {

namespace {

json::value finite_or_null(double v) {
    return std::isfinite(v) ? json::value(v) : json::value(nullptr);
}

// A whole number as an integer (photon counts: shorter, and faster to write than a double).
json::value number(double v) {
    constexpr double exact = 9007199254740992.0;  // 2^53
    if (std::isfinite(v) && v == std::floor(v) && std::abs(v) < exact)
        return json::value(static_cast<std::int64_t>(v));
    return finite_or_null(v);
}

// Bins averaged in groups of `per_point` (the last group may be shorter): at most
// max_points values, each the mean of its bins.
json::array averaged(const std::vector<double>& values, std::size_t per_point) {
    json::array out;
    out.reserve((values.size() + per_point - 1) / per_point);
    for (std::size_t i = 0; i < values.size(); i += per_point) {
        const std::size_t end = std::min(values.size(), i + per_point);
        double sum = 0.0;
        for (std::size_t j = i; j < end; ++j) sum += values[j];
        out.push_back(number(sum / static_cast<double>(end - i)));
    }
    return out;
}

// The range of each point: the centre of its bins (bin b spans r0 + [b, b + 1) * width).
json::array point_ranges(std::size_t bins, std::size_t per_point, double first_bin_range_m,
                         double bin_width_m) {
    json::array out;
    for (std::size_t i = 0; i < bins; i += per_point) {
        const std::size_t n = std::min(bins, i + per_point) - i;
        out.push_back(first_bin_range_m +
                      (static_cast<double>(i) + 0.5 * static_cast<double>(n)) * bin_width_m);
    }
    return out;
}

std::size_t per_point_for(std::size_t bins, std::size_t max_points) {
    return std::max<std::size_t>(1, (bins + max_points - 1) / std::max<std::size_t>(1, max_points));
}

}  // namespace

void Instrument::remember_profile(const drivers::AcquiredProfile& p) {
    LastProfile last;
    last.profile = std::make_shared<const drivers::AcquiredProfile>(p);
    last.position_um = dev_->stage->snapshot(Axis::z).position_um;
    last.dark = op_ && op_->dark;
    last.kind = op_ ? op_->kind : OperationKind::acquire;
    json::object n;
    n["time"] = iso_time(p.end);
    n["position_um"] = optional_number(last.position_um);
    n["shots"] = p.shots;
    n["dark"] = last.dark;
    n["kind"] = to_string(last.kind);
    last_profile_ = std::move(last);
    emit("profile.acquired", std::move(n));
    // The data follow at most once a second: a page watching a fast series of acquisitions
    // gets the newest one each second, never the whole stream.
    throttled(profile_data_, &Instrument::send_profile_data);
}

void Instrument::throttled(Throttle& t, void (Instrument::*send)()) {
    if (t.waiting || shut_down_) return;
    const auto now = std::chrono::steady_clock::now();
    const auto next = t.sent + std::chrono::seconds(1);
    if (now >= next) {
        t.sent = now;
        (this->*send)();
        return;
    }
    if (!t.timer) t.timer = std::make_unique<asio::steady_timer>(io_);
    t.waiting = true;
    t.timer->expires_at(next);
    t.timer->async_wait([this, &t, send](boost::system::error_code ec) {
        t.waiting = false;
        if (ec || shut_down_) return;
        t.sent = std::chrono::steady_clock::now();
        (this->*send)();
    });
}

void Instrument::send_profile_data() {
    // Serialised once for every session that subscribed to it by name (the web pages).
    emit("profile.data", latest_profile(profile_data_points));
}

void Instrument::send_status_data() {
    emit("status.data", status());
    // Positions and pulse counts change without a notification while something moves or
    // fires: once a second more.
    if (op_ || !motions_.empty() || dev_->trigger->status().firing) status_changed();
}

json::object Instrument::latest_profile(std::size_t max_points) const {
    json::object r;
    r["available"] = last_profile_.has_value();
    if (!last_profile_) return r;
    const drivers::AcquiredProfile& p = *last_profile_->profile;
    const std::vector<drivers::ChannelProfile> channels = channels_of(p);
    std::size_t bins = 0;
    for (const auto& c : channels) bins = std::max(bins, c.values.size());
    const std::size_t per_point = per_point_for(bins, max_points);
    r["time"] = iso_time(p.end);
    r["position_um"] = optional_number(last_profile_->position_um);
    r["shots"] = p.shots;
    r["dark"] = last_profile_->dark;
    r["kind"] = to_string(last_profile_->kind);
    r["bin_width_m"] = p.bin_width_m;
    r["first_bin_range_m"] = p.first_bin_range_m;
    r["bins"] = bins;
    r["decimation"] = per_point;
    r["range_m"] = point_ranges(bins, per_point, p.first_bin_range_m, p.bin_width_m);
    json::array out;
    for (const auto& c : channels) {
        json::object o;
        o["name"] = c.name;
        o["kind"] = c.photon_counting ? "photon_counting" : "analog";
        o["unit"] = c.photon_counting ? "counts" : "mV";
        o["values"] = averaged(c.values, per_point);
        // The background: the last eighth of the record, as the focus fit takes it by
        // default (its window holds no signal).
        const std::size_t n = c.values.size();
        const std::size_t from = n - n / 8;
        double mean = 0.0;
        double sq = 0.0;
        for (std::size_t i = from; i < n; ++i) mean += c.values[i];
        const double count = static_cast<double>(n - from);
        if (count > 0) mean /= count;
        for (std::size_t i = from; i < n; ++i) sq += (c.values[i] - mean) * (c.values[i] - mean);
        o["background"] = count > 0 ? finite_or_null(mean) : json::value(nullptr);
        o["background_sigma"] =
            count > 1 ? finite_or_null(std::sqrt(sq / (count - 1))) : json::value(nullptr);
        out.push_back(std::move(o));
    }
    r["channels"] = std::move(out);
    return r;
}

json::object Instrument::profile_summary(const std::vector<double>& ranges_m) const {
    json::object r;
    if (!last_profile_) return r;
    const drivers::AcquiredProfile& p = *last_profile_->profile;
    r["profile_time"] = iso_time(p.end);
    r["kind"] = to_string(last_profile_->kind);
    r["shots"] = p.shots;
    r["dark"] = last_profile_->dark;
    r["position_um"] = optional_number(last_profile_->position_um);
    r["ranges_m"] = json::value_from(ranges_m);
    json::array out;
    for (const auto& c : channels_of(p)) {
        json::object o;
        o["name"] = c.name;
        o["unit"] = c.photon_counting ? "counts" : "mV";
        const std::size_t n = c.values.size();
        const std::size_t from = n - n / 8;  // the background window, as profile.latest's
        double mean = 0.0;
        for (std::size_t i = from; i < n; ++i) mean += c.values[i];
        o["background"] = n > from ? finite_or_null(mean / static_cast<double>(n - from))
                                   : json::value(nullptr);
        json::array signal;
        for (const double range : ranges_m) {
            const double at = (range - p.first_bin_range_m) / p.bin_width_m;
            if (!(at >= 0.0) || !(at < static_cast<double>(n))) {
                signal.emplace_back(nullptr);
                continue;
            }
            const auto centre = static_cast<std::size_t>(at);
            const std::size_t lo = centre >= 2 ? centre - 2 : 0;
            const std::size_t hi = std::min(n, centre + 3);
            double sum = 0.0;
            for (std::size_t i = lo; i < hi; ++i) sum += c.values[i];
            signal.push_back(finite_or_null(sum / static_cast<double>(hi - lo)));
        }
        o["signal"] = std::move(signal);
        out.push_back(std::move(o));
    }
    r["channels"] = std::move(out);
    return r;
}

void Instrument::remember_scan(const model::FocusFit& fit) {
    if (!op_ || op_->profiles.empty() || fit.profiles.size() != op_->profiles.size()) return;
    LastScan scan;
    scan.profiles = op_->profiles;
    scan.fit = fit;
    scan.time = now_iso();
    scan.operation = op_->kind == OperationKind::align ? "align" : "calibrate";
    scan.channel = cfg_.calibration.channel;
    if (last_profile_) {  // the scan's last profile: the name of the channel it fitted
        try {
            scan.channel = select_channel(*last_profile_->profile, cfg_.calibration.channel).name;
        } catch (const std::invalid_argument&) {
        }
    }
    last_scan_ = std::move(scan);
    // Serialised once for every session that subscribed to it by name (the web pages).
    emit("focus.scan", last_scan(profile_data_points));
}

json::object Instrument::last_scan(std::size_t max_points) const {
    json::object r;
    r["available"] = last_scan_.has_value();
    if (!last_scan_) return r;
    const LastScan& s = *last_scan_;
    const model::FocusFit& f = s.fit;
    const model::Profile& first = s.profiles.front();
    const bool counting = first.kind == model::DetectorKind::photon_counting;
    r["time"] = s.time;
    r["operation"] = s.operation;
    r["channel"] = s.channel.empty() ? json::value(nullptr) : json::value(s.channel);
    r["unit"] = counting ? "counts" : "mV";
    r["s0_um"] = f.s0_um;
    r["sigma_um"] = f.sigma_um;
    r["verdict"] = model::to_string(f.verdict);
    r["reason"] = f.reason;
    r["chi2_per_dof"] = f.chi2_dof;
    const std::size_t n = f.window_bins.size();
    const std::size_t per_point = per_point_for(n, max_points);
    json::array ranges;
    for (std::size_t i = 0; i < n; i += per_point) {
        const std::size_t end = std::min(n, i + per_point);
        double sum = 0.0;
        for (std::size_t j = i; j < end; ++j)
            sum += first.first_bin_range_m +
                   (static_cast<double>(f.window_bins[j]) + 0.5) * first.bin_width_m;
        ranges.push_back(sum / static_cast<double>(end - i));
    }
    r["range_m"] = std::move(ranges);
    r["decimation"] = per_point;
    json::array positions;
    for (std::size_t k = 0; k < s.profiles.size(); ++k) {
        const model::Profile& p = s.profiles[k];
        const model::FocusProfileFit& pf = f.profiles[k];
        std::vector<double> measured(n);
        for (std::size_t j = 0; j < n; ++j)
            measured[j] = f.window_bins[j] < p.values.size() ? p.values[f.window_bins[j]] : 0.0;
        json::object o;
        o["position_um"] = p.stage_position_um;
        o["q_um"] = pf.q_m * 1e6;
        o["scale"] = pf.scale;
        o["background"] = pf.background;
        o["shots"] = p.shots;
        o["measured"] = averaged(measured, per_point);
        o["model"] = averaged(pf.expected, per_point);
        positions.push_back(std::move(o));
    }
    r["positions"] = std::move(positions);
    return r;
}

void Instrument::remember_monitor_cycle(const model::FocusFit& fit, double drift_um) {
    json::object c;
    c["time"] = now_iso();
    c["s0_um"] = fit.s0_um;
    c["sigma_um"] = fit.sigma_um;
    c["verdict"] = model::to_string(fit.verdict);
    c["drift_um"] = drift_um;
    c["drift_up"] = monitor_.drift_up_statistic();
    c["drift_down"] = monitor_.drift_down_statistic();
    c["lateral"] = monitor_.lateral_statistic();
    monitor_history_.push_back(c);
    while (monitor_history_.size() > monitor_history_length) monitor_history_.pop_front();
    json::object thresholds;
    thresholds["drift"] = monitor_.drift_threshold_h();
    thresholds["lateral"] = monitor_.lateral_threshold_h();
    c["thresholds"] = std::move(thresholds);
    emit("monitor.cycle", std::move(c));
}

}  // namespace lidar::daemon
