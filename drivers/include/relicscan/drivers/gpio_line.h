#pragma once

namespace relicscan::drivers {

enum class GpioBias {
	AsIs,
	PullUp,
	PullDown,
	Disabled,
};

/* One GPIO line of a chip: its offset (-1: not wired), whether it is active low, and (inputs)
 * its bias. */
struct GpioLineConfig {
	int offset = -1;
	bool activeLow = false;
	GpioBias bias = GpioBias::AsIs;

	bool wired() const { return offset >= 0; }
};

} // namespace relicscan::drivers
