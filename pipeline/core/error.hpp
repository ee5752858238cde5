#pragma once
#include <stdexcept>
#include <string>

namespace roomtrace {

// Thrown for bad input; what() is one line naming the file, line/offset/field and the problem.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Thrown when an option violates its rule; the message names field, value and rule.
class OptionError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

}  // namespace roomtrace
