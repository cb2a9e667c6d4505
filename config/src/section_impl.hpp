#pragma once
// The toml++ side of Section (section.hpp): private to lidar::config's sources.
#include <toml++/toml.h>

#include <lidar/config/section.hpp>
#include <string>
#include <unordered_map>
#include <vector>

namespace lidar::config {

inline constexpr const char* kOverrideFile = "--set";

// Where nodes come from: the file, or one of the --set overrides (1-based position).
class Context {
  public:
    explicit Context(std::string file) : file_(std::move(file)) {}

    // Marks a node inserted by override `index`, and everything inside it.
    void mark_override(const toml::node& n, int index);
    [[nodiscard]] Origin at(const toml::node& n) const;
    [[nodiscard]] Origin at(const toml::key& k, const toml::node& n) const;
    [[nodiscard]] const std::string& file() const noexcept { return file_; }

  private:
    std::string file_;
    std::unordered_map<const toml::node*, int> overrides_;
};

[[noreturn]] void fail(const Origin& o, const std::string& key, const std::string& message);
std::string type_name(const toml::node& n);

struct Section::Impl {
    // `table` is null for a section absent from the document (every key then takes its
    // default); `out` is the section's table in the effective configuration.
    Impl(const Context& context, const toml::table* node, std::string dotted, toml::table& mirror,
         Origin header)
        : ctx(&context), table(node), path(std::move(dotted)), out(&mirror), where(std::move(header)) {}

    void know(std::string_view key);
    const toml::node* find(std::string_view key);
    double to_number(std::string_view key, const toml::node& n) const;
    [[noreturn]] void wrong_type(const toml::node& n, std::string_view key,
                                 const std::string& expected) const;
    [[noreturn]] void out_of_range(const toml::node& n, std::string_view key,
                                   const std::string& value, const std::string& allowed) const;
    std::string key_path(std::string_view key) const {
        return path.empty() ? std::string(key) : path + "." + std::string(key);
    }

    const Context* ctx;
    const toml::table* table;
    std::string path;
    toml::table* out;
    Origin where;
    std::vector<std::string> known;
};

inline Section make_section(const Context& ctx, const toml::table* table, std::string path,
                            toml::table& out, Origin where) {
    return Section(std::make_unique<Section::Impl>(ctx, table, std::move(path), out,
                                                   std::move(where)));
}

}  // namespace lidar::config
