#pragma once
// Errors, in three tiers (after Drake's drake_assert.h):
//  - CWP_DEBUG_ASSERT(cond): internal assumption, checked in debug builds only.
//  - CWP_CHECK(cond): broken invariant of the library itself; always on, aborts.
//  - throw cwp::Error(...) / CWP_THROW_IF(cond, msg): bad user input; the message
//    names what is wrong and carries the offending values, on one line.
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <stdexcept>
#include <string>

namespace cwp {

/// Thrown for bad user input (files, options, data). `what()` is one line, ready
/// to be printed after "cwp: error: ".
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

namespace internal {
[[noreturn]] inline void CheckFailed(const char* cond, const char* file, int line) {
  std::fprintf(stderr, "cwp: internal error: CWP_CHECK(%s) failed at %s:%d\n", cond, file, line);
  std::abort();
}
template <typename... Args>
std::string Concat(const Args&... args) {
  std::ostringstream out;
  (out << ... << args);
  return out.str();
}
}  // namespace internal

}  // namespace cwp

#define CWP_CHECK(cond) \
  ((cond) ? static_cast<void>(0) : ::cwp::internal::CheckFailed(#cond, __FILE__, __LINE__))
#ifdef NDEBUG
#define CWP_DEBUG_ASSERT(cond) static_cast<void>(0)
#else
#define CWP_DEBUG_ASSERT(cond) CWP_CHECK(cond)
#endif
/// Throws cwp::Error with the streamed arguments concatenated when `cond` holds.
#define CWP_THROW_IF(cond, ...)                                         \
  do {                                                                  \
    if (cond) throw ::cwp::Error(::cwp::internal::Concat(__VA_ARGS__)); \
  } while (0)
