#include "relicscan/drivers/button_debouncer.h"

namespace relicscan::drivers {

ButtonDebouncer::ButtonDebouncer(int64_t debounceNs, int64_t longPressNs)
	: debounceNs_(debounceNs < 0 ? 0 : debounceNs), longPressNs_(longPressNs)
{
}

void ButtonDebouncer::advance(int64_t timeNs)
{
	if (raw_ != stable_ && timeNs - rawSinceNs_ >= debounceNs_) {
		stable_ = raw_;
		if (stable_) {
			pressStartNs_ = rawSinceNs_;
			longSent_ = false;
		} else if (!longSent_) {
			events_.push_back({ButtonEventType::Press, pressStartNs_});
		}
	}
	if (stable_ && raw_ && !longSent_ && timeNs - pressStartNs_ >= longPressNs_) {
		events_.push_back({ButtonEventType::LongPress, pressStartNs_});
		longSent_ = true;
	}
}

void ButtonDebouncer::reset(bool pressed, int64_t timeNs)
{
	raw_ = stable_ = pressed;
	rawSinceNs_ = pressStartNs_ = timeNs;
	longSent_ = pressed;
	events_.clear();
}

void ButtonDebouncer::edge(bool pressed, int64_t timeNs)
{
	advance(timeNs);
	if (pressed != raw_) {
		raw_ = pressed;
		rawSinceNs_ = timeNs;
	}
}

std::optional<ButtonEvent> ButtonDebouncer::poll(int64_t nowNs)
{
	advance(nowNs);
	if (events_.empty())
		return std::nullopt;
	ButtonEvent e = events_.front();
	events_.pop_front();
	return e;
}

int64_t ButtonDebouncer::nextDueNs() const
{
	if (!events_.empty())
		return 0;
	if (raw_ != stable_)
		return rawSinceNs_ + debounceNs_;
	if (stable_ && !longSent_)
		return pressStartNs_ + longPressNs_;
	return kNever;
}

} // namespace relicscan::drivers
