/// shellrt's command-line options beyond what CLI11 checks itself: whole numbers and byte counts
/// checked before CLI11 converts them, the choices of shell/pipeline/choices.hpp parsed once, and
/// plastimatch's number lists ("512 512").
#pragma once

#include "drr_command.hpp"

#include "shell/named.hpp"
#include "shell/shell_layout.hpp"

#include <CLI/CLI.hpp>

#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace shellrt_cli {

/// `text` as a whole number in decimal from lo to hi, rewritten without leading zeros; or what
/// is wrong with it ("is out of range (LO to HI)").
template <class T>
std::string whole_number(std::string& text, T lo, T hi) {
    const std::size_t sign = !text.empty() && text[0] == '-' ? 1 : 0;
    if (text.size() == sign || text.find_first_not_of("0123456789", sign) != std::string::npos)
        return text + " is not a whole number";
    T value{};
    const char* end = text.data() + text.size();
    const auto [stop, error] = std::from_chars(text.data(), end, value);
    if (error != std::errc{} || stop != end || value < lo || value > hi)
        return text + " is out of range (" + std::to_string(lo) + " to " + std::to_string(hi) + ")";
    text = std::to_string(value);
    return {};
}

/// A whole number from lo to hi, checked and rewritten before CLI11 converts it: CLI11 reads
/// "010" as octal, turns "-1" into the largest value of an unsigned option, and saturates a
/// number past 64 bits. A transform, so that it runs before any other check of the option.
template <class T>
CLI::Validator whole(T lo = std::numeric_limits<T>::min(), T hi = std::numeric_limits<T>::max()) {
    return CLI::Validator([lo, hi](std::string& text) { return whole_number(text, lo, hi); }, "");
}

/// --max-memory's number before its unit (512M), checked and rewritten as whole() does it, for
/// the same reasons.
CLI::Validator byte_count() {
    return CLI::Validator(
        [](std::string& text) -> std::string {
            const std::size_t unit = std::min(text.find_first_not_of("-0123456789"), text.size());
            std::string number = text.substr(0, unit);
            if (number.empty()) return text + " is not a byte count (bytes, or 512M, 4G)";
            const std::string problem =
                whole_number<std::uint64_t>(number, 0, std::numeric_limits<std::uint64_t>::max());
            if (!problem.empty()) return text + problem.substr(number.size());
            text = number + text.substr(unit);
            return {};
        },
        "");
}

/// The layouts' names (shell::layouts), for --layout.
std::vector<std::string> layout_choices() {
    std::vector<std::string> names;
    shell::any_layout([&](auto tag) {
        names.push_back(decltype(tag)::type::name);
        return false;
    });
    return names;
}

/// An option naming one of E's choices (shell/named.hpp): checked against its names (with the
/// message the Python module gives too), parsed into `value` once, and listed in the help with
/// `value` as the default.
template <class E>
CLI::Option* add_choice(CLI::App* command, const std::string& flags, E& value,
                        const std::string& help) {
    const CLI::Validator named(
        [](std::string& text) -> std::string {
            try {
                shell::parse<E>(text);
                return {};
            } catch (const std::invalid_argument& e) {
                return e.what();
            }
        },
        "{" + shell::listed<E>() + "}");
    return command
        ->add_option_function<std::string>(
            flags, [&value](const std::string& text) { value = shell::parse<E>(text); }, help)
        ->check(named)
        ->default_str(shell::name(value));
}

/// --layout and --max-memory, the same on build, drr and trace.
void add_memory_options(CLI::App* command, shell::rt::scene_request& q) {
    command
        ->add_option("--layout", q.layout,
                     "Shell unit layout: paper (faces, edges, corners), faces (faces only), "
                     "compressed (a face with one region beyond it in one unit) or narrow "
                     "(compressed, in 4-byte words naming a table of regions); a scene keeps "
                     "its own (default paper)")
        ->check(CLI::IsMember(layout_choices()));
    command
        ->add_option("--max-memory", q.max_memory,
                     "refuse, before building, a structure larger than this, and before "
                     "reading, a request whose images and rays would take more (bytes, or with "
                     "a unit: 512M, 4G; K/M/G are powers of 1024)")
        ->transform(CLI::AsSizeValue(false))
        ->transform(byte_count()); // transforms run last added first: this one before the units
}

/// N numbers from one argument ("512 512", "0 0 1"; commas also separate), as plastimatch takes
/// them.
template <std::size_t N>
std::array<double, N> numbers(const std::string& option, const std::string& text) {
    std::string spaced = text;
    for (char& c : spaced)
        if (c == ',') c = ' ';
    std::istringstream in(spaced);
    std::array<double, N> out{};
    for (std::size_t i = 0; i < N; ++i)
        if (!(in >> out[i]))
            throw std::invalid_argument(option + " needs " + std::to_string(N) +
                                        " numbers, not \"" + text + "\"");
    std::string rest;
    if (in >> rest)
        throw std::invalid_argument(option + " needs " + std::to_string(N) + " numbers, not \"" +
                                    text + "\"");
    return out;
}

/// Two pixel counts from one argument ("512 512"), each whole and within an int: a larger count
/// would wrap into a small or negative one.
std::array<int, 2> pixel_counts(const std::string& option, const std::string& text) {
    const auto wh = numbers<2>(option, text);
    std::array<int, 2> out{};
    for (std::size_t i = 0; i < 2; ++i) {
        if (wh[i] != std::floor(wh[i]))
            throw std::invalid_argument(option + " needs whole pixel counts, not \"" + text + "\"");
        if (!(wh[i] >= 1 && wh[i] <= std::numeric_limits<int>::max())) {
            char value[32];
            std::snprintf(value, sizeof value, "%.17g", wh[i]);
            throw std::invalid_argument(option + ": " + value + " is out of range (1 to " +
                                        std::to_string(std::numeric_limits<int>::max()) +
                                        " pixels)");
        }
        out[i] = int(wh[i]);
    }
    return out;
}

/// "1 view", "16 views".
std::string plural(std::size_t n, const char* noun) {
    return std::to_string(n) + " " + noun + (n == 1 ? "" : "s");
}

/// --tolerance-check and --seed, for drr and trace.
void add_tolerance_check(CLI::App& app, shell::rt::scene_request& q) {
    add_choice(&app, "--tolerance-check", q.check,
               "certified: every body pixel within the tolerance by construction (a certified "
               "bound per pixel, exact retrace where it does not prove it); sampled: checked on "
               "random exact rays, a statistical claim");
    app.add_option("--seed", q.seed, "of the random exact rays a lossy result is measured on")
        ->capture_default_str();
}

} // namespace shellrt_cli
