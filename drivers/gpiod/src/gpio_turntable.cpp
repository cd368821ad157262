#include "relicscan/drivers/gpiod/gpio_turntable.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <pthread.h>
#include <sched.h>
#include <set>
#include <sys/mman.h>
#include <sys/resource.h>
#include <unistd.h>
#include <vector>

#include "relicscan/common/log.h"

/* The stepping code is in a section of its own so that it can be locked without the rest. */
extern "C" {
extern const char __start_relicscan_rt_text[] __attribute__((weak));
extern const char __stop_relicscan_rt_text[] __attribute__((weak));
}

namespace relicscan::drivers {

namespace {

const auto &logger()
{
	static const auto l = log::category("gpiod");
	return l;
}

constexpr double kPi = std::numbers::pi;
constexpr size_t kStackBytes = 128 * 1024;
constexpr size_t kPage = 4096;

} // namespace

/* The schedule's view of the lines. */
class GpioTurntable::Output : public StepOutput
{
public:
	Output(GpioTurntable &t) : t_(t) {}

	int setDirection(bool forward) override;
	int pulse() override;
	int homeActive(bool &active) override;

private:
	GpioTurntable &t_;
};

RELICSCAN_STEPPING_CODE int GpioTurntable::Output::setDirection(bool forward)
{
	return t_.chip_->setValue(t_.dirHandle_, forward);
}

RELICSCAN_STEPPING_CODE int GpioTurntable::Output::pulse()
{
	if (int ret = t_.chip_->setValue(t_.stepHandle_, true); ret < 0)
		return ret;
	t_.clock_->sleepUntilNs(t_.clock_->nowNs() + t_.config_.stepPulseNs);
	return t_.chip_->setValue(t_.stepHandle_, false);
}

RELICSCAN_STEPPING_CODE int GpioTurntable::Output::homeActive(bool &active)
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
	: Turntable(config.stepper), config_(config), chip_(std::move(chip)), clock_(std::move(clock)),
	  memoryLock_([](const void *address, size_t length, bool lock) {
		  return (lock ? mlock(address, length) : munlock(address, length)) == 0 ? 0 : -errno;
	  })
{
}

GpioTurntable::~GpioTurntable()
{
	if (threadStarted_) {
		{
			std::lock_guard lock(jobMutex_);
			quit_ = true;
		}
		jobCv_.notify_all();
		pthread_join(thread_, nullptr);
		munmap(stack_, kStackBytes);
	}
	for (const auto &[begin, length] : lockedRegions_)
		memoryLock_(reinterpret_cast<const void *>(begin), length, false);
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
	if (on) {
		if (int ret = startSteppingThread(); ret < 0)
			return ret;
		if (config_.lockMemory && !memoryLocked_)
			lockSteppingMemory();
	}
	if (enableHandle_ < 0)
		return 0;
	if (int ret = chip_->setValue(enableHandle_, on); ret < 0)
		return fail(ret, "enable line: " + errorName(ret));
	return 0;
}

ExecuteOptions GpioTurntable::baseOptions() const
{
	ExecuteOptions options;
	options.dirSetupNs = config_.dirSetupNs;
	options.lateLimitNs = config_.stepLateLimitNs;
	return options;
}

int GpioTurntable::tooLate(const ExecutionStats &stats)
{
	char b[256];
	std::snprintf(b, sizeof(b),
		      "step %lld went out %.1f ms late (limit %.1f ms): the stepping thread was held off "
		      "and the table may have slipped (Klipper's \"timer too close\"); home again",
		      (long long)stats.tooLateStep, double(stats.tooLateNs) / 1e6,
		      double(config_.stepLateLimitNs) / 1e6);
	return fail(-ETIME, b);
}

namespace {

std::string kib(size_t bytes)
{
	return std::to_string((bytes + 1023) / 1024) + " KiB";
}

} // namespace

void *GpioTurntable::steppingEntry(void *self)
{
	static_cast<GpioTurntable *>(self)->steppingLoop();
	return nullptr;
}

int GpioTurntable::startSteppingThread()
{
	if (threadStarted_)
		return 0;
	/* Its own stack, so that locking it locks 128 KiB and not the default 8 MiB. */
	stack_ = mmap(nullptr, kStackBytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_STACK, -1, 0);
	if (stack_ == MAP_FAILED) {
		stack_ = nullptr;
		return fail(-ENOMEM, "stepping thread: no memory for its stack");
	}
	pthread_attr_t attr;
	pthread_attr_init(&attr);
	pthread_attr_setstack(&attr, stack_, kStackBytes);
	const int err = pthread_create(&thread_, &attr, &GpioTurntable::steppingEntry, this);
	pthread_attr_destroy(&attr);
	if (err) {
		munmap(stack_, kStackBytes);
		stack_ = nullptr;
		return fail(-err, "stepping thread: " + errorName(-err));
	}
	pthread_setname_np(thread_, "relicscan-step");
	threadStarted_ = true;
	std::unique_lock lock(jobMutex_);
	jobCv_.wait(lock, [&] { return steppingTid_.load() != 0; }); // running, its priority set
	return 0;
}

RELICSCAN_STEPPING_CODE void GpioTurntable::steppingLoop()
{
	if (config_.realtime) {
		sched_param p{};
		p.sched_priority = config_.realtimePriority;
		const int err = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p);
		realtimeGranted_ = err == 0;
		if (err)
			logger()->warn("SCHED_FIFO {}: {} (stepping without it: CAP_SYS_NICE, or RLIMIT_RTPRIO "
				       "/ LimitRTPRIO= for the station's user)",
				       p.sched_priority, errorName(-err));
	}
	Output output(*this);
	std::unique_lock lock(jobMutex_);
	steppingTid_ = pid_t(gettid());
	jobCv_.notify_all();
	for (;;) {
		jobCv_.wait(lock, [&] { return quit_ || (jobPending_ && !jobDone_); });
		if (quit_)
			return;
		lock.unlock();
		job_.result = executeSchedule(job_.schedule, output, *clock_, job_.stop, job_.options, job_.stats);
		lock.lock();
		jobDone_ = true;
		jobCv_.notify_all();
	}
}

void GpioTurntable::lockSteppingMemory()
{
	/* What the stepping thread touches: its stack, this object (and its Output, on that stack),
	 * the chip object and the library's line structures, and the stepping code. libc, libm and
	 * the vDSO stay unlocked: their pages are shared by every process and stay resident. */
	std::vector<std::pair<const void *, size_t>> regions = {
		{stack_, kStackBytes}, {this, sizeof(*this)}, {chip_.get(), 512}, {clock_.get(), 64}};
	for (const auto &r : chip_->steppingMemory())
		regions.push_back(r);
	const auto rtBegin = reinterpret_cast<uintptr_t>(&__start_relicscan_rt_text[0]);
	const auto rtEnd = reinterpret_cast<uintptr_t>(&__stop_relicscan_rt_text[0]);
	if (rtBegin && rtEnd > rtBegin)
		regions.push_back({&__start_relicscan_rt_text[0], size_t(rtEnd - rtBegin)});
	/* Whole pages, overlapping ones merged (the line structs and what they point to share pages). */
	std::vector<std::pair<uintptr_t, uintptr_t>> pages;
	for (const auto &[address, length] : regions)
		if (address && length)
			pages.push_back({uintptr_t(address) & ~(kPage - 1),
					 (uintptr_t(address) + length + kPage - 1) & ~(kPage - 1)});
	std::sort(pages.begin(), pages.end());
	std::vector<std::pair<uintptr_t, uintptr_t>> merged;
	for (const auto &p : pages)
		if (!merged.empty() && p.first <= merged.back().second)
			merged.back().second = std::max(merged.back().second, p.second);
		else
			merged.push_back(p);
	size_t total = 0;
	for (const auto &[begin, end] : merged) {
		if (const int err = memoryLock_(reinterpret_cast<const void *>(begin), end - begin, true); err < 0) {
			rlimit rl{};
			getrlimit(RLIMIT_MEMLOCK, &rl);
			logger()->warn("mlock {} for the stepping thread: {} (RLIMIT_MEMLOCK {} for this user; "
				       "LimitMEMLOCK= in the unit raises it); stepping with unlocked memory",
				       kib(end - begin), errorName(err),
				       rl.rlim_cur == RLIM_INFINITY ? std::string("unlimited") : kib(rl.rlim_cur));
			for (const auto &[b, n] : lockedRegions_)
				memoryLock_(reinterpret_cast<const void *>(b), n, false);
			lockedRegions_.clear();
			return;
		}
		total += end - begin;
		lockedRegions_.push_back({begin, end - begin});
	}
	lockedBytes_ = total;
	memoryLocked_ = true;
	logger()->debug("locked {} for the stepping thread", kib(total));
}

int GpioTurntable::run(const StepSchedule &schedule, const ExecuteOptions &options, const StopToken &stop,
		       int64_t &done, ExecutionStats &stats)
{
	if (int ret = startSteppingThread(); ret < 0)
		return ret;
	int ret = 0;
	{
		std::unique_lock lock(jobMutex_);
		job_.schedule = schedule;
		job_.options = options;
		job_.stop = stop;
		job_.stats = stats;
		job_.result = 0;
		jobPending_ = true;
		jobDone_ = false;
		jobCv_.notify_all();
		jobCv_.wait(lock, [&] { return jobDone_; });
		jobPending_ = false;
		stats = job_.stats;
		ret = job_.result;
	}
	done = stats.steps * schedule.direction;
	{
		std::lock_guard lock(statsMutex_);
		lastStats_ = stats;
		lastRealtime_ = realtimeGranted_;
	}
	if (stats.lateSteps || stats.replans)
		logger()->debug("{} of {} steps late, worst {} us, {} re-plans", stats.lateSteps, stats.steps,
				stats.maxLateNs / 1000, stats.replans);
	return ret;
}

int GpioTurntable::doMove(int64_t microsteps, int64_t &done)
{
	const ExecuteOptions options = baseOptions();
	ExecutionStats stats;
	const StepSchedule schedule = planMove(microsteps, stepperLimits(config_.stepper));
	int ret = run(schedule, options, stopToken(), done, stats);
	if (ret == -ETIME)
		return tooLate(stats);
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
	/* One token for the back-off and the seek: a stop between them is not lost. */
	const StopToken stop = stopToken();
	ExecuteOptions options = baseOptions();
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
		int ret = run(away, options, stop, done, stats);
		recordMovement(done);
		if (ret == -ETIME)
			return tooLate(stats);
		if (ret == -ECANCELED)
			return fail(ret, "homing stopped while backing off the switch");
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
	int ret = run(seek, options, stop, done, stats);
	recordMovement(done);
	if (ret == -ETIME)
		return tooLate(stats);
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
	/* Turntable::stop() counted the request; the stepping thread watches the count. */
}

} // namespace relicscan::drivers
