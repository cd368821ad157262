#include "relicscan/drivers/gpiod/gpio_status_led.h"

#include <cerrno>
#include <chrono>

#include "relicscan/common/log.h"
#include "relicscan/drivers/clock.h"

namespace relicscan::drivers {

Result<std::unique_ptr<GpioStatusLed>> GpioStatusLed::create(const StatusLedConfig &config,
							     std::unique_ptr<GpioChip> chip)
{
	using R = Result<std::unique_ptr<GpioStatusLed>>;
	if (!config.line.wired())
		return R::failure(-EINVAL, "the LED line must be given");
	if (unsigned(config.line.offset) >= chip->lineCount())
		return R::failure(-EINVAL, "line " + std::to_string(config.line.offset) + " beyond " +
						   chip->path());
	std::unique_ptr<GpioStatusLed> led(new GpioStatusLed(config, std::move(chip)));
	int ret = led->chip_->requestOutput(config.line, false, led->handle_);
	if (ret < 0)
		return R::failure(ret, "LED line " + std::to_string(config.line.offset) + " of " +
					       led->chip_->path() + ": " + errorName(ret));
	led->thread_ = std::thread([l = led.get()] { l->play(); });
	return R(std::move(led));
}

GpioStatusLed::GpioStatusLed(const StatusLedConfig &config, std::unique_ptr<GpioChip> chip)
	: config_(config), chip_(std::move(chip))
{
}

GpioStatusLed::~GpioStatusLed()
{
	{
		std::lock_guard lock(mutex_);
		quit_ = true;
	}
	cv_.notify_all();
	if (thread_.joinable())
		thread_.join();
	if (handle_ >= 0) {
		chip_->setValue(handle_, false);
		chip_->release(handle_);
	}
}

std::string GpioStatusLed::description() const
{
	return "gpiod:" + chip_->path() + " led=" + std::to_string(config_.line.offset);
}

bool GpioStatusLed::level() const
{
	std::lock_guard lock(mutex_);
	return level_;
}

int GpioStatusLed::doSet(LedPattern pattern, unsigned errorCode)
{
	std::unique_lock lock(mutex_);
	const bool first = ledLevelAt(pattern, errorCode, 0);
	if (int ret = chip_->setValue(handle_, first); ret < 0)
		return fail(ret, "LED line: " + errorName(ret));
	level_ = first;
	pattern_ = pattern;
	code_ = errorCode;
	startNs_ = monotonicNowNs();
	++generation_;
	lock.unlock();
	cv_.notify_all();
	return 0;
}

void GpioStatusLed::play()
{
	static const auto logger = log::category("gpiod");
	std::unique_lock lock(mutex_);
	while (!quit_) {
		const uint64_t gen = generation_;
		const int64_t since = monotonicNowNs() - startNs_;
		const bool want = ledLevelAt(pattern_, code_, since);
		if (want != level_) {
			if (int ret = chip_->setValue(handle_, want); ret < 0)
				logger->warn("LED line: {}", errorName(ret));
			else
				level_ = want;
		}
		const int64_t next = ledNextChangeNs(pattern_, code_, since);
		auto changed = [&] { return quit_ || generation_ != gen; };
		if (next < 0) {
			cv_.wait(lock, changed);
		} else {
			/* steady_clock is CLOCK_MONOTONIC on Linux, the clock of startNs_. */
			const auto wake = std::chrono::steady_clock::time_point(
				std::chrono::nanoseconds(startNs_ + next));
			cv_.wait_until(lock, wake, changed);
		}
	}
}

} // namespace relicscan::drivers
