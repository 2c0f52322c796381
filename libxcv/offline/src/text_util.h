// Small helpers shared by the offline library's sources (private header): printf-style
// formatting of messages, a monotonic clock for timings, the common Status constructors.
#pragma once

#include <string>

#include "xcv/status.h"

namespace xcv::offline {

/// printf into a std::string (messages up to 1023 characters; longer ones are cut).
std::string Format(const char* fmt, ...) __attribute__((format(printf, 1, 2)));

/// Seconds on a monotonic clock (for durations only).
double Seconds();

inline Status Invalid(std::string message) {
  return Status::Error(StatusCode::kInvalidArgument, std::move(message));
}

inline Status NotFound(std::string message) {
  return Status::Error(StatusCode::kNotFound, std::move(message));
}

}  // namespace xcv::offline
