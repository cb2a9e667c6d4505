#include "app.hpp"

#include <algorithm>
#include <array>
#include <exception>
#include <string>

#include <lidar/core/version.hpp>

#include "cli.hpp"
#include "commands.hpp"
#include "lidar/model/focus.hpp"
#include "lidar/model/parameters.hpp"
#include "scene_options.hpp"

namespace lidar::cli {
namespace {

// The list of commands, in the order --help shows them.
std::array<const Command*, 8> commands() {
    return {&table1_command(),    &design_command(),    &efficiency_command(),
            &simulate_command(),  &calibrate_command(), &plan_command(),
            &licel_show_command(), &export_scc_command()};
}

const Command* find_command(std::string_view name) {
    for (const Command* c : commands()) {
        if (c->name == name) return c;
    }
    return nullptr;
}

bool is_help(std::string_view arg) {
    return arg == "--help" || arg == "-h";
}

// Option descriptions start in this column and are wrapped to fit kWidth.
constexpr std::size_t kColumn = 30;
constexpr std::size_t kWidth = 96;

void print_wrapped(std::string_view text, std::FILE* out) {
    std::size_t used = kColumn;  // the caller has filled the line up to the column
    bool first = true;
    while (!text.empty()) {
        const auto space = text.find(' ');
        const std::string_view word = text.substr(0, space);
        text = space == std::string_view::npos ? std::string_view{} : text.substr(space + 1);
        if (word.empty()) continue;
        if (!first && used + 1 + word.size() > kWidth) {
            std::fprintf(out, "\n%*s", static_cast<int>(kColumn), "");
            used = kColumn;
        } else if (!first) {
            std::fputc(' ', out);
            ++used;
        }
        std::fwrite(word.data(), 1, word.size(), out);
        used += word.size();
        first = false;
    }
    std::fputc('\n', out);
}

// "PREFIX synopsis", its continuation lines indented to where the command's arguments
// start, so that a long synopsis reads as one block.
void print_synopsis(std::string_view prefix, const Command& command, std::FILE* out) {
    const std::string indent(prefix.size() + command.name.size() + 1, ' ');
    std::string text(prefix);
    for (const char c : command.synopsis) {
        text += c;
        if (c == '\n') text += indent;
    }
    text += '\n';
    std::fputs(text.c_str(), out);
}

// The option table of a command: each option with its value, its text from kColumn on.
void print_options(const Command& command, std::FILE* out) {
    for (const OptionSpec& o : command.options) {
        std::string left = "  " + std::string(o.name);
        if (!o.value_name.empty()) left += " " + std::string(o.value_name);
        std::string right(o.help);
        if (o.required) {
            right += " (required)";
        } else if (!o.default_value.empty()) {
            right += " (default " + std::string(o.default_value) + ")";
        }
        // Long option names get their description on the next line.
        if (left.size() + 2 > kColumn) {
            std::fprintf(out, "%s\n%*s", left.c_str(), static_cast<int>(kColumn), "");
        } else {
            std::fprintf(out, "%-*s", static_cast<int>(kColumn), left.c_str());
        }
        print_wrapped(right, out);
    }
}

void print_command_help(const Command& command, std::FILE* out) {
    print_synopsis("Usage: lidar-model ", command, out);
    std::fprintf(out, "\n%.*s\n\nOptions:\n", static_cast<int>(command.description.size()),
                 command.description.data());
    print_options(command, out);
}

// The layout is help2man's (man/CMakeLists.txt makes lidar-model(1) from it): "Usage:" and
// "  or:" lines, then headings ("Commands:", "Command NAME:") that become the page's
// subsections. No "Options:" heading: help2man would put every command after it into one
// OPTIONS section.
void print_help(std::FILE* out) {
    std::fputs(
        "Usage: lidar-model COMMAND [OPTIONS]\n"
        "  or:  lidar-model help [COMMAND]      (also --help, and COMMAND --help)\n"
        "  or:  lidar-model --version\n\n"
        "The capture-efficiency model of a fiber-coupled lidar receiver\n"
        "(Jenness, Lysak, Philbrick, Appl. Opt. 36, 1997), and the focus calibration built on\n"
        "it: simulated range-binned profiles, the fit of the infinity focus, the design of a\n"
        "focus scan. Every option and output key names its unit (-m, -um, -nm, -rad, -s, -hz,\n"
        "-j, -mv; docs/GLOSSARY.md), as the configuration and the API do: q, lateral offsets\n"
        "and stage positions in micrometres, the wavelength in nanometres, the rest in SI\n"
        "units; efficiencies, A_n and counts are dimensionless.\n\n"
        "Commands (each below, with its synopsis and options):\n",
        out);
    const char* separator = "  ";
    for (const Command* c : commands()) {
        std::fprintf(out, "%s%.*s", separator, static_cast<int>(c->name.size()), c->name.data());
        separator = ", ";
    }
    std::fputs(
        "\n\nExit status: 0 on success; 2 for a bad command line or a value out of range, with\n"
        "one line \"lidar-model: error: OPTION: ...\" on stderr; 1 for any other failure.\n",
        out);
    for (const Command* c : commands()) {
        std::fprintf(out, "\nCommand %.*s:\n", static_cast<int>(c->name.size()), c->name.data());
        print_synopsis("  lidar-model ", *c, out);
        std::fprintf(out, "\n%.*s\n\n", static_cast<int>(c->description.size()),
                     c->description.data());
        print_options(*c, out);
    }
}

// The option that set a model parameter: the model names parameters by the paper's symbols
// (ParameterError::parameter()), the command line by shorter spellings.
std::string option_for(std::string_view parameter, const Command& command) {
    static constexpr std::array<std::pair<std::string_view, std::string_view>, 20> kSpelling{{
        {"D", "--mirror-diameter-m"},
        {"f", "--focal-length-m"},
        {"D_o", "--obstruction-diameter-m"},
        {"D_t", "--beam-diameter-m"},
        {"theta", "--beam-divergence-rad"},
        {"d_f", "--core-diameter-m"},
        {"A_n", "--numerical-aperture"},
        {"z", "--z-m"},
        {"tolerance", "--tol"},
        {"q", "--q-um"},
        {"fiber_dx", "--fiber-dx-um"},
        {"fiber_dy", "--fiber-dy-um"},
        {"tilt_x", "--tilt-x-rad"},
        {"tilt_y", "--tilt-y-rad"},
        {"offset_x", "--offset-x-um"},
        {"offset_y", "--offset-y-um"},
        {"beam_points*mirror_points", "--mirror-points"},  // the ray-count limit
        {"plan.q_min_m", "--q-min-um"},
        {"plan.q_max_m", "--q-max-um"},
        {"plan.q_step_m", "--q-step-um"},
    }};
    const auto declared = [&](std::string_view option) {
        return std::any_of(command.options.begin(), command.options.end(),
                           [&](const OptionSpec& o) { return o.name == option; });
    };
    for (const auto& [p, option] : kSpelling) {
        if (p == parameter && declared(option)) return std::string(option);
    }
    // Otherwise the option is the parameter's name with '-' for '_' (fiber_dx -> --fiber-dx,
    // beam_points -> --beam-points), after any qualifier ("MonteCarloOptions::").
    const auto last = parameter.find_last_of(":.");
    std::string guess =
        "--" + std::string(parameter.substr(last == std::string_view::npos ? 0 : last + 1));
    std::replace(guess.begin(), guess.end(), '_', '-');
    if (declared(guess)) return guess;
    return std::string(parameter);
}

// One line, whatever the user typed: control characters in echoed input become '?'. An
// empty subject (nothing to name) leaves out its "SUBJECT: ".
void print_error(std::FILE* err, std::string_view subject, std::string_view message) {
    std::string line = "lidar-model: error: ";
    if (!subject.empty()) line += std::string(subject) + ": ";
    line += message;
    std::replace_if(
        line.begin(), line.end(), [](char c) { return static_cast<unsigned char>(c) < 0x20; }, '?');
    line += '\n';
    std::fputs(line.c_str(), err);
}

int dispatch(std::span<const std::string_view> args, std::FILE* out, const Command*& command) {
    if (args.empty()) {
        throw UsageError("", "no command given; see 'lidar-model --help'");
    }
    const std::string_view name = args[0];
    if (name == "--version") {
        if (args.size() > 1) throw UsageError(std::string(args[1]), "unexpected argument");
        std::fprintf(out, "%s\n", version_line("lidar-model").c_str());
        return kExitOk;
    }
    if (is_help(name) || name == "help") {
        if (name == "help" && args.size() > 1) {
            const Command* c = find_command(args[1]);
            std::size_t words = 1;
            if (c == nullptr && args.size() > 2) {
                c = find_command(std::string(args[1]) + " " + std::string(args[2]));
                words = 2;
            }
            if (c == nullptr) throw UsageError(std::string(args[1]), "unknown command");
            if (args.size() > 1 + words) {
                throw UsageError(std::string(args[1 + words]), "unexpected argument");
            }
            print_command_help(*c, out);
        } else {
            print_help(out);
        }
        return kExitOk;
    }
    command = find_command(name);
    std::size_t words = 1;
    // Two-word commands ("licel show").
    if (command == nullptr && args.size() > 1) {
        command = find_command(std::string(name) + " " + std::string(args[1]));
        words = 2;
    }
    if (command == nullptr) {
        throw UsageError(std::string(name),
                         "unknown command; expected table1, design, efficiency, simulate, "
                         "calibrate, plan, licel show, export-scc or help");
    }
    const auto rest = args.subspan(words);
    if (std::any_of(rest.begin(), rest.end(), is_help)) {
        print_command_help(*command, out);
        return kExitOk;
    }
    const ParsedOptions options(rest, command->options);
    command->run(options, out);
    return kExitOk;
}

}  // namespace

int run(std::span<const std::string_view> args, std::FILE* out, std::FILE* err) noexcept {
    const Command* command = nullptr;
    try {
        const int status = dispatch(args, out, command);
        if (std::fflush(out) != 0 || std::ferror(out) != 0) {
            print_error(err, "output", "writing the results failed");
            return kExitFailure;
        }
        return status;
    } catch (const UsageError& e) {
        print_error(err, e.subject(), e.what());
        return kExitUsage;
    } catch (const model::ParameterError& e) {
        const std::string subject =
            command != nullptr ? option_for(e.parameter(), *command) : e.parameter();
        // An option in another unit than the model's (um, nm) gets the message in its unit.
        const ScaledParameter* scaled = scaled_parameter(e.parameter());
        print_error(err, subject,
                    scaled != nullptr && scaled->option == subject ? message_in_unit(e, *scaled)
                                                                   : std::string(e.what()));
        return kExitUsage;
    } catch (const model::FocusInputError& e) {
        // The commands check their input up front; this names the command, not an option.
        print_error(err, command != nullptr ? command->name : "", e.what());
        return kExitUsage;
    } catch (const FileError& e) {
        print_error(err, e.subject(), e.what());
        return kExitFailure;
    } catch (const std::exception& e) {
        print_error(err, "internal error", e.what());
        return kExitFailure;
    } catch (...) {
        print_error(err, "internal error", "unknown exception");
        return kExitFailure;
    }
}

}  // namespace lidar::cli
