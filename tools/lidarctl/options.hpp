// lidarctl's command line: positional words (subcommand and its arguments) and --options,
// checked against one option table. Errors: throws UsageError naming the option or word.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lidar::ctl {

struct OptionSpec {
    std::string_view name;        ///< "--axis"
    std::string_view value_name;  ///< "AXIS"; empty for a flag
    std::string_view help;
};

/// Every option of lidarctl (global and per command); --help is printed from it.
[[nodiscard]] std::span<const OptionSpec> option_table();
/// Options accepted by every command.
[[nodiscard]] bool is_global_option(std::string_view name);

class CommandLine {
  public:
    /// Splits args into words and options ("--name value", "--name=value"; a value may
    /// start with one '-' for negative numbers). Throws UsageError for an unknown or
    /// repeated option or a missing value. An option that took its unit into its name
    /// (--timeout-s, --rate-hz, --positions-um, --z-m) is filed under its earlier name
    /// (--timeout, ...), which app.cpp asks for until it is renamed there (options.cpp).
    explicit CommandLine(std::span<const std::string_view> args);

    [[nodiscard]] const std::vector<std::string_view>& words() const noexcept { return words_; }
    [[nodiscard]] bool given(std::string_view name) const;
    [[nodiscard]] std::optional<std::string_view> value(std::string_view name) const;
    /// Names of the options given, in order.
    [[nodiscard]] std::vector<std::string_view> given_names() const;

  private:
    std::vector<std::string_view> words_;
    std::vector<std::pair<std::string_view, std::string_view>> options_;
};

/// A finite number, all of `text` ("'abc' is not a number"). `subject` names the option or
/// argument in the message.
[[nodiscard]] double parse_number(std::string_view subject, std::string_view text);
/// A whole number >= 1.
[[nodiscard]] std::int64_t parse_positive_count(std::string_view subject, std::string_view text);
/// "A,B,C": numbers, at least one.
[[nodiscard]] std::vector<double> parse_number_list(std::string_view subject,
                                                    std::string_view text);

}  // namespace lidar::ctl
