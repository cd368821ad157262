#include "relicscan/drivers/gpiod/gpio_turntable.h"

#include <cerrno>
#include <cmath>
#include <numbers>
#include <pthread.h>
#include <sched.h>
#include <set>
#include <sys/mman.h>
#include <thread>

#include "relicscan/common/log.h"

namespace relicscan::drivers {

namespace {

const auto &logger()
{
	static const auto l = log::category("gpiod");
	return l;
}

constexpr double kPi = std::numbers::pi;

} // namespace

/* The schedule's view of the lines. */
class GpioTurntable::Output : public StepOutput
{
public:
	Output(GpioTurntable &t) : t_(t) {}

	int setDirection(bool forward) override
	{
		int ret = t_.chip_->setValue(t_.dirHandle_, forward);
		if (ret < 0)
			return ret;
		return 0;
	}

	int pulse() override
	{
		if (int ret = t_.chip_->setValue(t_.stepHandle_, true); ret < 0)
			return ret;
		t_.clock_->sleepUntilNs(t_.clock_->nowNs() + t_.config_.stepPulseNs);
		return t_.chip_->setValue(t_.stepHandle_, false);
	}

	int homeActive(bool &active) override
	{
		/* Edges since the last look; on any, read the level itself (bounces end in it). */
		bool sawEdge = false;
		GpioEdgeEvent e;
		int ret;
		while ((ret = t_.chip_->waitEdge(t_.homeHandle_, 0, e)) == 0)
			sawEdge = true;
		if (ret != -ETIMEDOUT)
			return ret;
		if (sawEdge) {
			if ((ret = t_.chip_->getValue(t_.homeHandle_, t_.homeLevel_)) < 0)
				return ret;
		}
		active = t_.homeLevel_;
		return 0;
	}

private:
	GpioTurntable &t_;
};

Result<std::unique_ptr<GpioTurntable>> GpioTurntable::create(const TurntableConfig &config,
							     std::unique_ptr<GpioChip> chip,
							     std::unique_ptr<DriverClock> clock)
{
	using R = Result<std::unique_ptr<GpioTurntable>>;
	if (auto why = config.stepper.validate(); !why.empty())
		return R::failure(-EINVAL, why);
	if (!config.step.wired() || !config.dir.wired())
		return R::failure(-EINVAL, "the step and dir lines must be given");
	std::set<int> offsets;
	size_t wired = 0;
	for (const auto *l : {&config.step, &config.dir, &config.enable, &config.home}) {
		if (!l->wired())
			continue;
		++wired;
		offsets.insert(l->offset);
		if (unsigned(l->offset) >= chip->lineCount())
			return R::failure(-EINVAL, "line " + std::to_string(l->offset) + " beyond " +
							   chip->path() + " (" +
							   std::to_string(chip->lineCount()) + " lines)");
	}
	if (offsets.size() != wired)
		return R::failure(-EINVAL, "step, dir, enable and home must be different lines");
	if (config.stepPulseNs < 100 || config.stepPulseNs > 1'000'000)
		return R::failure(-EINVAL, "stepPulseNs must be in 100..1000000");
	std::unique_ptr<GpioTurntable> t(new GpioTurntable(config, std::move(chip), std::move(clock)));
	if (int ret = t->requestLines(); ret < 0)
		return R::failure(ret, t->lastError());
	return R(std::move(t));
}

GpioTurntable::GpioTurntable(const TurntableConfig &config, std::unique_ptr<GpioChip> chip,
			     std::unique_ptr<DriverClock> clock)
	: Turntable(config.stepper), config_(config), chip_(std::move(chip)), clock_(std::move(clock))
{
}

GpioTurntable::~GpioTurntable()
{
	/* Leave the motor unpowered and the lines free. */
	if (enableHandle_ >= 0)
		chip_->setValue(enableHandle_, false);
	for (int h : {stepHandle_, dirHandle_, enableHandle_, homeHandle_})
		if (h >= 0)
			chip_->release(h);
}

int GpioTurntable::requestLines()
{
	auto request = [&](const char *what, const GpioLineConfig &line, int &handle, bool output) {
		int ret = output ? chip_->requestOutput(line, false, handle)
				 : chip_->requestInput(line, true, handle);
		if (ret < 0)
			return fail(ret, std::string(what) + " line " + std::to_string(line.offset) + " of " +
						 chip_->path() + ": " + errorName(ret) +
						 (ret == -EBUSY ? " (used by another program: see gpioinfo)" : ""));
		return 0;
	};
	if (int ret = request("step", config_.step, stepHandle_, true); ret < 0)
		return ret;
	if (int ret = request("dir", config_.dir, dirHandle_, true); ret < 0)
		return ret;
	if (config_.enable.wired())
		if (int ret = request("enable", config_.enable, enableHandle_, true); ret < 0)
			return ret;
	if (config_.home.wired()) {
		if (int ret = request("home", config_.home, homeHandle_, false); ret < 0)
			return ret;
		if (int ret = chip_->getValue(homeHandle_, homeLevel_); ret < 0)
			return fail(ret, "home line: cannot read it");
	}
	return 0;
}

std::string GpioTurntable::description() const
{
	std::string d = "gpiod:" + chip_->path() + " step=" + std::to_string(config_.step.offset) +
			" dir=" + std::to_string(config_.dir.offset);
	if (config_.enable.wired())
		d += " enable=" + std::to_string(config_.enable.offset);
	if (config_.home.wired())
		d += " home=" + std::to_string(config_.home.offset);
	d += ", " + std::to_string(microstepsPerRevolution()) + " microsteps/rev";
	return d;
}

ExecutionStats GpioTurntable::lastMoveStats() const
{
	std::lock_guard lock(statsMutex_);
	return lastStats_;
}

int GpioTurntable::doEnable(bool on)
{
	if (on && config_.lockMemory && !memoryLocked_) {
		if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0)
			memoryLocked_ = true;
		else
			logger()->warn("mlockall: {} (continuing without locked memory)", errorName(-errno));
	}
	if (enableHandle_ < 0)
		return 0;
	if (int ret = chip_->setValue(enableHandle_, on); ret < 0)
		return fail(ret, "enable line: " + errorName(ret));
	return 0;
}

int GpioTurntable::run(const StepSchedule &schedule, const ExecuteOptions &options, int64_t &done,
		       ExecutionStats &stats)
{
	stop_ = false;
	int ret = 0;
	bool realtime = false;
	std::thread stepper([&] {
		if (config_.realtime) {
			sched_param p{};
			p.sched_priority = config_.realtimePriority;
			int err = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p);
			realtime = err == 0;
			if (err)
				logger()->warn("SCHED_FIFO {}: {} (stepping without it)", p.sched_priority,
					       errorName(-err));
		}
		Output output(*this);
		ret = executeSchedule(schedule, output, *clock_, stop_, options, stats);
	});
	stepper.join();
	done = stats.steps * schedule.direction;
	{
		std::lock_guard lock(statsMutex_);
		lastStats_ = stats;
		lastRealtime_ = realtime;
	}
	if (stats.lateSteps)
		logger()->debug("{} of {} steps late, worst {} us", stats.lateSteps, stats.steps,
				stats.maxLateNs / 1000);
	return ret;
}

int GpioTurntable::doMove(int64_t microsteps, int64_t &done)
{
	ExecuteOptions options;
	options.dirSetupNs = config_.dirSetupNs;
	ExecutionStats stats;
	const StepSchedule schedule = planMove(microsteps, stepperLimits(config_.stepper));
	int ret = run(schedule, options, done, stats);
	if (ret == -ECANCELED)
		return fail(ret, "move stopped after " + std::to_string(done) + " microsteps");
	if (ret < 0)
		return fail(ret, "move: " + errorName(ret) + " after " + std::to_string(done) +
					 " microsteps");
	return 0;
}

int GpioTurntable::doHome()
{
	if (homeHandle_ < 0)
		return 0;
	const StepperConfig &s = config_.stepper;
	const StepperLimits limits = stepperLimits(s, true);
	const int64_t start = clock_->nowNs();
	const int64_t deadline = start + int64_t(s.homeTimeoutS * 1e9);
	ExecuteOptions options;
	options.dirSetupNs = config_.dirSetupNs;
	options.deadlineNs = deadline;
	ExecutionStats stats;
	int64_t done = 0;

	Output output(*this);
	bool active = false;
	if (int ret = output.homeActive(active); ret < 0)
		return fail(ret, "home line: " + errorName(ret));
	if (active) {
		/* On the switch already: back off until it releases (at most 30 degrees). */
		options.stopAtHome = true;
		options.homeTarget = false;
		const StepSchedule away = planMove(-angleToMicrosteps(30.0 * kPi / 180.0), limits);
		int ret = run(away, options, done, stats);
		recordMovement(done);
		if (ret == -ETIMEDOUT)
			return fail(ret, "home switch still active at the timeout");
		if (ret < 0)
			return fail(ret, "backing off the home switch: " + errorName(ret));
		if (!stats.homeReached)
			return fail(-EIO, "home switch stays active after backing off 30 degrees (stuck?)");
		options.homeTarget = true;
	}

	const int64_t travel = angleToMicrosteps(s.homeMaxTravelDeg * kPi / 180.0);
	options.stopAtHome = true;
	const StepSchedule seek = planMove(travel, limits);
	int ret = run(seek, options, done, stats);
	recordMovement(done);
	if (ret == -ETIMEDOUT)
		return fail(ret, "home switch not reached within " + std::to_string(s.homeTimeoutS) +
					 " s (table stalled, or switch unplugged)");
	if (ret == -ECANCELED)
		return fail(ret, "homing stopped");
	if (ret < 0)
		return fail(ret, "homing: " + errorName(ret));
	if (!stats.homeReached)
		return fail(-EIO, "home switch not found within " + std::to_string(s.homeMaxTravelDeg) +
					  " degrees");
	return 0;
}

void GpioTurntable::doStop()
{
	stop_ = true;
}

} // namespace relicscan::drivers
