#include "relicscan/drivers/gpiod/gpio_button.h"

#include <algorithm>
#include <cerrno>

#include "relicscan/drivers/clock.h"

namespace relicscan::drivers {

namespace {

constexpr int64_t kMaxWaitNs = kNsPerS; // a wait "forever" is a loop of these

} // namespace

Result<std::unique_ptr<GpioButton>> GpioButton::create(const ButtonConfig &config,
						       std::unique_ptr<GpioChip> chip,
						       std::unique_ptr<DriverClock> clock)
{
	using R = Result<std::unique_ptr<GpioButton>>;
	if (!config.line.wired())
		return R::failure(-EINVAL, "the button line must be given");
	if (unsigned(config.line.offset) >= chip->lineCount())
		return R::failure(-EINVAL, "line " + std::to_string(config.line.offset) + " beyond " +
						   chip->path());
	if (!(config.debounceMs >= 0.0 && config.debounceMs <= 500.0))
		return R::failure(-EINVAL, "debounceMs must be in 0..500");
	if (!(config.longPressMs > config.debounceMs))
		return R::failure(-EINVAL, "longPressMs must be longer than debounceMs");
	std::unique_ptr<GpioButton> b(new GpioButton(config, std::move(chip), std::move(clock)));
	int ret = b->chip_->requestInput(config.line, true, b->handle_);
	if (ret < 0)
		return R::failure(ret, "button line " + std::to_string(config.line.offset) + " of " +
					       b->chip_->path() + ": " + errorName(ret));
	bool level = false;
	if ((ret = b->chip_->getValue(b->handle_, level)) < 0)
		return R::failure(ret, "button line: cannot read it");
	b->debouncer_.reset(level, b->clock_->nowNs());
	return R(std::move(b));
}

GpioButton::GpioButton(const ButtonConfig &config, std::unique_ptr<GpioChip> chip,
		       std::unique_ptr<DriverClock> clock)
	: config_(config), chip_(std::move(chip)), clock_(std::move(clock)),
	  debouncer_(int64_t(config.debounceMs * kNsPerMs), int64_t(config.longPressMs * kNsPerMs))
{
}

GpioButton::~GpioButton()
{
	if (handle_ >= 0)
		chip_->release(handle_);
}

std::string GpioButton::description() const
{
	return "gpiod:" + chip_->path() + " button=" + std::to_string(config_.line.offset);
}

int GpioButton::doWaitEvent(int64_t timeoutNs, ButtonEvent &event)
{
	const int64_t start = clock_->nowNs();
	const int64_t deadline = timeoutNs < 0 ? ButtonDebouncer::kNever : start + timeoutNs;
	GpioEdgeEvent edge;
	for (;;) {
		int ret;
		while ((ret = chip_->waitEdge(handle_, 0, edge)) == 0)
			debouncer_.edge(edge.rising, edge.timestampNs);
		if (ret != -ETIMEDOUT)
			return fail(ret, "button line: " + errorName(ret));

		/* The events drained, the line's level itself: a bounce longer than the kernel's queue
		 * (16 events) loses the newest edges, the release among them, and the button would stay
		 * pressed into a long press. A level that differs from what the edges said is an edge
		 * now (the time is read first: an edge queued after it is later, in order). */
		const int64_t now = clock_->nowNs();
		bool level = false;
		if ((ret = chip_->getValue(handle_, level)) < 0)
			return fail(ret, "button line: cannot read it: " + errorName(ret));
		if (level != debouncer_.rawPressed())
			debouncer_.edge(level, now);

		if (auto e = debouncer_.poll(now)) {
			event = *e;
			return 0;
		}
		if (now >= deadline)
			return -ETIMEDOUT;
		const int64_t until = std::min(deadline, debouncer_.nextDueNs());
		const int64_t wait = std::clamp<int64_t>(until - now, 0, kMaxWaitNs);
		ret = chip_->waitEdge(handle_, wait, edge);
		if (ret == 0)
			debouncer_.edge(edge.rising, edge.timestampNs);
		else if (ret != -ETIMEDOUT)
			return fail(ret, "button line: " + errorName(ret));
	}
}

} // namespace relicscan::drivers
