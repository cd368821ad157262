#pragma once

#include <atomic>
#include <cstdint>
#include <string>

#include "relicscan/drivers/device.h"
#include "relicscan/drivers/gpio_line.h"

namespace relicscan::drivers {

/* The mechanics of a stepper-driven turntable. Speeds and accelerations are of the table. */
struct StepperConfig {
	int fullStepsPerRev = 200; // of the motor
	int microsteps = 16;       // driver setting (MS1..MS3 pins)
	double gearRatio = 1.0;    // motor revolutions per table revolution
	double maxSpeedDegS = 60.0;
	double accelDegS2 = 120.0;
	double homeSpeedDegS = 15.0;   // constant speed while seeking the home switch
	double homeTimeoutS = 40.0;    // home() fails with -ETIMEDOUT after this
	double homeMaxTravelDeg = 400; // ... or with -EIO after this much travel without the switch
	double homeOffsetDeg = 0.0;    // table angle at which the home switch triggers

	/* fullStepsPerRev * microsteps * gearRatio, rounded; validate() checks it is an integer. */
	int64_t microstepsPerRevolution() const;
	/* Empty when usable, else the reason ("gearRatio must be > 0", ...). */
	std::string validate() const;
};

/*
 * The stop requests a moving thread has to answer: stop() bumps requests; an operation is
 * stopped while requests differs from handled (the count answered already), so a stop is never
 * lost between the check and the move, or between two runs of one operation.
 */
struct StopToken {
	const std::atomic<uint64_t> *requests = nullptr;
	uint64_t handled = 0;

	bool stopped() const { return requests && requests->load(std::memory_order_acquire) != handled; }
};

struct TurntableConfig {
	std::string device = "mock"; // "gpiod:/dev/gpiochip0", "sim", "mock[:faults]"
	StepperConfig stepper;

	/* gpiod: the driver's lines. dir.activeLow reverses the direction. */
	GpioLineConfig step;
	GpioLineConfig dir;
	GpioLineConfig enable; // optional
	GpioLineConfig home;   // optional: without it home() only zeroes the position
	int stepPulseNs = 2'000;    // STEP high time (A4988: >= 1 us, TMC2209: >= 100 ns)
	int dirSetupNs = 1'000;     // DIR change to first STEP edge
	bool realtime = false;      // SCHED_FIFO for the stepping thread
	int realtimePriority = 50;
	bool lockMemory = false;    // lock the stepping thread's memory (stack, code, data) at enable
	/* A step later than this fails the move with -ETIME (the table was held still at speed and
	 * may have slipped; the table is then no longer homed). 0: no limit. */
	int64_t stepLateLimitNs = 20'000'000;
	/* After a move the plate (and the relic on it) rings for a while: frames exposed before
	 * settleNs after the move's last step are not used (Turntable::settledAtNs()). */
	int64_t settleNs = 0;
};

/*
 * A turntable. Public calls check state and limits, keep the position and log; the protected
 * hooks are the only thing a real, mock or sim table writes. All calls but stop() come from one
 * thread; stop() may come from any thread and makes a running move return -ECANCELED.
 *
 * A stop is never lost: one that comes while no move runs stops the next home(), rotateBy() or
 * rotateTo() (-ECANCELED before anything moves). It stays pending until an operation has
 * answered it with -ECANCELED, or until enable(false) or clearStop().
 *
 * Position is kept in microsteps. rotateBy() and rotateTo() aim at an absolute target angle and
 * round only that, so a thousand rotateBy(2*pi/7) end exactly where the arithmetic says: no drift.
 */
class Turntable : public Device
{
public:
	explicit Turntable(const StepperConfig &stepper);

	DeviceKind kind() const override { return DeviceKind::Turntable; }

	[[nodiscard]] int enable(bool on);
	/* Seeks the home switch; on success the position is homeOffsetDeg. -ETIMEDOUT, -EIO. */
	[[nodiscard]] int home();
	[[nodiscard]] int rotateBy(double angleRad);
	/* Absolute, unwrapped angle: rotateTo(4*pi) from 0 turns twice. */
	[[nodiscard]] int rotateTo(double angleRad);
	/* Brakes a running move to rest (thread-safe); it returns -ECANCELED. The position stays exact.
	 * With no move running, the next one returns -ECANCELED at once. */
	int stop();
	/* A stop() not yet answered (thread-safe). */
	bool stopPending() const { return stopRequests_.load(std::memory_order_acquire) != stopsHandled_.load(); }
	/* Forgets a pending stop (the caller has answered it otherwise). */
	void clearStop() { stopsHandled_ = stopRequests_.load(std::memory_order_acquire); }

	double positionRad() const;
	int64_t positionMicrosteps() const { return position_.load(); }
	int64_t microstepsPerRevolution() const { return microstepsPerRev_; }
	bool enabled() const { return enabled_; }
	bool homed() const { return homed_; }
	const StepperConfig &stepperConfig() const { return stepper_; }

	/* When the last move (rotate or home) ended (CLOCK_MONOTONIC; 0 before any), and from when
	 * the plate is still: that plus settleNs. The factory sets settleNs from the config. */
	int64_t lastMoveEndNs() const { return lastMoveEndNs_; }
	void setSettleNs(int64_t settleNs) { settleNs_ = settleNs < 0 ? 0 : settleNs; }
	int64_t settleNs() const { return settleNs_; }
	int64_t settledAtNs() const { return lastMoveEndNs_ ? lastMoveEndNs_ + settleNs_ : 0; }

protected:
	virtual int doEnable(bool on) = 0;
	/* Moves towards the switch until it triggers; 0 when found. */
	virtual int doHome() = 0;
	/* Moves by microsteps (signed), blocking; done = microsteps actually made, also on failure. */
	virtual int doMove(int64_t microsteps, int64_t &done) = 0;
	/* Called from any thread while doMove() or doHome() may run. */
	virtual void doStop() = 0;

	int64_t angleToMicrosteps(double angleRad) const;
	/* For hooks that move outside doMove() (homing): keeps the position true if homing fails. */
	void recordMovement(int64_t microsteps) { position_ += microsteps; }
	/* What a hook's move must watch: stopped while a stop() is not yet answered. */
	StopToken stopToken() const { return {&stopRequests_, stopsHandled_.load()}; }

private:
	int moveToTarget(double targetRad);
	/* -ECANCELED for an operation that a pending stop refuses, else 0. */
	int refuseIfStopped(const char *what);
	/* After an operation returned ret: a -ECANCELED answers the stops requested so far. */
	void answerStop(int ret);

	StepperConfig stepper_;
	int64_t microstepsPerRev_;
	std::atomic<int64_t> position_{0};
	double targetRad_ = 0.0; // last commanded absolute angle
	int64_t lastMoveEndNs_ = 0;
	int64_t settleNs_ = 0;
	bool enabled_ = false;
	bool homed_ = false;
	std::atomic<uint64_t> stopRequests_{0};
	std::atomic<uint64_t> stopsHandled_{0}; // written by the moving thread only
};

} // namespace relicscan::drivers
