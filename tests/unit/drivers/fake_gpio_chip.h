#pragma once

#include <cerrno>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <vector>

#include "relicscan/drivers/driver_clock.h"
#include "relicscan/drivers/gpiod/gpio_chip.h"

namespace relicscan::drivers::test {

/* Time that moves only when slept on; each sleep can be made late by a scripted amount. */
class FakeClock : public DriverClock
{
public:
	int64_t nowNs() override { return now_; }
	void sleepUntilNs(int64_t deadlineNs) override
	{
		++sleeps_;
		if (deadlineNs > now_)
			now_ = deadlineNs;
		if (lateEvery_ && sleeps_ % lateEvery_ == 0)
			now_ += lateByNs_;
		if (auto it = lateAt_.find(sleeps_); it != lateAt_.end())
			now_ += it->second;
	}
	/* The sleep-th sleep from now on (1 = the next) wakes byNs late. */
	void lateOnce(int64_t sleep, int64_t byNs) { lateAt_[sleeps_ + sleep] = byNs; }
	void advance(int64_t ns) { now_ += ns; }
	void makeLate(int every, int64_t byNs)
	{
		lateEvery_ = every;
		lateByNs_ = byNs;
	}

	int64_t now_ = 1'000'000'000;
	int64_t sleeps_ = 0;
	int lateEvery_ = 0;
	int64_t lateByNs_ = 0;
	std::map<int64_t, int64_t> lateAt_;
};

/* A shared handle so a test keeps looking at a clock the driver owns. */
class SharedClock : public DriverClock
{
public:
	explicit SharedClock(std::shared_ptr<FakeClock> c) : c_(std::move(c)) {}
	int64_t nowNs() override { return c_->nowNs(); }
	void sleepUntilNs(int64_t d) override { c_->sleepUntilNs(d); }

private:
	std::shared_ptr<FakeClock> c_;
};

struct FakeLineState {
	GpioLineConfig config;
	bool output = false;
	bool edges = false;
	bool value = false;
	std::vector<std::pair<int64_t, bool>> writes; // (time, value)
	std::deque<GpioEdgeEvent> pending;            // scripted edges (inputs)
	int rises = 0;                                // output rising writes
};

/*
 * A scripted chip: records requests and writes, replays input edges at their times (waitEdge
 * advances the fake clock), and can make the home line active after a number of STEP pulses.
 */
class FakeGpioState
{
public:
	unsigned lines = 54;
	std::shared_ptr<FakeClock> clock = std::make_shared<FakeClock>();
	std::map<int, FakeLineState> byHandle;
	std::vector<int> busyOffsets;
	int failWritesAfter = -1; // set/get fail with -EIO after this many writes
	bool gone = false;
	int writes = 0;
	int released = 0;

	/* Home: active once the step line has had this many pulses (forward); -1 never. */
	int stepOffset = -1;
	int homeOffset = -1;
	int64_t homeAfterSteps = -1;
	bool homeInitiallyActive = false;
	int64_t homeReleaseAfterSteps = -1; // with homeInitiallyActive: releases after these steps
	std::function<void(int64_t pulses)> onPulse; // after each STEP pulse's rising edge

	FakeLineState *byOffset(int offset)
	{
		for (auto &[h, l] : byHandle)
			if (l.config.offset == offset)
				return &l;
		return nullptr;
	}
};

class FakeGpioChip : public GpioChip
{
public:
	explicit FakeGpioChip(std::shared_ptr<FakeGpioState> s) : s_(std::move(s)) {}

	std::string path() const override { return "/dev/gpiochip-fake"; }
	unsigned lineCount() const override { return s_->lines; }

	int requestOutput(const GpioLineConfig &line, bool initial, int &handle) override
	{
		return request(line, true, false, initial, handle);
	}
	int requestInput(const GpioLineConfig &line, bool edges, int &handle) override
	{
		bool initial = line.offset == s_->homeOffset && s_->homeInitiallyActive;
		return request(line, false, edges, initial, handle);
	}
	int setValue(int handle, bool active) override
	{
		if (s_->gone)
			return -ENODEV;
		auto it = s_->byHandle.find(handle);
		if (it == s_->byHandle.end() || !it->second.output)
			return -EBADF;
		if (s_->failWritesAfter >= 0 && s_->writes >= s_->failWritesAfter)
			return -EIO;
		++s_->writes;
		auto &l = it->second;
		if (active && !l.value)
			++l.rises;
		l.value = active;
		l.writes.push_back({s_->clock->nowNs(), active});
		if (l.config.offset == s_->stepOffset && active) {
			onStep(l.rises);
			if (s_->onPulse)
				s_->onPulse(l.rises);
		}
		return 0;
	}
	int getValue(int handle, bool &active) override
	{
		if (s_->gone)
			return -ENODEV;
		auto it = s_->byHandle.find(handle);
		if (it == s_->byHandle.end())
			return -EBADF;
		active = it->second.value;
		return 0;
	}
	int waitEdge(int handle, int64_t timeoutNs, GpioEdgeEvent &event) override
	{
		if (s_->gone)
			return -ENODEV;
		auto it = s_->byHandle.find(handle);
		if (it == s_->byHandle.end() || !it->second.edges)
			return -EBADF;
		auto &l = it->second;
		const int64_t now = s_->clock->nowNs();
		if (!l.pending.empty() && l.pending.front().timestampNs <= now + timeoutNs) {
			event = l.pending.front();
			l.pending.pop_front();
			if (event.timestampNs > now)
				s_->clock->now_ = event.timestampNs;
			l.value = event.rising;
			return 0;
		}
		s_->clock->now_ = now + timeoutNs;
		return -ETIMEDOUT;
	}
	void release(int handle) override
	{
		if (s_->byHandle.erase(handle))
			++s_->released;
	}

private:
	int request(const GpioLineConfig &line, bool output, bool edges, bool initial, int &handle)
	{
		if (s_->gone)
			return -ENODEV;
		for (int b : s_->busyOffsets)
			if (b == line.offset)
				return -EBUSY;
		handle = next_++;
		FakeLineState st;
		st.config = line;
		st.output = output;
		st.edges = edges;
		st.value = initial;
		s_->byHandle[handle] = st;
		return 0;
	}

	void onStep(int64_t pulses)
	{
		FakeLineState *home = s_->byOffset(s_->homeOffset);
		if (!home)
			return;
		/* Counted from the last direction change is overkill here: a test sets one script. */
		if (s_->homeInitiallyActive && pulses == s_->homeReleaseAfterSteps)
			home->pending.push_back({false, s_->clock->nowNs()});
		if (s_->homeAfterSteps >= 0 && pulses == s_->homeAfterSteps)
			home->pending.push_back({true, s_->clock->nowNs()});
	}

	std::shared_ptr<FakeGpioState> s_;
	int next_ = 1;
};

} // namespace relicscan::drivers::test
