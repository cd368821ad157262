#pragma once

namespace relicscan::drivers {

/* One GPIO line of a chip: its offset (-1: not wired) and whether it is active low. */
struct GpioLineConfig {
	int offset = -1;
	bool activeLow = false;

	bool wired() const { return offset >= 0; }
};

} // namespace relicscan::drivers
