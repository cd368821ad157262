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
	bool lockMemory = false;    // mlockall before moving
};

/*
 * A turntable. Public calls check state and limits, keep the position and log; the protected
 * hooks are the only thing a real, mock or sim table writes. All calls but stop() come from one
 * thread; stop() may come from any thread and makes a running move return -ECANCELED.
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
	/* Brakes a running move to rest (thread-safe); it returns -ECANCELED. The position stays exact. */
	int stop();

	double positionRad() const;
	int64_t positionMicrosteps() const { return position_.load(); }
	int64_t microstepsPerRevolution() const { return microstepsPerRev_; }
	bool enabled() const { return enabled_; }
	bool homed() const { return homed_; }
	const StepperConfig &stepperConfig() const { return stepper_; }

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

private:
	int moveToTarget(double targetRad);

	StepperConfig stepper_;
	int64_t microstepsPerRev_;
	std::atomic<int64_t> position_{0};
	double targetRad_ = 0.0; // last commanded absolute angle
	bool enabled_ = false;
	bool homed_ = false;
};

} // namespace relicscan::drivers
