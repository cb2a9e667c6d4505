// The daemon's method registry, built as main() builds it, against proto/API.md:
//  - the "### `name`" headings under "## Methods" name exactly the methods of the daemon on
//    real hardware, in the registry's order; the "## Simulated hardware only" section names
//    exactly the ones that simulated hardware adds (and real hardware answers them -32601);
//  - a method's section starts with "Read-only" exactly when it is read-only, and the
//    "Operations" table lists exactly the long operations, with the notification each ends with;
//  - the parameters a section names are exactly those the method declares, in its order, and
//    "required" exactly for the required ones.
//
// How a section names its parameters: in its "Params" sentence, each parameter in backticks
// outside parentheses, followed by a parenthesis whose comma-, colon- or semicolon-separated
// items include "required" when it is; in a table's "further params" column, as "`name`:".
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <lidar/config/config.hpp>
#include <lidar/proto/error_codes.hpp>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "daemon_methods.hpp"
#include "test_support.hpp"

namespace lidar::daemon {
namespace {

namespace json = boost::json;
using testing::DaemonMethods;

struct DocParam {
    std::string name;
    bool required = false;
};

struct MethodDoc {
    std::string name;
    std::vector<std::string> lines;  // the section's text, without its code blocks
};

struct ApiMd {
    std::vector<MethodDoc> methods;    // under "## Methods"
    std::vector<MethodDoc> simulated;  // under "## Simulated hardware only..."
    // The "Operations" table: each long operation and the notification it ends with.
    std::map<std::string, std::string> operations;
};

// The texts in backticks in `s`.
std::vector<std::string> in_backticks(const std::string& s) {
    std::vector<std::string> out;
    for (std::size_t b = s.find('`'); b != std::string::npos; b = s.find('`', b + 1)) {
        const std::size_t e = s.find('`', b + 1);
        if (e == std::string::npos) break;
        out.push_back(s.substr(b + 1, e - b - 1));
        b = e;
    }
    return out;
}

std::vector<std::string> cells(const std::string& row) {
    std::vector<std::string> out;
    std::size_t b = row.find('|');
    while (b != std::string::npos) {
        const std::size_t e = row.find('|', b + 1);
        if (e == std::string::npos) break;
        out.push_back(row.substr(b + 1, e - b - 1));
        b = e;
    }
    return out;
}

ApiMd read_api_md() {
    std::ifstream in(LIDAR_PROTO_API_MD);
    EXPECT_TRUE(in) << "cannot read " << LIDAR_PROTO_API_MD;
    ApiMd doc;
    enum class Part { other, operations, methods, simulated } part = Part::other;
    std::vector<MethodDoc>* list = nullptr;
    bool code = false;
    for (std::string line; std::getline(in, line);) {
        if (line.starts_with("```")) {
            code = !code;
            continue;
        }
        if (code) continue;
        if (line.starts_with("## ")) {
            part = line == "## Operations"                          ? Part::operations
                   : line == "## Methods"                           ? Part::methods
                   : line.starts_with("## Simulated hardware only") ? Part::simulated
                                                                    : Part::other;
            list = part == Part::methods     ? &doc.methods
                   : part == Part::simulated ? &doc.simulated
                                             : nullptr;
            // "## Simulated hardware only: `sim.control`" documents that method itself.
            if (part == Part::simulated && !in_backticks(line).empty())
                doc.simulated.push_back({in_backticks(line).front(), {}});
            continue;
        }
        if (list != nullptr && line.starts_with("### `")) {
            list->push_back({in_backticks(line).front(), {}});
            continue;
        }
        if (list != nullptr && !list->empty()) list->back().lines.push_back(line);
        if (part == Part::operations && line.starts_with("| `")) {
            const auto c = cells(line);
            if (c.size() < 2 || in_backticks(c[1]).empty()) continue;
            for (const std::string& m : in_backticks(c[0]))
                doc.operations[m] = in_backticks(c[1]).front();
        }
    }
    return doc;
}

// The section's paragraphs, each on one line.
std::vector<std::string> paragraphs(const MethodDoc& m) {
    std::vector<std::string> out;
    std::string p;
    for (const std::string& line : m.lines) {
        if (line.empty()) {
            if (!p.empty()) out.push_back(p);
            p.clear();
        } else {
            p += (p.empty() ? "" : " ") + line;
        }
    }
    if (!p.empty()) out.push_back(p);
    return out;
}

bool is_identifier(const std::string& s) {
    return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) {
        return std::islower(static_cast<unsigned char>(c)) ||
               std::isdigit(static_cast<unsigned char>(c)) || c == '_';
    });
}

// "required" is one of the items of a parenthesis ("string, required").
bool says_required(const std::string& parenthesis) {
    std::string item;
    for (const char c : parenthesis + ",") {
        if (c == ',' || c == ';' || c == ':') {
            const auto b = item.find_first_not_of(' ');
            const auto e = item.find_last_not_of(' ');
            if (b != std::string::npos && item.substr(b, e - b + 1) == "required") return true;
            item.clear();
        } else {
            item += c;
        }
    }
    return false;
}

// The parameters of the "Params" sentence: "Params: `axis` (string, default `"z"`),
// `position_um` (number, required). ..." gives axis and position_um (required).
std::vector<DocParam> params_sentence(const std::string& paragraph) {
    std::vector<DocParam> out;
    std::size_t i = paragraph.find("Params");
    if (i == std::string::npos) return out;
    i += 6;
    int depth = 0;
    std::string parenthesis;
    for (; i < paragraph.size(); ++i) {
        const char c = paragraph[i];
        if (c == '`') {
            const std::size_t e = paragraph.find('`', i + 1);
            if (e == std::string::npos) break;
            const std::string token = paragraph.substr(i + 1, e - i - 1);
            if (depth == 0 && is_identifier(token)) out.push_back({token, false});
            if (depth > 0) parenthesis += paragraph.substr(i, e - i + 1);
            i = e;
        } else if (c == '(') {
            if (depth++ > 0) parenthesis += c;
        } else if (c == ')') {
            if (--depth == 0) {
                if (!out.empty() && says_required(parenthesis)) out.back().required = true;
                parenthesis.clear();
            } else {
                parenthesis += c;
            }
        } else if (depth > 0) {
            parenthesis += c;
        } else if (c == '.' && (i + 1 == paragraph.size() || paragraph[i + 1] == ' ')) {
            break;  // the end of the sentence
        }
    }
    return out;
}

// Every parameter a section names: its Params sentence, then the "`name`:" entries of a
// table column headed "further params" (each name once).
std::vector<DocParam> documented_params(const MethodDoc& m) {
    std::vector<DocParam> out;
    for (const std::string& p : paragraphs(m)) {
        if (p.find("Params") == std::string::npos) continue;
        out = params_sentence(p);
        break;
    }
    constexpr std::size_t kNone = std::string::npos;
    std::size_t column = kNone;  // of "further params" in the table being read
    bool header = true;          // the next table row is a header
    for (const std::string& line : m.lines) {
        if (!line.starts_with("|")) {
            column = kNone;
            header = true;
            continue;
        }
        const auto c = cells(line);
        if (header) {
            for (std::size_t i = 0; i < c.size(); ++i)
                if (c[i].find("further params") != std::string::npos) column = i;
            header = false;
            continue;
        }
        if (column >= c.size()) continue;
        const std::string& cell = c[column];
        for (std::size_t b = cell.find('`'); b != std::string::npos; b = cell.find('`', b + 1)) {
            const std::size_t e = cell.find('`', b + 1);
            if (e == std::string::npos) break;
            const std::string token = cell.substr(b + 1, e - b - 1);
            const bool named = e + 1 < cell.size() && cell[e + 1] == ':';
            const bool seen = std::any_of(out.begin(), out.end(),
                                          [&](const DocParam& d) { return d.name == token; });
            if (named && is_identifier(token) && !seen) out.push_back({token, false});
            b = e;
        }
    }
    return out;
}

std::vector<std::string> names_of(const proto::MethodRegistry& r) {
    std::vector<std::string> out;
    for (const proto::MethodSpec* m : r.methods()) out.push_back(m->name);
    return out;
}

std::vector<std::string> names_of(const std::vector<MethodDoc>& docs) {
    std::vector<std::string> out;
    for (const MethodDoc& d : docs) out.push_back(d.name);
    return out;
}

config::Config hardware_config() {
    return config::load(std::string(LIDAR_SOURCE_DIR) +
                        "/config/examples/modbus-tcp-applied-motion_gpiod_licel.toml");
}

class DaemonMethodsTest : public ::testing::Test {
  protected:
    test::ScratchDir dir_;
    DaemonMethods simulated_{config::default_config(), dir_.path() / "sim"};
    DaemonMethods hardware_{hardware_config(), dir_.path() / "hardware"};
    ApiMd doc_ = read_api_md();
};

TEST_F(DaemonMethodsTest, ApiMdHeadingsNameTheRegistrysMethodsInItsOrder) {
    ASSERT_TRUE(simulated_.simulated());
    ASSERT_FALSE(hardware_.simulated());
    EXPECT_EQ(names_of(doc_.methods), names_of(hardware_.methods()))
        << "the methods of real hardware, under \"## Methods\"";
    std::vector<std::string> all = names_of(doc_.methods);
    for (const std::string& s : names_of(doc_.simulated)) all.push_back(s);
    EXPECT_EQ(all, names_of(simulated_.methods()))
        << "simulated hardware adds what \"## Simulated hardware only\" documents";
}

TEST_F(DaemonMethodsTest, SimControlExistsOnlyOnSimulatedHardware) {
    ASSERT_NE(simulated_.methods().find("sim.control"), nullptr);
    EXPECT_EQ(hardware_.methods().find("sim.control"), nullptr);
    std::optional<proto::Result<json::object>> answer;
    hardware_.methods().call("sim.control", json::object{{"action", "status"}},
                             proto::CallContext{1, true, {}},
                             [&](proto::Result<json::object> r) { answer.emplace(std::move(r)); });
    ASSERT_TRUE(answer.has_value());
    ASSERT_FALSE(answer->ok());
    EXPECT_EQ(answer->error().code, proto::kMethodNotFound);
    EXPECT_EQ(answer->error().message, "unknown method 'sim.control'");
}

TEST_F(DaemonMethodsTest, ReadOnlyAndLongOperationsAreAsApiMdSays) {
    std::vector<MethodDoc> docs = doc_.methods;
    docs.insert(docs.end(), doc_.simulated.begin(), doc_.simulated.end());
    for (const MethodDoc& d : docs) {
        const proto::MethodSpec* m = simulated_.methods().find(d.name);
        ASSERT_NE(m, nullptr) << d.name;
        const auto text = paragraphs(d);
        const bool says_read_only = !text.empty() && text.front().starts_with("Read-only");
        EXPECT_EQ(says_read_only, m->read_only()) << d.name << ": \"Read-only\" in API.md";
        EXPECT_FALSE(m->summary.empty()) << d.name;
    }
    for (const proto::MethodSpec* m : simulated_.methods().methods()) {
        const auto row = doc_.operations.find(m->name);
        EXPECT_EQ(row != doc_.operations.end(), m->long_running())
            << m->name << ": in the Operations table of API.md exactly when long-running";
        if (row == doc_.operations.end()) continue;
        EXPECT_EQ(row->second, m->completion == proto::Completion::move_done ? "stage.move_done"
                                                                             : "operation.done")
            << m->name << ": the notification it ends with";
    }
}

TEST_F(DaemonMethodsTest, EachMethodsParametersAreTheOnesApiMdNames) {
    std::vector<MethodDoc> docs = doc_.methods;
    docs.insert(docs.end(), doc_.simulated.begin(), doc_.simulated.end());
    for (const MethodDoc& d : docs) {
        const proto::MethodSpec* m = simulated_.methods().find(d.name);
        ASSERT_NE(m, nullptr) << d.name;
        const std::vector<DocParam> documented = documented_params(d);
        std::vector<std::string> doc_names;
        for (const DocParam& p : documented) doc_names.push_back(p.name);
        std::vector<std::string> declared;
        for (const proto::ParamSpec& p : m->params) declared.push_back(p.name);
        EXPECT_EQ(doc_names, declared) << d.name << ": parameters named in API.md";
        for (const DocParam& p : documented) {
            const proto::ParamSpec* spec = m->param(p.name);
            if (spec == nullptr) continue;
            // The table of further params marks none; only the Params sentence does.
            if (p.required || spec->required) {
                EXPECT_EQ(p.required, spec->required)
                    << d.name << " " << p.name << ": \"required\" in API.md";
            }
        }
    }
}

TEST(DaemonMethodsDoc, TheParamsSentenceIsReadAsDocumented) {
    const auto p = params_sentence(
        "Params: `axis` (string, default `\"z\"`), `position_um` (number, required; positive "
        "away from the home position). Starts a move to `x` (not a parameter).");
    ASSERT_EQ(p.size(), 2U);
    EXPECT_EQ(p[0].name, "axis");
    EXPECT_FALSE(p[0].required);
    EXPECT_EQ(p[1].name, "position_um");
    EXPECT_TRUE(p[1].required);
    EXPECT_TRUE(params_sentence("Read-only. Params: none. Result: `x`.").empty());
    const auto q = params_sentence("Params: `target_q_um` (required by `\"given-q\"`).");
    ASSERT_EQ(q.size(), 1U);
    EXPECT_FALSE(q[0].required) << "\"required by\" is not \"required\"";
}

}  // namespace
}  // namespace lidar::daemon
