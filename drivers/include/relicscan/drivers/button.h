#pragma once

#include <cstdint>
#include <string>

#include "relicscan/drivers/device.h"
#include "relicscan/drivers/gpio_line.h"

namespace relicscan::drivers {

struct ButtonConfig {
	std::string device = "mock"; // "gpiod:/dev/gpiochip0", "sim", "mock[:faults]"
	GpioLineConfig line;         // gpiod: the button's input line (pressed = active)
	double debounceMs = 20.0;    // an edge counts once the level held this long
	double longPressMs = 1500.0; // held this long: LongPress (sent while still held)
};

enum class ButtonEventType {
	Press,     // pressed and released before longPressMs
	LongPress, // held for longPressMs; its release sends nothing more
};

struct ButtonEvent {
	ButtonEventType type = ButtonEventType::Press;
	int64_t timestampNs = 0; // CLOCK_MONOTONIC of the debounced press edge
};

/* A push button, debounced, giving press and long-press events. */
class Button : public Device
{
public:
	DeviceKind kind() const override { return DeviceKind::Button; }

	/* Waits up to timeoutNs (0: poll, <0: forever) for the next event: 0, -ETIMEDOUT, else error. */
	[[nodiscard]] int waitEvent(int64_t timeoutNs, ButtonEvent &event);

protected:
	virtual int doWaitEvent(int64_t timeoutNs, ButtonEvent &event) = 0;
};

} // namespace relicscan::drivers
