#include "persistence.hpp"

#include <lidar/config/text_file.hpp>

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <boost/json.hpp>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <stdexcept>
#include <system_error>
#include <utility>

namespace lidar::daemon {

namespace json = boost::json;
namespace fs = std::filesystem;

namespace {

constexpr const char* calibrations_file = "calibrations.json";
constexpr const char* stage_file = "stage.json";

[[noreturn]] void throw_errno(int error, const std::string& what) {
    throw std::system_error(error, std::generic_category(), what);
}

// Owns one POSIX file descriptor.
class UniqueFd {
  public:
    explicit UniqueFd(int fd = -1) noexcept : fd_(fd) {}
    UniqueFd(const UniqueFd&) = delete;
    UniqueFd& operator=(const UniqueFd&) = delete;
    UniqueFd(UniqueFd&& other) noexcept : fd_(std::exchange(other.fd_, -1)) {}
    UniqueFd& operator=(UniqueFd&& other) noexcept {
        if (this != &other) {
            reset();
            fd_ = std::exchange(other.fd_, -1);
        }
        return *this;
    }
    ~UniqueFd() { reset(); }

    [[nodiscard]] int get() const noexcept { return fd_; }
    explicit operator bool() const noexcept { return fd_ >= 0; }
    void reset() noexcept {
        if (fd_ >= 0) {
            ::close(fd_);
            fd_ = -1;
        }
    }
    // close(2) with its error reported (a deferred write error can surface here).
    int close() noexcept {
        const int rc = ::close(std::exchange(fd_, -1));
        return rc == 0 ? 0 : errno;
    }

  private:
    int fd_;
};

fs::path directory_of(const fs::path& path) {
    fs::path dir = path.parent_path();
    return dir.empty() ? fs::path(".") : dir;
}

// fsync of a directory, so that a rename or link in it is durable. EINVAL (a file system
// that cannot sync directories) is not an error.
void sync_directory(const fs::path& dir, const fs::path& for_path) {
    UniqueFd fd(::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC));
    if (!fd) {
        throw_errno(errno, "write " + for_path.string() + ": open directory " + dir.string());
    }
    if (::fsync(fd.get()) != 0 && errno != EINVAL) {
        throw_errno(errno, "write " + for_path.string() + ": fsync directory " + dir.string());
    }
}

// A finished (written, fsync'ed, closed) temporary file next to its target. Removed by the
// destructor unless released.
class TemporaryFile {
  public:
    TemporaryFile(const fs::path& target, std::string_view contents) : target_(target) {
        static std::atomic<unsigned> counter{0};
        const fs::path dir = directory_of(target);
        UniqueFd fd;
        for (int attempt = 0; attempt < 100 && !fd; ++attempt) {
            path_ = dir / ("." + target.filename().string() + ".tmp." + std::to_string(::getpid()) +
                           "." + std::to_string(counter++));
            fd = UniqueFd(::open(path_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644));
            if (!fd && errno != EEXIST) {
                throw_errno(errno, "write " + target.string() + ": create temporary file " +
                                       path_.string());
            }
        }
        if (!fd) {
            throw_errno(EEXIST,
                        "write " + target.string() + ": create temporary file in " + dir.string());
        }
        owned_ = true;
        const char* data = contents.data();
        std::size_t left = contents.size();
        while (left > 0) {
            const ssize_t n = ::write(fd.get(), data, left);
            if (n < 0) {
                if (errno == EINTR) continue;
                fail(errno, "write " + path_.string());
            }
            data += n;
            left -= static_cast<std::size_t>(n);
        }
        if (::fsync(fd.get()) != 0) fail(errno, "fsync " + path_.string());
        if (const int error = fd.close(); error != 0) fail(error, "close " + path_.string());
    }
    TemporaryFile(const TemporaryFile&) = delete;
    TemporaryFile& operator=(const TemporaryFile&) = delete;
    ~TemporaryFile() { remove(); }

    [[nodiscard]] const fs::path& path() const noexcept { return path_; }
    void remove() noexcept {
        if (owned_) ::unlink(path_.c_str());
        owned_ = false;
    }
    void release() noexcept { owned_ = false; }

  private:
    [[noreturn]] void fail(int error, const std::string& step) {
        remove();
        throw_errno(error, "write " + target_.string() + ": " + step);
    }

    fs::path target_;
    fs::path path_;
    bool owned_ = false;
};

// --- JSON encoding -------------------------------------------------------------------

// Thrown for content that is not what this module writes; load() turns it into a problem.
struct Corrupt : std::runtime_error {
    using std::runtime_error::runtime_error;
};

json::value number(double x) {
    if (std::isfinite(x)) return json::value(x);
    return json::value(nullptr);
}

// Keys that earlier versions wrote under another name (docs/GLOSSARY.md): a file of theirs
// still loads; what is written uses the new name only.
constexpr std::pair<std::string_view, std::string_view> kRenamedKeys[] = {
    {"time", "time_iso"},
    {"position_um", "stage_position_um"},
};

const json::value& field(const json::object& object, std::string_view key,
                         const std::string& where) {
    auto it = object.find(key);
    if (it == object.end()) {
        for (const auto& [now, before] : kRenamedKeys) {
            if (now == key) it = object.find(before);
        }
    }
    if (it == object.end()) {
        throw Corrupt(where + ": missing field \"" + std::string(key) + "\"");
    }
    return it->value();
}

std::string where_key(const std::string& where, std::string_view key) {
    return where + "." + std::string(key);
}

double get_double(const json::object& object, std::string_view key, const std::string& where) {
    const json::value& v = field(object, key, where);
    if (v.is_null()) return std::numeric_limits<double>::quiet_NaN();
    if (!v.is_number()) throw Corrupt(where_key(where, key) + ": not a number");
    return v.to_number<double>();
}

std::uint64_t get_uint64(const json::object& object, std::string_view key,
                         const std::string& where) {
    const json::value& v = field(object, key, where);
    json::error_code ec;
    const auto x = v.to_number<std::uint64_t>(ec);
    if (ec) throw Corrupt(where_key(where, key) + ": not an unsigned integer");
    return x;
}

bool get_bool(const json::object& object, std::string_view key, const std::string& where) {
    const json::value& v = field(object, key, where);
    if (!v.is_bool()) throw Corrupt(where_key(where, key) + ": not true or false");
    return v.get_bool();
}

std::string get_string(const json::object& object, std::string_view key, const std::string& where) {
    const json::value& v = field(object, key, where);
    if (!v.is_string()) throw Corrupt(where_key(where, key) + ": not a string");
    return std::string(v.get_string());
}

const json::array& get_array(const json::object& object, std::string_view key,
                             const std::string& where) {
    const json::value& v = field(object, key, where);
    if (!v.is_array()) throw Corrupt(where_key(where, key) + ": not an array");
    return v.get_array();
}

const json::object& as_object(const json::value& v, const std::string& where) {
    if (!v.is_object()) throw Corrupt(where + ": not an object");
    return v.get_object();
}

// Parses a whole file and checks its "format"; returns the top-level object.
json::object parse_document(const std::string& text) {
    json::error_code ec;
    json::value root = json::parse(text, ec);
    if (ec) throw Corrupt("not valid JSON (" + ec.message() + ")");
    if (!root.is_object()) throw Corrupt("not a JSON object");
    json::object& object = root.get_object();
    const auto it = object.find("format");
    if (it == object.end()) throw Corrupt("missing field \"format\"");
    json::error_code number_ec;
    const auto fmt = it->value().to_number<std::int64_t>(number_ec);
    if (number_ec) throw Corrupt("field \"format\" is not an integer");
    if (fmt != StateStore::format) {
        throw Corrupt("unknown format " + std::to_string(fmt) + " (this daemon reads format " +
                      std::to_string(StateStore::format) + ")");
    }
    return std::move(object);
}

json::array numbers(const std::vector<double>& v) {
    json::array a;
    a.reserve(v.size());
    for (const double x : v) a.push_back(number(x));
    return a;
}

std::vector<double> get_numbers(const json::object& o, std::string_view key,
                                const std::string& where) {
    const json::array& a = get_array(o, key, where);
    std::vector<double> out;
    out.reserve(a.size());
    for (std::size_t i = 0; i < a.size(); ++i) {
        const json::value& p = a[i];
        if (p.is_null()) {
            out.push_back(std::numeric_limits<double>::quiet_NaN());
        } else if (p.is_number()) {
            out.push_back(p.to_number<double>());
        } else {
            throw Corrupt(where_key(where, key) + "[" + std::to_string(i) + "]: not a number");
        }
    }
    return out;
}

json::object encode(const AlignmentRecord& a) {
    json::array rounds;
    for (const AlignRound& r : a.rounds) {
        rounds.push_back(json::object{
            {"actuator_x_um", number(r.actuator_x)},   {"actuator_y_um", number(r.actuator_y)},
            {"lateral_x_um", number(r.offset_x_um)}, {"lateral_y_um", number(r.offset_y_um)},
            {"sigma_um", number(r.sigma_um)},       {"residual_um", number(r.residual_um)},
            {"s0_um", number(r.s0_um)},             {"moved_x_um", number(r.moved_x)},
            {"moved_y_um", number(r.moved_y)}});
    }
    return json::object{{"actuator", a.actuator},
                        {"verdict", a.verdict},
                        {"reason", a.reason},
                        {"limit_um", number(a.limit_um)},
                        {"residual_um", number(a.residual_um)},
                        {"residual_sigma_um", number(a.residual_sigma_um)},
                        {"rounds", std::move(rounds)},
                        {"capture_ranges_m", numbers(a.capture_ranges_m)},
                        {"capture_before", numbers(a.capture_before)},
                        {"capture_after", numbers(a.capture_after)}};
}

AlignmentRecord decode_alignment(const json::value& v, const std::string& where) {
    const json::object& o = as_object(v, where);
    AlignmentRecord a;
    a.actuator = get_string(o, "actuator", where);
    a.verdict = get_string(o, "verdict", where);
    a.reason = get_string(o, "reason", where);
    a.limit_um = get_double(o, "limit_um", where);
    a.residual_um = get_double(o, "residual_um", where);
    a.residual_sigma_um = get_double(o, "residual_sigma_um", where);
    const json::array& rounds = get_array(o, "rounds", where);
    for (std::size_t i = 0; i < rounds.size(); ++i) {
        const std::string w = where + ".rounds[" + std::to_string(i) + "]";
        const json::object& ro = as_object(rounds[i], w);
        AlignRound r;
        r.actuator_x = get_double(ro, "actuator_x_um", w);
        r.actuator_y = get_double(ro, "actuator_y_um", w);
        r.offset_x_um = get_double(ro, "lateral_x_um", w);
        r.offset_y_um = get_double(ro, "lateral_y_um", w);
        r.sigma_um = get_double(ro, "sigma_um", w);
        r.residual_um = get_double(ro, "residual_um", w);
        r.s0_um = get_double(ro, "s0_um", w);
        r.moved_x = get_double(ro, "moved_x_um", w);
        r.moved_y = get_double(ro, "moved_y_um", w);
        a.rounds.push_back(r);
    }
    a.capture_ranges_m = get_numbers(o, "capture_ranges_m", where);
    a.capture_before = get_numbers(o, "capture_before", where);
    a.capture_after = get_numbers(o, "capture_after", where);
    return a;
}

json::object encode(const CalibrationRecord& r) {
    json::array positions = numbers(r.positions_um);
    json::object o{
        {"time", r.time_iso},
        {"s0_um", number(r.s0_um)},
        {"sigma_um", number(r.sigma_um)},
        {"verdict", r.verdict},
        {"ok", r.ok},
        {"chi2_per_dof", number(r.chi2_per_dof)},
        {"target", r.target},
        {"target_q_um", number(r.target_q_um)},
        {"target_position_um", number(r.target_position_um)},
        {"positions_um", std::move(positions)},
        {"shots_per_position", r.shots_per_position},
        {"duration_s", number(r.duration_s)},
        {"position_um", number(r.stage_position_um)},
        {"operation", r.operation},
        {"lateral_offset_um", number(r.lateral_offset_um)},
        {"lateral_sigma_um", number(r.lateral_sigma_um)},
        {"lateral_upper_um", number(r.lateral_upper_um)},
    };
    if (r.alignment) o["alignment"] = encode(*r.alignment);
    return o;
}

CalibrationRecord decode_calibration(const json::value& v, const std::string& where) {
    const json::object& o = as_object(v, where);
    CalibrationRecord r;
    r.time_iso = get_string(o, "time", where);
    r.s0_um = get_double(o, "s0_um", where);
    r.sigma_um = get_double(o, "sigma_um", where);
    r.verdict = get_string(o, "verdict", where);
    r.ok = get_bool(o, "ok", where);
    r.chi2_per_dof = get_double(o, "chi2_per_dof", where);
    r.target = get_string(o, "target", where);
    r.target_q_um = get_double(o, "target_q_um", where);
    r.target_position_um = get_double(o, "target_position_um", where);
    r.positions_um = get_numbers(o, "positions_um", where);
    r.shots_per_position = get_uint64(o, "shots_per_position", where);
    r.duration_s = get_double(o, "duration_s", where);
    r.stage_position_um = get_double(o, "position_um", where);
    // Fields added with focus.align: optional, so that older files still read.
    if (o.contains("operation")) r.operation = get_string(o, "operation", where);
    if (o.contains("lateral_offset_um")) {
        r.lateral_offset_um = get_double(o, "lateral_offset_um", where);
        r.lateral_sigma_um = get_double(o, "lateral_sigma_um", where);
        r.lateral_upper_um = get_double(o, "lateral_upper_um", where);
    }
    if (const auto* a = o.if_contains("alignment"))
        r.alignment = decode_alignment(*a, where + ".alignment");
    return r;
}

json::object encode(const StageReference& s) {
    return json::object{
        {"axis", s.axis},
        {"position_um", number(s.position_um)},
        {"homed", s.homed},
        {"time", s.time_iso},
    };
}

StageReference decode_stage(const json::value& v, const std::string& where) {
    const json::object& o = as_object(v, where);
    StageReference s;
    s.axis = get_string(o, "axis", where);
    s.position_um = get_double(o, "position_um", where);
    s.homed = get_bool(o, "homed", where);
    s.time_iso = get_string(o, "time", where);
    return s;
}

// {"format":1,"<key>":[ one element per line ]}: valid JSON that diffs and greps well.
template <class T>
std::string encode_document(std::string_view key, const std::vector<T>& items) {
    std::string text =
        "{\"format\":" + std::to_string(StateStore::format) + ",\"" + std::string(key) + "\":[";
    for (std::size_t i = 0; i < items.size(); ++i) {
        text += i == 0 ? "\n" : ",\n";
        text += json::serialize(encode(items[i]));
    }
    text += "\n]}\n";
    return text;
}

std::string utc_stamp(std::chrono::system_clock::time_point t) {
    using namespace std::chrono;
    const auto day = floor<days>(t);
    const year_month_day ymd{day};
    const hh_mm_ss<seconds> hms{floor<seconds>(t - day)};
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%04d%02u%02uT%02d%02d%02dZ", static_cast<int>(ymd.year()),
                  static_cast<unsigned>(ymd.month()), static_cast<unsigned>(ymd.day()),
                  static_cast<int>(hms.hours().count()), static_cast<int>(hms.minutes().count()),
                  static_cast<int>(hms.seconds().count()));
    return buffer;
}

// Renames a corrupt file to "<name>.corrupt-<UTC time>[-n]", never replacing an earlier
// copy. Returns the new path. Throws std::system_error if it cannot.
fs::path move_aside(const fs::path& path) {
    const std::string base =
        path.string() + ".corrupt-" + utc_stamp(std::chrono::system_clock::now());
    fs::path target = base;
    for (int n = 2; fs::exists(target); ++n) target = base + "-" + std::to_string(n);
    if (::rename(path.c_str(), target.c_str()) != 0) {
        throw_errno(errno, "keep corrupt " + path.string() + " aside as " + target.string());
    }
    sync_directory(directory_of(path), target);
    return target;
}

// Loads one state file: nullopt if it is missing; moves a corrupt one aside and reports it.
template <class Decode>
auto load_document(const fs::path& path, std::string_view key, Decode decode,
                   std::vector<std::string>& problems)
    -> std::vector<decltype(decode(json::value{}, std::string{}))> {
    using Item = decltype(decode(json::value{}, std::string{}));
    const std::optional<std::string> text = read_file_if_exists(path, max_state_file_bytes);
    if (!text) return {};
    try {
        const json::object root = parse_document(*text);
        const json::array& array = get_array(root, key, "document");
        std::vector<Item> items;
        items.reserve(array.size());
        for (std::size_t i = 0; i < array.size(); ++i) {
            items.push_back(decode(array[i], std::string(key) + "[" + std::to_string(i) + "]"));
        }
        return items;
    } catch (const Corrupt& e) {
        const fs::path kept = move_aside(path);
        problems.push_back(path.string() + ": " + e.what() + "; kept as " + kept.string());
        return {};
    }
}

}  // namespace

// --- free functions ------------------------------------------------------------------

void write_file_atomically(const fs::path& path, std::string_view contents) {
    TemporaryFile tmp(path, contents);
    if (::rename(tmp.path().c_str(), path.c_str()) != 0) {
        const int error = errno;
        tmp.remove();
        throw_errno(error, "write " + path.string() + ": rename " + tmp.path().string());
    }
    tmp.release();
    sync_directory(directory_of(path), path);
}

bool create_file_atomically(const fs::path& path, std::string_view contents) {
    TemporaryFile tmp(path, contents);
    if (::link(tmp.path().c_str(), path.c_str()) != 0) {
        const int error = errno;
        tmp.remove();
        if (error == EEXIST) return false;
        throw_errno(error, "write " + path.string() + ": link " + tmp.path().string());
    }
    tmp.remove();
    sync_directory(directory_of(path), path);
    return true;
}

std::optional<std::string> read_file_if_exists(const fs::path& path, std::size_t max_bytes) {
    return config::read_regular_file_if_exists(path, max_bytes);
}

std::size_t remove_stale_temporaries(const fs::path& dir) {
    std::size_t removed = 0;
    std::error_code ec;
    for (const auto& entry : fs::directory_iterator(dir, ec)) {
        const std::string name = entry.path().filename().string();
        // ".<target>.tmp.<pid>.<n>", as TemporaryFile names them.
        if (name.size() < 2 || name[0] != '.' || name.find(".tmp.") == std::string::npos) continue;
        std::error_code type_ec;
        if (!entry.is_regular_file(type_ec)) continue;
        if (::unlink(entry.path().c_str()) == 0) ++removed;
    }
    return removed;
}

StateDirLock::StateDirLock(const fs::path& dir) {
    const fs::path path = dir / ".lock";
    fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW | O_NONBLOCK, 0640);
    if (fd_ < 0) throw_errno(errno, "state directory " + dir.string() + ": lock file " + path.string());
    struct stat st {};
    if (::fstat(fd_, &st) != 0 || !S_ISREG(st.st_mode)) {
        ::close(fd_);
        throw std::runtime_error("state directory " + dir.string() + ": " + path.string() +
                                 " is not a regular file");
    }
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
        const int error = errno;
        char holder[32] = {};
        const ssize_t n = ::pread(fd_, holder, sizeof holder - 1, 0);
        ::close(fd_);
        fd_ = -1;
        if (error == EWOULDBLOCK) {
            std::string pid(holder, n > 0 ? static_cast<std::size_t>(n) : 0);
            while (!pid.empty() && (pid.back() == '\n' || pid.back() == ' ')) pid.pop_back();
            throw std::runtime_error("state directory " + dir.string() +
                                     " is in use by another lidar-focusd" +
                                     (pid.empty() ? std::string() : " (pid " + pid + ")"));
        }
        throw_errno(error, "state directory " + dir.string() + ": lock " + path.string());
    }
    const std::string pid = std::to_string(::getpid()) + "\n";
    if (::ftruncate(fd_, 0) == 0) (void)!::pwrite(fd_, pid.data(), pid.size(), 0);
}

StateDirLock::~StateDirLock() {
    if (fd_ >= 0) ::close(fd_);
}

// --- StateStore ----------------------------------------------------------------------

StateStore::StateStore(fs::path dir) : dir_(std::move(dir)) {
    std::error_code ec;
    if (fs::exists(dir_, ec)) {
        if (!fs::is_directory(dir_, ec)) {
            throw std::runtime_error("state directory " + dir_.string() +
                                     ": exists and is not a directory");
        }
        return;
    }
    fs::create_directories(dir_, ec);
    if (ec) {
        throw std::runtime_error("state directory " + dir_.string() +
                                 ": cannot create it: " + ec.message());
    }
    fs::permissions(dir_, fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec,
                    fs::perm_options::replace, ec);
    if (ec) {
        throw std::runtime_error("state directory " + dir_.string() +
                                 ": cannot set mode 0750: " + ec.message());
    }
}

std::vector<CalibrationRecord> StateStore::load_history(std::vector<std::string>& problems) {
    std::vector<CalibrationRecord> history =
        load_document(dir_ / calibrations_file, "calibrations", decode_calibration, problems);
    if (history.size() > max_history) {
        history.erase(history.begin(),
                      history.begin() + static_cast<std::ptrdiff_t>(history.size() - max_history));
    }
    return history;
}

StateStore::Loaded StateStore::load() {
    Loaded loaded;
    loaded.stale_temporaries = remove_stale_temporaries(dir_) +
                               remove_stale_temporaries(dir_ / "profiles");
    loaded.problems = pending_problems_;
    loaded.history = load_history(loaded.problems);
    history_ = loaded.history;
    history_loaded_ = true;
    loaded.stage = load_document(dir_ / stage_file, "axes", decode_stage, loaded.problems);
    pending_problems_.clear();  // reported now
    return loaded;
}

void StateStore::append_calibration(const CalibrationRecord& record) {
    add_calibration(record);
    flush();
}

void StateStore::add_calibration(const CalibrationRecord& record) {
    if (!history_loaded_) {
        history_ = load_history(pending_problems_);
        history_loaded_ = true;
    }
    history_.push_back(record);
    if (history_.size() > max_history)
        history_.erase(history_.begin(),
                       history_.begin() + static_cast<std::ptrdiff_t>(history_.size() - max_history));
    unsaved_ = true;
}

void StateStore::flush() {
    if (!unsaved_) return;
    write_file_atomically(dir_ / calibrations_file, encode_document("calibrations", history_));
    unsaved_ = false;
}

void StateStore::save_stage(const std::vector<StageReference>& axes) {
    write_file_atomically(dir_ / stage_file, encode_document("axes", axes));
}

}  // namespace lidar::daemon
