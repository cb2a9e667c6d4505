#pragma once
// Section: the small public API through which every part of the configuration reads its
// own TOML table, the daemon's sections and each driver's alike (drivers/registry.hpp).
// It keeps toml++ out of every header: a Section is a view of one table of a document
// that config::parse() holds while it runs.
//
// Every read registers its key (so that finish() can refuse an unknown key and list the
// allowed ones), checks the type and the range, and writes the value it settled on (the
// file's or the default) into the effective configuration (config.get). Errors are
// ConfigErrors naming the file, line, column, dotted key and the allowed range.
//
// Threading: a Section lives only during config::parse(), on its thread.
#include <chrono>
#include <cstdint>
#include <initializer_list>
#include <lidar/config/error.hpp>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lidar::config {

// Where a node of the document comes from: the file, or one of the --set overrides.
struct Origin {
    std::string file;
    int line = 0;
    int column = 0;
};

// An allowed interval of a number, with its unit, for checks and messages.
struct Range {
    double lo = -std::numeric_limits<double>::infinity();
    double hi = std::numeric_limits<double>::infinity();
    bool lo_open = false;
    bool hi_open = false;
    const char* unit = "";

    [[nodiscard]] bool contains(double v) const noexcept;
    [[nodiscard]] std::string text() const;  // "[0, 10] um", "> 0 Hz"
};

inline Range closed(double lo, double hi, const char* unit = "") {
    return {lo, hi, false, false, unit};
}
inline Range above(double lo, double hi, const char* unit = "") {
    return {lo, hi, true, false, unit};
}
inline Range open(double lo, double hi, const char* unit = "") {
    return {lo, hi, true, true, unit};
}

template <class E>
using Names = std::initializer_list<std::pair<std::string_view, E>>;

// "a, b" (each in `quote`).
std::string join(const std::vector<std::string>& items, const char* quote = "");
// A number as the messages print it.
std::string num(double v);

class Section {
  public:
    struct Impl;
    explicit Section(std::unique_ptr<Impl> impl);
    Section(Section&&) noexcept;
    Section& operator=(Section&&) noexcept;
    ~Section();

    [[nodiscard]] const std::string& path() const noexcept;  // "stage.axis.0.modbus"
    [[nodiscard]] const Origin& where() const noexcept;      // the table's header
    [[nodiscard]] bool present() const noexcept;             // the table is in the file
    [[nodiscard]] std::string key_path(std::string_view key) const;

    // Declares keys allowed without reading them yet (subtables read later).
    void allow(std::initializer_list<std::string_view> keys);
    [[nodiscard]] bool is_string(std::string_view key);
    // The key is in the table (and allowed).
    bool has(std::string_view key);
    // Replaces the value written to the effective configuration for a key.
    void emit(std::string_view key, std::string value);
    // The key's value position, or the section's when the key is absent.
    [[nodiscard]] Origin origin_of(std::string_view key) const;
    [[noreturn]] void fail_key(std::string_view key, const std::string& message) const;
    [[noreturn]] void fail_section(const std::string& message) const;

    double number(std::string_view key, double def, const Range& r);
    std::int64_t integer(std::string_view key, std::int64_t def, std::int64_t lo, std::int64_t hi,
                         const char* unit = "");
    template <class T>
    T integer_as(std::string_view key, T def, std::int64_t lo, std::int64_t hi,
                 const char* unit = "") {
        return static_cast<T>(integer(key, static_cast<std::int64_t>(def), lo, hi, unit));
    }
    std::chrono::milliseconds millis(std::string_view key, std::chrono::milliseconds def,
                                     std::int64_t lo, std::int64_t hi) {
        return std::chrono::milliseconds(integer(key, def.count(), lo, hi, "ms"));
    }
    int sign(std::string_view key, int def);  // +1 or -1
    bool flag(std::string_view key, bool def);
    std::string text(std::string_view key, std::string def);
    // One of `names`; required when `def` is empty.
    template <class E>
    E choice(std::string_view key, std::optional<E> def, Names<E> names) {
        return choice(key, def,
                      std::span<const std::pair<std::string_view, E>>(names.begin(), names.size()));
    }
    template <class E>
    E choice(std::string_view key, std::optional<E> def,
             std::span<const std::pair<std::string_view, E>> names) {
        std::vector<std::string_view> allowed;
        std::optional<std::size_t> def_index;
        for (const auto& [name, value] : names) {
            if (def && value == *def && !def_index) def_index = allowed.size();
            allowed.push_back(name);
        }
        return names[choice_index(key, def_index, allowed)].second;
    }
    // The index in `names` of the key's value; required when `def` is empty.
    std::size_t choice_index(std::string_view key, std::optional<std::size_t> def,
                             const std::vector<std::string_view>& names);
    std::vector<double> numbers(std::string_view key, const Range& r);
    // The same with a default for a missing key (written to the effective configuration).
    std::vector<double> numbers(std::string_view key, const Range& r, std::vector<double> def);
    std::vector<std::uint16_t> u16s(std::string_view key, std::vector<std::uint16_t> def,
                                    std::int64_t lo);
    // An array of strings, each at most max_length characters (default `def` when absent).
    std::vector<std::string> strings(std::string_view key, std::vector<std::string> def,
                                     std::size_t max_length);

    // A subtable (absent: an empty section of defaults).
    Section sub(std::string_view key);
    // The tables of an array of tables ([[key]]), named "<path>.<key>.<index>".
    std::vector<Section> tables(std::string_view key);
    // Unknown keys are errors that list the allowed ones.
    void finish() const;

    // Runs a driver's or the model's validation; its std::invalid_argument becomes a
    // ConfigError at this section.
    template <class F>
    auto checked(F&& fn) const -> decltype(fn()) {
        try {
            return fn();
        } catch (const std::invalid_argument& e) {
            fail_section(e.what());
        }
    }

    [[nodiscard]] Impl& impl() noexcept { return *impl_; }

  private:
    std::unique_ptr<Impl> impl_;
};

}  // namespace lidar::config
