// The notification table against proto/API.md: the document's "### `name`" headings under
// "## Notifications" list exactly the table's names, in the table's order. The methods are
// in the daemon's registry, which tests/daemon/methods_test.cpp compares with API.md.
#include <gtest/gtest.h>

#include <fstream>
#include <lidar/proto/methods.hpp>
#include <string>
#include <string_view>
#include <vector>

namespace lidar::proto {
namespace {

// The names of the "### `name`" headings under "## Notifications".
std::vector<std::string> notification_headings() {
    std::ifstream in(LIDAR_PROTO_API_MD);
    EXPECT_TRUE(in) << "cannot read " << LIDAR_PROTO_API_MD;
    std::vector<std::string> names;
    bool in_section = false;
    for (std::string line; std::getline(in, line);) {
        if (line.starts_with("## ")) {
            in_section = line == "## Notifications";
            continue;
        }
        if (!in_section || !line.starts_with("### `")) continue;
        const auto end = line.find('`', 5);
        EXPECT_NE(end, std::string::npos) << line;
        names.push_back(line.substr(5, end - 5));
    }
    return names;
}

TEST(Methods, ApiMdDocumentsExactlyTheNotificationTable) {
    std::vector<std::string> table;
    for (const NotificationInfo& n : kNotifications) table.emplace_back(n.name);
    EXPECT_EQ(notification_headings(), table);
}

TEST(Methods, NotificationLookUp) {
    static_assert(find_notification("operation.done")->always_to_starter);
    static_assert(!find_notification("state.changed")->always_to_starter);
    EXPECT_EQ(find_notification("no.such"), nullptr);
    for (const NotificationInfo& n : kNotifications) {
        EXPECT_EQ(find_notification(n.name), &n);
        EXPECT_FALSE(n.summary.empty()) << n.name;
    }
}

}  // namespace
}  // namespace lidar::proto
