#pragma once

#include <cstdint>
#include <deque>
#include <limits>
#include <optional>

#include "relicscan/drivers/button.h"

namespace relicscan::drivers {

/*
 * Turns raw edges of a button line into Press / LongPress events (pure: times come in, no clock).
 * A level counts once it held debounceNs; the press time is that of the raw edge which began it.
 * LongPress is sent once the press has lasted longPressNs, while still held; Press on a release
 * before that. Edges must come in time order.
 */
class ButtonDebouncer
{
public:
	ButtonDebouncer(int64_t debounceNs, int64_t longPressNs);

	/* The level at start-up: a button held then sends nothing until released and pressed again. */
	void reset(bool pressed, int64_t timeNs);
	/* A raw edge: the line is now `pressed`, since timeNs. */
	void edge(bool pressed, int64_t timeNs);
	/* The next event due by nowNs, if any. */
	std::optional<ButtonEvent> poll(int64_t nowNs);
	/* When poll() could next give something without a new edge (max int64: never). */
	int64_t nextDueNs() const;
	bool pressed() const { return stable_; }
	/* The raw level the edges so far leave the line at (debounced or not yet). */
	bool rawPressed() const { return raw_; }

	static constexpr int64_t kNever = std::numeric_limits<int64_t>::max();

private:
	void advance(int64_t timeNs);

	int64_t debounceNs_;
	int64_t longPressNs_;
	bool raw_ = false;
	int64_t rawSinceNs_ = 0;
	bool stable_ = false;
	int64_t pressStartNs_ = 0;
	bool longSent_ = false;
	std::deque<ButtonEvent> events_;
};

} // namespace relicscan::drivers
