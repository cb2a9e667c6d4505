#include "persistence.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <functional>
#include <limits>
#include <stdexcept>

#include "test_support.hpp"

namespace lidar::daemon {
namespace {

namespace fs = std::filesystem;
using test::entries;
using test::ScratchDir;
using test::slurp;
using test::spit;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::StartsWith;

CalibrationRecord record(int n) {
    CalibrationRecord r;
    r.time_iso = "2026-03-15T12:" + std::to_string(10 + n % 50) + ":00Z#" + std::to_string(n);
    r.s0_um = 12345.678 + n;
    r.sigma_um = 0.1 * n + 0.05;
    r.verdict = "converged";
    r.ok = n % 2 == 0;
    r.chi2_per_dof = 1.0 / 3.0;
    r.target = "hard target 250 m";
    r.target_q_um = 3.25;
    r.target_position_um = 11000.0 + n;
    r.positions_um = {11000.0, 11500.5, 12000.25, -0.125};
    r.shots_per_position = 18446744073709551000ull;  // beyond int64: stored as an unsigned
    r.duration_s = 42.5;
    r.stage_position_um = 12345.0;
    return r;
}

void expect_same(const CalibrationRecord& a, const CalibrationRecord& b) {
    EXPECT_EQ(a.time_iso, b.time_iso);
    EXPECT_EQ(a.s0_um, b.s0_um);  // JSON keeps doubles exactly (shortest round trip)
    EXPECT_EQ(a.sigma_um, b.sigma_um);
    EXPECT_EQ(a.verdict, b.verdict);
    EXPECT_EQ(a.ok, b.ok);
    if (std::isnan(a.chi2_per_dof)) {
        EXPECT_TRUE(std::isnan(b.chi2_per_dof));
    } else {
        EXPECT_EQ(a.chi2_per_dof, b.chi2_per_dof);
    }
    EXPECT_EQ(a.target, b.target);
    EXPECT_EQ(a.target_q_um, b.target_q_um);
    EXPECT_EQ(a.target_position_um, b.target_position_um);
    EXPECT_EQ(a.positions_um, b.positions_um);
    EXPECT_EQ(a.shots_per_position, b.shots_per_position);
    EXPECT_EQ(a.duration_s, b.duration_s);
    EXPECT_EQ(a.stage_position_um, b.stage_position_um);
}

std::vector<std::string> corrupt_copies(const fs::path& dir, const std::string& name) {
    std::vector<std::string> out;
    for (const auto& e : entries(dir)) {
        if (e.rfind(name + ".corrupt-", 0) == 0) out.push_back(e);
    }
    return out;
}

TEST(StateStore, CreatesItsDirectoryWithMode0750) {
    ScratchDir scratch;
    const fs::path dir = scratch.path() / "a" / "state";
    StateStore store(dir);
    EXPECT_EQ(store.dir(), dir);
    struct stat st {};
    ASSERT_EQ(::stat(dir.c_str(), &st), 0);
    EXPECT_TRUE(S_ISDIR(st.st_mode));
    EXPECT_EQ(st.st_mode & 07777, 0750u);
}

TEST(StateStore, ConstructorThrowsWhenTheDirectoryCannotExist) {
    ScratchDir scratch;
    spit(scratch.path() / "file", "x");
    EXPECT_THAT([&] { StateStore store(scratch.path() / "file"); },
                ::testing::ThrowsMessage<std::runtime_error>(HasSubstr("not a directory")));
    EXPECT_THAT([&] { StateStore store(scratch.path() / "file" / "state"); },
                ::testing::ThrowsMessage<std::runtime_error>(
                    HasSubstr((scratch.path() / "file" / "state").string())));
}

TEST(StateStore, MissingFilesAreEmptyState) {
    ScratchDir scratch;
    StateStore store(scratch.path());
    const auto loaded = store.load();
    EXPECT_TRUE(loaded.history.empty());
    EXPECT_TRUE(loaded.stage.empty());
    EXPECT_TRUE(loaded.problems.empty());
    EXPECT_TRUE(entries(scratch.path()).empty());
}

TEST(StateStore, RoundTrip) {
    ScratchDir scratch;
    {
        StateStore store(scratch.path());
        (void)store.load();
        CalibrationRecord failed = record(2);
        failed.chi2_per_dof = std::numeric_limits<double>::quiet_NaN();  // stored as null
        store.append_calibration(record(1));
        store.append_calibration(failed);
        store.append_calibration(record(3));
        store.save_stage({{"z", 12345.5, true, "2026-03-15T12:00:00Z"},
                          {"x", -1.25, false, "2026-03-15T12:00:01Z"}});
    }
    EXPECT_THAT(entries(scratch.path()), ElementsAre("calibrations.json", "stage.json"));
    EXPECT_THAT(slurp(scratch.path() / "calibrations.json"), StartsWith("{\"format\":1,"));
    EXPECT_THAT(slurp(scratch.path() / "stage.json"), StartsWith("{\"format\":1,"));

    StateStore store(scratch.path());
    const auto loaded = store.load();
    EXPECT_TRUE(loaded.problems.empty());
    ASSERT_EQ(loaded.history.size(), 3u);
    expect_same(loaded.history[0], record(1));
    CalibrationRecord failed = record(2);
    failed.chi2_per_dof = std::numeric_limits<double>::quiet_NaN();
    expect_same(loaded.history[1], failed);
    expect_same(loaded.history[2], record(3));
    ASSERT_EQ(loaded.stage.size(), 2u);
    EXPECT_EQ(loaded.stage[0].axis, "z");
    EXPECT_EQ(loaded.stage[0].position_um, 12345.5);
    EXPECT_TRUE(loaded.stage[0].homed);
    EXPECT_EQ(loaded.stage[0].time_iso, "2026-03-15T12:00:00Z");
    EXPECT_EQ(loaded.stage[1].axis, "x");
    EXPECT_EQ(loaded.stage[1].position_um, -1.25);
    EXPECT_FALSE(loaded.stage[1].homed);
}

// State files as the version before the one vocabulary wrote them ("time_iso",
// "stage_position_um"; docs/GLOSSARY.md) load as they were, and the next write uses the
// names of the API ("time", "position_um") and only those.
TEST(StateStore, FilesOfThePreviousVersionLoadAndAreRewrittenWithTheNewNames) {
    ScratchDir scratch;
    spit(scratch.path() / "calibrations.json",
         "{\"format\":1,\"calibrations\":[\n"
         "{\"time_iso\":\"2026-03-15T12:00:42.000Z\",\"s0_um\":1234.5,\"sigma_um\":3.25,"
         "\"verdict\":\"ok\",\"ok\":true,\"chi2_per_dof\":1.02,\"target\":\"max-capture\","
         "\"target_q_um\":50.0,\"target_position_um\":1284.5,\"positions_um\":[1000.0,1100.0],"
         "\"shots_per_position\":50,\"duration_s\":42.0,\"stage_position_um\":1284.25}\n]}\n");
    spit(scratch.path() / "stage.json",
         "{\"format\":1,\"axes\":[\n{\"axis\":\"z\",\"position_um\":1284.25,\"homed\":true,"
         "\"time_iso\":\"2026-03-15T12:00:43.000Z\"}\n]}\n");

    StateStore store(scratch.path());
    const auto loaded = store.load();
    EXPECT_TRUE(loaded.problems.empty());
    EXPECT_TRUE(corrupt_copies(scratch.path(), "calibrations.json").empty());
    ASSERT_EQ(loaded.history.size(), 1u);
    EXPECT_EQ(loaded.history[0].time_iso, "2026-03-15T12:00:42.000Z");
    EXPECT_EQ(loaded.history[0].s0_um, 1234.5);
    EXPECT_EQ(loaded.history[0].stage_position_um, 1284.25);
    ASSERT_EQ(loaded.stage.size(), 1u);
    EXPECT_EQ(loaded.stage[0].time_iso, "2026-03-15T12:00:43.000Z");
    EXPECT_EQ(loaded.stage[0].position_um, 1284.25);

    store.append_calibration(record(1));
    store.save_stage(loaded.stage);
    const std::string history = slurp(scratch.path() / "calibrations.json");
    const std::string stage = slurp(scratch.path() / "stage.json");
    for (const std::string& text : {history, stage}) {
        EXPECT_THAT(text, HasSubstr("\"time\":"));
        EXPECT_THAT(text, ::testing::Not(HasSubstr("time_iso")));
        EXPECT_THAT(text, ::testing::Not(HasSubstr("stage_position_um")));
    }
    EXPECT_THAT(history, HasSubstr("\"position_um\":"));
    const auto again = StateStore(scratch.path()).load();
    EXPECT_TRUE(again.problems.empty());
    ASSERT_EQ(again.history.size(), 2u);
    EXPECT_EQ(again.history[0].time_iso, "2026-03-15T12:00:42.000Z");
    EXPECT_EQ(again.history[0].stage_position_um, 1284.25);
    expect_same(again.history[1], record(1));
    ASSERT_EQ(again.stage.size(), 1u);
    EXPECT_EQ(again.stage[0].time_iso, "2026-03-15T12:00:43.000Z");
}

TEST(StateStore, AppendWithoutLoadKeepsTheExistingHistory) {
    ScratchDir scratch;
    StateStore(scratch.path()).append_calibration(record(1));
    StateStore(scratch.path()).append_calibration(record(2));
    const auto loaded = StateStore(scratch.path()).load();
    ASSERT_EQ(loaded.history.size(), 2u);
    expect_same(loaded.history[0], record(1));
    expect_same(loaded.history[1], record(2));
}

TEST(StateStore, HistoryKeepsTheNewest1000) {
    ScratchDir scratch;
    // 1003 records written in the store's own format (one per line), rather than 1003
    // appends with an fsync each.
    {
        StateStore seed(scratch.path());
        seed.append_calibration(record(0));
    }
    const std::string one = slurp(scratch.path() / "calibrations.json");
    const std::size_t begin = one.find("\n{") + 1;
    const std::string element = one.substr(begin, one.find("\n]}") - begin);
    std::string text = "{\"format\":1,\"calibrations\":[";
    for (int n = 0; n < 1003; ++n) {
        std::string e = element;
        const std::string old_time = "\"" + record(0).time_iso + "\"";
        e.replace(e.find(old_time), old_time.size(), "\"" + std::to_string(n) + "\"");
        text += (n == 0 ? "\n" : ",\n") + e;
    }
    text += "\n]}\n";
    spit(scratch.path() / "calibrations.json", text);

    StateStore store(scratch.path());
    const auto loaded = store.load();
    EXPECT_TRUE(loaded.problems.empty());
    ASSERT_EQ(loaded.history.size(), StateStore::max_history);
    EXPECT_EQ(loaded.history.front().time_iso, "3");
    EXPECT_EQ(loaded.history.back().time_iso, "1002");

    store.append_calibration(record(7));
    const auto again = StateStore(scratch.path()).load();
    ASSERT_EQ(again.history.size(), StateStore::max_history);
    EXPECT_EQ(again.history.front().time_iso, "4");
    EXPECT_EQ(again.history[998].time_iso, "1002");
    expect_same(again.history.back(), record(7));
}

TEST(StateStore, CorruptFileIsKeptAsideAndNeverOverwritten) {
    ScratchDir scratch;
    const std::string garbage = "{\"format\":1,\"calibrations\":[{\"time\":";
    spit(scratch.path() / "calibrations.json", garbage);
    spit(scratch.path() / "stage.json", "{\"format\":1,\"axes\":[]}\n");

    StateStore store(scratch.path());
    const auto loaded = store.load();
    EXPECT_TRUE(loaded.history.empty());
    ASSERT_EQ(loaded.problems.size(), 1u);
    EXPECT_THAT(loaded.problems[0],
                HasSubstr((scratch.path() / "calibrations.json").string() + ": not valid JSON"));
    const auto copies = corrupt_copies(scratch.path(), "calibrations.json");
    ASSERT_EQ(copies.size(), 1u);
    EXPECT_THAT(loaded.problems[0], HasSubstr("kept as " + (scratch.path() / copies[0]).string()));
    EXPECT_FALSE(fs::exists(scratch.path() / "calibrations.json"));
    EXPECT_EQ(slurp(scratch.path() / copies[0]), garbage);

    // The next write starts a new history; the corrupt copy stays as it was.
    store.append_calibration(record(1));
    EXPECT_EQ(slurp(scratch.path() / copies[0]), garbage);
    EXPECT_EQ(StateStore(scratch.path()).load().history.size(), 1u);

    // A second corrupt file (within the same second) gets its own name.
    spit(scratch.path() / "calibrations.json", "[]");
    const auto second = StateStore(scratch.path()).load();
    ASSERT_EQ(second.problems.size(), 1u);
    EXPECT_THAT(second.problems[0], HasSubstr("not a JSON object"));
    EXPECT_EQ(corrupt_copies(scratch.path(), "calibrations.json").size(), 2u);
    EXPECT_EQ(slurp(scratch.path() / copies[0]), garbage);
}

TEST(StateStore, UnknownFormatIsCorrupt) {
    ScratchDir scratch;
    spit(scratch.path() / "stage.json", "{\"format\":2,\"axes\":[]}");
    const auto loaded = StateStore(scratch.path()).load();
    ASSERT_EQ(loaded.problems.size(), 1u);
    EXPECT_THAT(loaded.problems[0], HasSubstr("stage.json: unknown format 2"));
    EXPECT_EQ(corrupt_copies(scratch.path(), "stage.json").size(), 1u);
    EXPECT_FALSE(fs::exists(scratch.path() / "stage.json"));
}

TEST(StateStore, WrongOrMissingFieldsAreCorrupt) {
    ScratchDir scratch;
    spit(scratch.path() / "stage.json",
         "{\"format\":1,\"axes\":[{\"axis\":\"z\",\"position_um\":\"12\",\"homed\":true,"
         "\"time\":\"t\"}]}");
    spit(scratch.path() / "calibrations.json", "{\"format\":1}");
    const auto loaded = StateStore(scratch.path()).load();
    ASSERT_EQ(loaded.problems.size(), 2u);
    EXPECT_THAT(loaded.problems[0], HasSubstr("calibrations.json: document: missing field "
                                              "\"calibrations\""));
    EXPECT_THAT(loaded.problems[1], HasSubstr("stage.json: axes[0].position_um: not a number"));
    EXPECT_TRUE(loaded.stage.empty());
}

TEST(AtomicWrite, ReplacesTheFileAndLeavesNoTemporary) {
    ScratchDir scratch;
    const fs::path path = scratch.path() / "f.txt";
    write_file_atomically(path, "old");
    write_file_atomically(path, "new contents");
    EXPECT_EQ(slurp(path), "new contents");
    EXPECT_THAT(entries(scratch.path()), ElementsAre("f.txt"));
}

TEST(AtomicWrite, FailurePartWayKeepsTheOldContent) {
    ScratchDir scratch;
    const fs::path path = scratch.path() / "f.txt";
    write_file_atomically(path, "old");
    {
        test::FileSizeLimit limit(1000);
        ASSERT_TRUE(limit.ok());
        EXPECT_THAT([&] { write_file_atomically(path, std::string(5000, 'x')); },
                    ::testing::ThrowsMessage<std::runtime_error>(
                        HasSubstr("write " + path.string() + ": write ")));
    }
    EXPECT_EQ(slurp(path), "old");
    EXPECT_THAT(entries(scratch.path()), ElementsAre("f.txt"));
}

TEST(AtomicWrite, ParentThatIsAFileThrowsWithThePath) {
    ScratchDir scratch;
    spit(scratch.path() / "file", "x");
    const fs::path path = scratch.path() / "file" / "f.txt";
    EXPECT_THAT([&] { write_file_atomically(path, "x"); },
                ::testing::ThrowsMessage<std::runtime_error>(
                    HasSubstr("write " + path.string() + ": create temporary file")));
    EXPECT_THAT(entries(scratch.path()), ElementsAre("file"));
}

TEST(AtomicWrite, ReadOnlyDirectoryKeepsTheOldContent) {
    if (::geteuid() == 0) {
        GTEST_SKIP() << "running as root, which may write into a read-only directory; "
                        "FailurePartWayKeepsTheOldContent covers the failure path";
    }
    ScratchDir scratch;
    const fs::path path = scratch.path() / "f.txt";
    write_file_atomically(path, "old");
    fs::permissions(scratch.path(), fs::perms::owner_read | fs::perms::owner_exec);
    EXPECT_THROW(write_file_atomically(path, "new"), std::runtime_error);
    fs::permissions(scratch.path(), fs::perms::owner_all);
    EXPECT_EQ(slurp(path), "old");
}

TEST(AtomicWrite, CreateNeverReplaces) {
    ScratchDir scratch;
    const fs::path path = scratch.path() / "f.txt";
    EXPECT_TRUE(create_file_atomically(path, "first"));
    EXPECT_FALSE(create_file_atomically(path, "second"));
    EXPECT_EQ(slurp(path), "first");
    EXPECT_THAT(entries(scratch.path()), ElementsAre("f.txt"));
}

// A full disk: the append fails, the file keeps what it had, and the record is not dropped:
// the next write (flush() or another append) puts it on disk.
TEST(StateStore, FailedAppendKeepsTheFileAndTheRecordForTheNextWrite) {
    ScratchDir scratch;
    StateStore store(scratch.path());
    (void)store.load();
    store.append_calibration(record(1));
    const std::string before = slurp(scratch.path() / "calibrations.json");
    {
        test::FileSizeLimit limit(before.size() + 10);  // the rewrite with two records is longer
        ASSERT_TRUE(limit.ok());
        EXPECT_THROW(store.append_calibration(record(2)), std::runtime_error);
        EXPECT_TRUE(store.unsaved());
        EXPECT_THROW(store.flush(), std::runtime_error);  // still full
    }
    EXPECT_EQ(slurp(scratch.path() / "calibrations.json"), before);
    EXPECT_THAT(entries(scratch.path()), ElementsAre("calibrations.json"));
    store.flush();  // space again
    EXPECT_FALSE(store.unsaved());
    auto loaded = StateStore(scratch.path()).load();
    ASSERT_EQ(loaded.history.size(), 2u);
    expect_same(loaded.history[1], record(2));
    store.append_calibration(record(3));
    loaded = StateStore(scratch.path()).load();
    ASSERT_EQ(loaded.history.size(), 3u);
    expect_same(loaded.history[0], record(1));
    expect_same(loaded.history[1], record(2));
    expect_same(loaded.history[2], record(3));
}

TEST(StateStore, FlushWithNothingUnsavedWritesNothing) {
    ScratchDir scratch;
    StateStore store(scratch.path());
    (void)store.load();
    store.flush();
    EXPECT_TRUE(entries(scratch.path()).empty());
}

// A kill during a write leaves ".<name>.tmp.<pid>.<n>" behind: the next start removes them
// (and nothing else).
TEST(StateStore, LoadRemovesTheTemporariesOfInterruptedWrites) {
    ScratchDir scratch;
    fs::create_directories(scratch.path() / "profiles");
    spit(scratch.path() / ".stage.json.tmp.4242.0", "{\"form");
    spit(scratch.path() / ".calibrations.json.tmp.4242.7", "");
    spit(scratch.path() / "profiles" / ".a2612171.234567.tmp.99.1", "x");
    spit(scratch.path() / "profiles" / "a2612171.234567", "kept");
    spit(scratch.path() / "notes.tmp.txt", "kept");
    const auto loaded = StateStore(scratch.path()).load();
    EXPECT_EQ(loaded.stale_temporaries, 3u);
    EXPECT_THAT(entries(scratch.path()), ElementsAre("notes.tmp.txt", "profiles"));
    EXPECT_THAT(entries(scratch.path() / "profiles"), ElementsAre("a2612171.234567"));
}

// A state file that is a directory once aborted the daemon, a FIFO hung its start and a
// link to /dev/zero grew it without bound: each is refused with one line naming the path.
TEST(StateStore, AStateFileThatIsNotARegularFileIsRefusedNamingIt) {
    for (const std::string name : {"calibrations.json", "stage.json"}) {
        SCOPED_TRACE(name);
        struct Case {
            std::string kind;
            std::function<void(const fs::path&)> make;
        };
        const std::vector<Case> cases = {
            {"a directory", [](const fs::path& p) { fs::create_directories(p); }},
            {"a FIFO", [](const fs::path& p) { ASSERT_EQ(::mkfifo(p.c_str(), 0644), 0); }},
            {"a character device", [](const fs::path& p) { fs::create_symlink("/dev/zero", p); }},
            {"larger than", [](const fs::path& p) {
                 spit(p, "{}");
                 fs::resize_file(p, max_state_file_bytes + 1);
             }}};
        for (const auto& c : cases) {
            SCOPED_TRACE(c.kind);
            ScratchDir scratch;
            const fs::path path = scratch.path() / name;
            c.make(path);
            EXPECT_THAT([&] { (void)StateStore(scratch.path()).load(); },
                        ::testing::ThrowsMessage<std::runtime_error>(
                            ::testing::AllOf(HasSubstr(path.string()), HasSubstr(c.kind))));
        }
    }
}

TEST(StateDirLock, ASecondHolderIsRefusedUntilTheFirstLetsGo) {
    ScratchDir scratch;
    {
        StateDirLock first(scratch.path());
        EXPECT_THAT([&] { StateDirLock second(scratch.path()); },
                    ::testing::ThrowsMessage<std::runtime_error>(::testing::AllOf(
                        HasSubstr("in use by another lidar-focusd"),
                        HasSubstr("pid " + std::to_string(::getpid())))));
    }
    EXPECT_NO_THROW(StateDirLock again(scratch.path()));
}

}  // namespace
}  // namespace lidar::daemon
