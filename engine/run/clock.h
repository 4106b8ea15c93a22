// Wall time as the study commands and runs measure it: a steady clock, in seconds.
#pragma once

#include <chrono>

namespace shearstudy {

inline double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace shearstudy
