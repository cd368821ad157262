#pragma once

#include <cstdint>

namespace relicscan::drivers {

/* CLOCK_MONOTONIC in nanoseconds: the one time base of every driver timestamp (frame exposure
 * start, image on screen, button edges). */
int64_t monotonicNowNs();

constexpr int64_t kNsPerUs = 1'000;
constexpr int64_t kNsPerMs = 1'000'000;
constexpr int64_t kNsPerS = 1'000'000'000;

} // namespace relicscan::drivers
