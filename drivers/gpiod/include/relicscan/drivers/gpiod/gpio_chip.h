#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "relicscan/drivers/gpio_line.h"
#include "relicscan/drivers/result.h"

namespace relicscan::drivers {

/* A line as the chip describes it (hw-check). */
struct GpioLineInfo {
	unsigned offset = 0;
	std::string name;     // "GPIO17", or empty
	std::string consumer; // who holds it, or empty
	bool output = false;
	bool activeLow = false;
	bool used = false;
};

struct GpioChipInfo {
	std::string path;  // /dev/gpiochip0
	std::string name;  // gpiochip0
	std::string label; // pinctrl-bcm2711
	std::vector<GpioLineInfo> lines;
};

struct GpioEdgeEvent {
	bool rising = false;     // towards active (the line's active level already applied)
	int64_t timestampNs = 0; // kernel timestamp, CLOCK_MONOTONIC (Linux >= 5.7)
};

/*
 * The seam between the GPIO drivers and libgpiod: the line operations they use, nothing else.
 * gpiod_chip.cpp implements it with libgpiod 1.6 (the one file to port to libgpiod 2); tests
 * replace it with a scripted chip. Values are logical: true = active. Handles are small ints.
 */
class GpioChip
{
public:
	virtual ~GpioChip() = default;

	virtual std::string path() const = 0;
	virtual unsigned lineCount() const = 0;
	virtual int requestOutput(const GpioLineConfig &line, bool initialActive, int &handle) = 0;
	virtual int requestInput(const GpioLineConfig &line, bool edgeEvents, int &handle) = 0;
	virtual int setValue(int handle, bool active) = 0;
	virtual int getValue(int handle, bool &active) = 0;
	/* Waits for the next edge of an edge-event input: 0, -ETIMEDOUT (timeoutNs 0: only a look). */
	virtual int waitEdge(int handle, int64_t timeoutNs, GpioEdgeEvent &event) = 0;
	virtual void release(int handle) = 0;
	/* The memory setValue/getValue/waitEdge touch beyond the chip object itself (the library's
	 * line structures), for a stepping thread that locks what it uses. */
	virtual std::vector<std::pair<const void *, size_t>> steppingMemory() const { return {}; }
};

/* Opens a chip by path (the real one: openGpiodChip). */
using GpioChipOpener = std::function<Result<std::unique_ptr<GpioChip>>(const std::string &path)>;

/* The consumer name the drivers request lines with (gpioinfo shows it). */
constexpr const char *kGpioConsumer = "relicscan";

} // namespace relicscan::drivers
