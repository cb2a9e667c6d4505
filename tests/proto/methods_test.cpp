// The method and notification tables against proto/API.md: the document's "### `name`"
// headings under "## Methods" and "## Notifications" list exactly the table's names, in
// the table's order.
#include <gtest/gtest.h>

#include <fstream>
#include <lidar/proto/methods.hpp>
#include <string>
#include <string_view>
#include <vector>

namespace lidar::proto {
namespace {

struct Headings {
    std::vector<std::string> methods;
    std::vector<std::string> notifications;
};

Headings read_api_md() {
    std::ifstream in(LIDAR_PROTO_API_MD);
    EXPECT_TRUE(in) << "cannot read " << LIDAR_PROTO_API_MD;
    Headings h;
    std::vector<std::string>* section = nullptr;
    for (std::string line; std::getline(in, line);) {
        if (line.starts_with("## ")) {
            section = line == "## Methods"         ? &h.methods
                      : line == "## Notifications" ? &h.notifications
                                                   : nullptr;
            continue;
        }
        if (section == nullptr || !line.starts_with("### `")) continue;
        const auto end = line.find('`', 5);
        EXPECT_NE(end, std::string::npos) << line;
        section->push_back(line.substr(5, end - 5));
    }
    return h;
}

TEST(Methods, ApiMdDocumentsExactlyTheMethodTable) {
    std::vector<std::string> table;
    for (const MethodInfo& m : kMethods) table.emplace_back(m.name);
    EXPECT_EQ(read_api_md().methods, table);
}

TEST(Methods, ApiMdDocumentsExactlyTheNotificationTable) {
    std::vector<std::string> table;
    for (const NotificationInfo& n : kNotifications) table.emplace_back(n.name);
    EXPECT_EQ(read_api_md().notifications, table);
}

// find_method finds `name`, checked at compile time. Compared by the entry's name, not as
// pointer != nullptr: GCC's -fsanitize=undefined implies -fno-delete-null-pointer-checks,
// under which GCC does not fold "address of an object != nullptr" in a constant expression
// (the asan preset). A lost entry still fails the build: dereferencing the nullptr that
// find_method then returns is not a constant expression either (consteval keeps that
// dereference out of run time).
consteval bool finds_method(std::string_view name) {
    return find_method(name)->name == name;
}

TEST(Methods, LookUpAndFlags) {
    static_assert(finds_method("stage.move"));
    static_assert(find_method("stage.move")->long_running);
    static_assert(find_method("stage.move")->completion == Completion::move_done);
    static_assert(find_method("focus.calibrate")->completion == Completion::operation_done);
    static_assert(find_method("status.get")->read_only);
    static_assert(!find_method("laser.arm")->read_only);
    static_assert(find_method("session.authenticate")->read_only,
                  "an unauthenticated TCP session must be able to authenticate");
    static_assert(find_method("stage.fly") == nullptr);
    static_assert(find_notification("operation.done")->always_to_starter);
    static_assert(!find_notification("state.changed")->always_to_starter);
    // The same look-ups at run time, where every build can evaluate them.
    for (const std::string_view name :
         {"stage.move", "focus.calibrate", "status.get", "laser.arm", "session.authenticate"}) {
        EXPECT_NE(find_method(name), nullptr) << name;
    }
    EXPECT_EQ(find_method("stage.fly"), nullptr);
    EXPECT_EQ(find_notification("no.such"), nullptr);
    for (const NotificationInfo& n : kNotifications) EXPECT_EQ(find_notification(n.name), &n);
    for (const MethodInfo& m : kMethods) {
        EXPECT_EQ(find_method(m.name), &m) << m.name;
        EXPECT_FALSE(m.summary.empty()) << m.name;
        // Read-only methods never start an operation (a read-only session cannot own one).
        EXPECT_FALSE(m.read_only && m.long_running) << m.name;
    }
}

}  // namespace
}  // namespace lidar::proto
