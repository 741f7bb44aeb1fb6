/// Choices a user names (a structure, a backend, a partitioner, ...), parsed once at the edge: an
/// enum and one table of its names, `names_of<E>`, from which parse, name and the list a message
/// gives all come.
///
///     template <> struct shell::names_of<colour> {
///         static constexpr const char* what = "colour";
///         static constexpr std::array<std::pair<colour, const char*>, 2> table{
///             {{colour::red, "red"}, {colour::blue, "blue"}}};
///     };
///     shell::parse<colour>("blue");  // colour::blue; "green" throws "unknown colour green (red or blue)"
#pragma once

#include <stdexcept>
#include <string>
#include <string_view>

namespace shell {

/// Specialised for each enum a user names: `what` (for messages) and `table` (value, name).
template <class E>
struct names_of;

/// "red, green or blue".
template <class E>
std::string listed() {
    std::string out;
    const auto& t = names_of<E>::table;
    for (std::size_t k = 0; k < t.size(); ++k)
        out += (k == 0 ? "" : (k + 1 == t.size() ? " or " : ", ")) + std::string(t[k].second);
    return out;
}

/// The value `text` names; throws std::invalid_argument naming every choice otherwise.
template <class E>
E parse(std::string_view text) {
    for (const auto& [value, n] : names_of<E>::table)
        if (text == n) return value;
    throw std::invalid_argument("unknown " + std::string(names_of<E>::what) + " " +
                                std::string(text) + " (" + listed<E>() + ")");
}

/// The name of `value`, as the user writes it.
template <class E>
const char* name(E value) {
    for (const auto& [v, n] : names_of<E>::table)
        if (v == value) return n;
    throw std::logic_error("a value of " + std::string(names_of<E>::what) + " without a name");
}

} // namespace shell
