#pragma once

#include <atomic>
#include <memory>
#include <mutex>

#include "relicscan/drivers/driver_clock.h"
#include "relicscan/drivers/gpiod/gpio_chip.h"
#include "relicscan/drivers/step_executor.h"
#include "relicscan/drivers/turntable.h"

namespace relicscan::drivers {

/*
 * A stepper turntable on STEP/DIR/ENABLE outputs and an optional HOME input (edge events). Each
 * move is planned by planMove() and executed on a stepping thread of its own (SCHED_FIFO when
 * config.realtime) with absolute sleeps; lastMoveStats() says how late the steps went out.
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
	int run(const StepSchedule &schedule, const ExecuteOptions &options, int64_t &done,
		ExecutionStats &stats);

	TurntableConfig config_;
	std::unique_ptr<GpioChip> chip_;
	std::unique_ptr<DriverClock> clock_;
	int stepHandle_ = -1;
	int dirHandle_ = -1;
	int enableHandle_ = -1;
	int homeHandle_ = -1;
	bool homeLevel_ = false;
	std::atomic<bool> stop_{false};
	mutable std::mutex statsMutex_;
	ExecutionStats lastStats_;
	bool lastRealtime_ = false;
	bool memoryLocked_ = false;
};

} // namespace relicscan::drivers
