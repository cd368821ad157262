#pragma once

#include <atomic>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <pthread.h>
#include <sys/types.h>
#include <utility>
#include <vector>

#include "relicscan/drivers/driver_clock.h"
#include "relicscan/drivers/gpiod/gpio_chip.h"
#include "relicscan/drivers/step_executor.h"
#include "relicscan/drivers/turntable.h"

namespace relicscan::drivers {

/*
 * A stepper turntable on STEP/DIR/ENABLE outputs and an optional HOME input (edge events). Each
 * move is planned by planMove() and executed by executeSchedule() on one stepping thread that
 * lives as long as the table (made at the first enable(), SCHED_FIFO once when config.realtime);
 * lastMoveStats() says how late the steps went out. With config.lockMemory, enable() locks what
 * that thread touches (its own 128 KiB stack, this object with the job it runs: schedule,
 * options and stats are copied into it, not read from the caller's stack; the chip's and
 * libgpiod's line structures with the blocks they point to, libgpiod's code and the pages of the
 * stepping code), not the whole process: mlockall(MCL_FUTURE) would also lock every
 * later camera, display and image buffer. A refusal (RLIMIT_MEMLOCK) is logged, not fatal.
 * Homing turns in the positive direction at homeSpeedDegS until HOME becomes active (first
 * backing off if it already is), fails with -ETIMEDOUT after homeTimeoutS and with -EIO after
 * homeMaxTravelDeg. Without a HOME line, home() only declares the current position home.
 */
class GpioTurntable : public Turntable
{
public:
	/* Requests the lines; Result carries the reason (line busy, offset beyond the chip, ...). */
	static Result<std::unique_ptr<GpioTurntable>> create(const TurntableConfig &config,
							     std::unique_ptr<GpioChip> chip,
							     std::unique_ptr<DriverClock> clock);
	~GpioTurntable() override;

	std::string description() const override;
	ExecutionStats lastMoveStats() const;
	/* True when SCHED_FIFO was asked for and granted on the last move. */
	bool lastMoveRealtime() const { return lastRealtime_; }
	/* Bytes mlock()ed for the stepping thread (0: not asked, or refused). */
	size_t lockedBytes() const { return lockedBytes_; }
	/* The stepping thread's id (gettid), 0 before the first enable(). */
	pid_t steppingThreadId() const { return steppingTid_.load(); }
	/* The page-aligned regions locked (begin, length), and the lock call itself: mlock()
	 * (0 or -errno; lock false: munlock) unless a test puts its own before enable(). */
	const std::vector<std::pair<uintptr_t, size_t>> &lockedRegions() const { return lockedRegions_; }
	using MemoryLock = std::function<int(const void *address, size_t length, bool lock)>;
	void setMemoryLock(MemoryLock lock) { memoryLock_ = std::move(lock); }
	/* What the stepping thread reads and writes of a move (inside this object). */
	std::vector<std::pair<const void *, size_t>> jobMemory() const
	{
		return {{&job_, sizeof(job_)}};
	}

protected:
	int doEnable(bool on) override;
	int doHome() override;
	int doMove(int64_t microsteps, int64_t &done) override;
	void doStop() override;

private:
	class Output;

	GpioTurntable(const TurntableConfig &config, std::unique_ptr<GpioChip> chip,
		      std::unique_ptr<DriverClock> clock);
	int requestLines();
	/* Plans and runs on the stepping thread; done is signed. */
	int run(const StepSchedule &schedule, const ExecuteOptions &options, const StopToken &stop,
		int64_t &done, ExecutionStats &stats);
	ExecuteOptions baseOptions() const;
	int tooLate(const ExecutionStats &stats);
	int startSteppingThread();
	void steppingLoop();
	static void *steppingEntry(void *self);
	void lockSteppingMemory();

	TurntableConfig config_;
	std::unique_ptr<GpioChip> chip_;
	std::unique_ptr<DriverClock> clock_;
	int stepHandle_ = -1;
	int dirHandle_ = -1;
	int enableHandle_ = -1;
	int homeHandle_ = -1;
	bool homeLevel_ = false;
	mutable std::mutex statsMutex_;
	ExecutionStats lastStats_;
	bool lastRealtime_ = false;
	bool memoryLocked_ = false;
	size_t lockedBytes_ = 0;
	std::vector<std::pair<uintptr_t, size_t>> lockedRegions_; // unlocked with the table
	MemoryLock memoryLock_;

	/* The stepping thread and the one job it runs at a time (no allocation per move): copied in
	 * and out, so that all it touches is in this (locked) object, not on the caller's stack. */
	struct Job {
		StepSchedule schedule;
		ExecuteOptions options;
		StopToken stop;
		ExecutionStats stats;
		int result = 0;
	};
	std::mutex jobMutex_;
	std::condition_variable jobCv_;
	Job job_;
	bool jobPending_ = false;
	bool jobDone_ = false;
	bool quit_ = false;
	bool threadStarted_ = false;
	bool realtimeGranted_ = false;
	pthread_t thread_{};
	void *stack_ = nullptr;
	std::atomic<pid_t> steppingTid_{0};
};

} // namespace relicscan::drivers
