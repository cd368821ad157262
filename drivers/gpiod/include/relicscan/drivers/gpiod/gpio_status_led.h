#pragma once

#include <condition_variable>
#include <memory>
#include <mutex>
#include <thread>

#include "relicscan/drivers/gpiod/gpio_chip.h"
#include "relicscan/drivers/status_led.h"

namespace relicscan::drivers {

/*
 * The status LED on an output line. set() writes the pattern's first level before it returns;
 * a blinking pattern is then played by a thread of its own (ledLevelAt / ledNextChangeNs), which
 * sleeps between changes and ends with the object (the LED is left off).
 */
class GpioStatusLed : public StatusLed
{
public:
	static Result<std::unique_ptr<GpioStatusLed>> create(const StatusLedConfig &config,
							     std::unique_ptr<GpioChip> chip);
	~GpioStatusLed() override;

	std::string description() const override;
	/* The level last written (true = on). */
	bool level() const;

protected:
	int doSet(LedPattern pattern, unsigned errorCode) override;

private:
	GpioStatusLed(const StatusLedConfig &config, std::unique_ptr<GpioChip> chip);
	void play();

	StatusLedConfig config_;
	std::unique_ptr<GpioChip> chip_;
	int handle_ = -1;

	mutable std::mutex mutex_;
	std::condition_variable cv_;
	LedPattern pattern_ = LedPattern::Off;
	unsigned code_ = 0;
	int64_t startNs_ = 0;
	uint64_t generation_ = 0;
	bool level_ = false;
	bool quit_ = false;
	std::thread thread_;
};

} // namespace relicscan::drivers
