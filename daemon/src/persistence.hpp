#pragma once
// Persistence of lidar-focusd under its state directory: the calibration history
// (calibrations.json) and the stage reference (stage.json), and the atomic whole-file write
// that every file the daemon produces goes through.
//
// Files: JSON objects with "format": 1. A file that does not parse, has another format
// number, or lacks a field is corrupt: load() renames it to "<name>.corrupt-<UTC time>"
// (never overwritten, never deleted), reports it in Loaded::problems and continues with
// empty state for that file. Fields the reader does not know are ignored. Non-finite
// numbers (a failed fit's chi2) are stored as null and read back as NaN.
//
// Durability: every write is a temporary file in the same directory, written, fsync'ed,
// renamed over the target, then the directory fsync'ed. A reader (or a crash) sees the old
// file or the new one, never a mix.
//
// Positions read back here say where the stage was when the daemon last saved them; the
// daemon restores them only as untrusted. This module just returns them.
//
// Threads: StateStore is not thread-safe; the daemon calls it from its event-loop thread.
// The free functions may be called from any thread.
// Errors: exceptions (this is set-up and bookkeeping, not the acquisition path). I/O
// failures throw std::system_error (a std::runtime_error) whose what() names the path and
// carries the errno text.
#include <cstdint>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace lidar::daemon {

// One lateral scan of focus.align: the offset it measured (decentre-equivalent, relative to
// the actuator's zero) and the centring move that followed (NaN: none).
struct AlignRound {
    double actuator_x = 0.0;  // the scan's centre, actuator units (um or urad)
    double actuator_y = 0.0;
    double offset_x_um = 0.0;  // e_0, from the lateral fit
    double offset_y_um = 0.0;
    double sigma_um = 0.0;      // of |e| at the scan's centre
    double residual_um = 0.0;   // |e| at the scan's centre
    double s0_um = 0.0;         // the lateral fit's s0
    double moved_x = 0.0;       // where the actuator was sent (NaN: no move)
    double moved_y = 0.0;
};

// What focus.align did and found.
struct AlignmentRecord {
    std::string actuator;  // "fiber-stage", "steering-mirror", "none"
    std::string verdict;   // "aligned", "not_converged", "at_limit", "not_constrained", "no_actuator"
    std::string reason;
    double limit_um = 0.0;             // the limit that applied: max(limit_um, 2 sigma)
    double residual_um = 0.0;          // the last measured offset (NaN: none measured)
    double residual_sigma_um = 0.0;
    std::vector<AlignRound> rounds;
    // The model's capture efficiency at a few ranges for the first and the last measured
    // offset, at the operating point.
    std::vector<double> capture_ranges_m;
    std::vector<double> capture_before;
    std::vector<double> capture_after;
};

// One focus calibration as the daemon recorded it (units in the names; times ISO 8601 UTC).
struct CalibrationRecord {
    std::string time_iso;
    double s0_um = 0.0;     // fitted best-focus stage position
    double sigma_um = 0.0;  // its standard uncertainty
    std::string verdict;    // the estimator's verdict text
    bool ok = false;
    double chi2_per_dof = 0.0;
    std::string target;  // name of the calibration target
    double target_q_um = 0.0;
    double target_position_um = 0.0;
    std::vector<double> positions_um;  // scan positions, in scan order
    std::uint64_t shots_per_position = 0;
    double duration_s = 0.0;
    double stage_position_um = 0.0;  // where the stage was left afterwards
    std::string operation = "calibrate";  // "calibrate" or "align"
    // The z scan's estimate of the lateral offset's size (decentre-equivalent, um; NaN: none).
    double lateral_offset_um = std::numeric_limits<double>::quiet_NaN();
    double lateral_sigma_um = std::numeric_limits<double>::quiet_NaN();
    double lateral_upper_um = std::numeric_limits<double>::quiet_NaN();
    std::optional<AlignmentRecord> alignment;  // focus.align only
};

struct StageReference {
    std::string axis;
    double position_um = 0.0;
    bool homed = false;
    std::string time_iso;
};

class StateStore {
  public:
    static constexpr std::size_t max_history = 1000;  // newest records kept
    static constexpr int format = 1;                  // the "format" field written and accepted

    // Creates dir (mode 0750, parents as needed) if it is missing. Throws
    // std::runtime_error naming dir if it cannot, or if dir exists and is not a directory.
    explicit StateStore(std::filesystem::path dir);

    struct Loaded {
        std::vector<CalibrationRecord> history;  // oldest first
        std::vector<StageReference> stage;
        // One message per corrupt file: "<path>: <what was wrong>; kept as <new path>".
        std::vector<std::string> problems;
        // Temporary files of interrupted writes (".stage.json.tmp.<pid>.<n>") removed.
        std::size_t stale_temporaries = 0;
    };
    // Removes the temporaries that interrupted writes left (the daemon holds the state
    // directory's lock, so none is being written), then loads both files. Missing files are empty state; a corrupt one is moved aside (see
    // the file comment). Throws std::runtime_error only when a file exists but cannot be
    // read or moved aside.
    Loaded load();

    // Appends to the history (loading it first if load() has not been called), keeps the
    // newest max_history records and rewrites calibrations.json atomically. Throws
    // std::runtime_error on I/O failure (a full disk): the old file stays intact and the
    // record stays in the in-memory history, unsaved, so that flush() or the next append
    // writes it. Nothing appended is dropped.
    void append_calibration(const CalibrationRecord& record);
    // The first half of append_calibration: into the in-memory history, unsaved, no I/O
    // (the history file is read first if it has not been). Throws only if that read does.
    void add_calibration(const CalibrationRecord& record);
    // Writes the history if a record is unsaved; nothing otherwise. Throws as above.
    void flush();
    [[nodiscard]] bool unsaved() const noexcept { return unsaved_; }

    // Rewrites stage.json atomically with these axes. Throws std::runtime_error on I/O
    // failure (the old file stays intact).
    void save_stage(const std::vector<StageReference>& axes);

    [[nodiscard]] const std::filesystem::path& dir() const noexcept { return dir_; }

  private:
    std::vector<CalibrationRecord> load_history(std::vector<std::string>& problems);

    std::filesystem::path dir_;
    bool history_loaded_ = false;
    bool unsaved_ = false;  // history_ holds a record calibrations.json does not
    std::vector<CalibrationRecord> history_;
    // Problems found by an append_calibration() that had to load first; the next load()
    // reports them.
    std::vector<std::string> pending_problems_;
};

// An exclusive lock on the state directory (flock on "<dir>/.lock", which holds the pid of
// the holder), kept for the object's lifetime: two daemons never share a state directory,
// and the one that starts second stops before it touches a device. Throws
// std::runtime_error naming the directory (and the holder's pid) when another process holds
// it, or the lock file cannot be made. The lock goes with the process, even on kill -9.
class StateDirLock {
  public:
    explicit StateDirLock(const std::filesystem::path& dir);
    ~StateDirLock();
    StateDirLock(const StateDirLock&) = delete;
    StateDirLock& operator=(const StateDirLock&) = delete;

  private:
    int fd_ = -1;
};

// Atomic whole-file write: a temporary file in path's directory, write, fsync, rename onto
// path, fsync of the directory. Replaces an existing file. Throws std::system_error naming
// path and the errno text; on failure the temporary file is removed and an existing file
// at path is untouched. New files get mode 0644 (less the umask).
void write_file_atomically(const std::filesystem::path& path, std::string_view contents);

// As write_file_atomically, but never replaces: the finished temporary file is hard-linked
// to path (link(2) fails if path exists), so two writers cannot both claim one name.
// Returns false, and leaves nothing behind, when path already exists.
[[nodiscard]] bool create_file_atomically(const std::filesystem::path& path,
                                          std::string_view contents);

// The largest state file read back (1000 calibrations are about 0.5 MB).
inline constexpr std::size_t max_state_file_bytes = 16U << 20U;

// The whole content of path, or nullopt if it does not exist. Only a regular file of at
// most max_bytes is read (never a directory, FIFO or device): anything else throws
// config::FileError (a std::runtime_error) naming path.
std::optional<std::string> read_file_if_exists(const std::filesystem::path& path,
                                               std::size_t max_bytes = max_state_file_bytes);

// Removes the temporary files that interrupted atomic writes left in dir
// (".<name>.tmp.<pid>.<n>"). Returns how many. Never throws.
std::size_t remove_stale_temporaries(const std::filesystem::path& dir);

}  // namespace lidar::daemon
