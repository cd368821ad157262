#include "relicscan/drivers/turntable.h"

#include <cerrno>
#include <cmath>
#include <numbers>

#include "relicscan/common/log.h"
#include "relicscan/drivers/clock.h"

namespace relicscan::drivers {

namespace {

const auto &logger()
{
	static const auto l = log::category("turntable");
	return l;
}

constexpr double kMaxAbsAngleRad = 1.0e5 * 2.0 * std::numbers::pi; // 100000 revolutions

} // namespace

int64_t StepperConfig::microstepsPerRevolution() const
{
	return std::llround(double(fullStepsPerRev) * microsteps * gearRatio);
}

std::string StepperConfig::validate() const
{
	if (fullStepsPerRev <= 0)
		return "fullStepsPerRev must be > 0";
	if (microsteps <= 0 || microsteps > 256)
		return "microsteps must be in 1..256";
	if (!(gearRatio > 0.0) || !std::isfinite(gearRatio))
		return "gearRatio must be > 0";
	const double exact = double(fullStepsPerRev) * microsteps * gearRatio;
	if (std::abs(exact - std::round(exact)) > 1e-6)
		return "fullStepsPerRev * microsteps * gearRatio must be a whole number of microsteps "
		       "(it is " + std::to_string(exact) + ")";
	if (!(maxSpeedDegS > 0.0) || !std::isfinite(maxSpeedDegS))
		return "maxSpeedDegS must be > 0";
	if (!(accelDegS2 > 0.0) || !std::isfinite(accelDegS2))
		return "accelDegS2 must be > 0";
	if (!(homeSpeedDegS > 0.0) || homeSpeedDegS > maxSpeedDegS)
		return "homeSpeedDegS must be in (0, maxSpeedDegS]";
	if (!(homeTimeoutS > 0.0))
		return "homeTimeoutS must be > 0";
	if (!(homeMaxTravelDeg > 0.0))
		return "homeMaxTravelDeg must be > 0";
	if (!std::isfinite(homeOffsetDeg))
		return "homeOffsetDeg must be finite";
	return {};
}

Turntable::Turntable(const StepperConfig &stepper)
	: stepper_(stepper), microstepsPerRev_(std::max<int64_t>(1, stepper.microstepsPerRevolution()))
{
}

int64_t Turntable::angleToMicrosteps(double angleRad) const
{
	return std::llround(angleRad / (2.0 * std::numbers::pi) * double(microstepsPerRev_));
}

double Turntable::positionRad() const
{
	return double(position_.load()) * 2.0 * std::numbers::pi / double(microstepsPerRev_);
}

int Turntable::refuseIfStopped(const char *what)
{
	if (!stopPending())
		return 0;
	clearStop();
	return fail(-ECANCELED, std::string(what) + ": stopped (stop() came before it began)");
}

void Turntable::answerStop(int ret)
{
	if (ret == -ECANCELED)
		clearStop();
}

int Turntable::enable(bool on)
{
	int ret = doEnable(on);
	if (ret < 0)
		return ret;
	if (!on)
		clearStop(); // de-energised: nothing left to stop
	enabled_ = on;
	logger()->debug("{}", on ? "enabled" : "disabled");
	return 0;
}

int Turntable::home()
{
	if (!enabled_)
		return fail(-EPERM, "home: turntable not enabled");
	homed_ = false;
	if (int ret = refuseIfStopped("home"); ret < 0) {
		targetRad_ = positionRad();
		return ret;
	}
	int ret = doHome();
	lastMoveEndNs_ = monotonicNowNs();
	answerStop(ret);
	if (ret < 0) {
		targetRad_ = positionRad();
		return ret;
	}
	const double offsetRad = stepper_.homeOffsetDeg * std::numbers::pi / 180.0;
	position_ = angleToMicrosteps(offsetRad);
	targetRad_ = offsetRad;
	homed_ = true;
	logger()->debug("homed at {} microsteps", position_.load());
	return 0;
}

int Turntable::rotateBy(double angleRad)
{
	if (!std::isfinite(angleRad))
		return fail(-EINVAL, "rotateBy: angle is not finite");
	return moveToTarget(targetRad_ + angleRad);
}

int Turntable::rotateTo(double angleRad)
{
	if (!std::isfinite(angleRad))
		return fail(-EINVAL, "rotateTo: angle is not finite");
	return moveToTarget(angleRad);
}

int Turntable::moveToTarget(double targetRad)
{
	if (!enabled_)
		return fail(-EPERM, "rotate: turntable not enabled");
	if (std::abs(targetRad) > kMaxAbsAngleRad)
		return fail(-ERANGE, "rotate: target beyond 100000 revolutions");
	const int64_t target = angleToMicrosteps(targetRad);
	const int64_t delta = target - position_.load();
	if (delta == 0) {
		targetRad_ = targetRad;
		return 0;
	}
	if (int ret = refuseIfStopped("rotate"); ret < 0)
		return ret;
	int64_t done = 0;
	int ret = doMove(delta, done);
	lastMoveEndNs_ = monotonicNowNs();
	answerStop(ret);
	position_ += done;
	if (ret == -ETIME)
		homed_ = false; // steps may have slipped: the position is no longer known to be true
	if (ret == 0 && done != delta)
		ret = fail(-EIO, "rotate: moved " + std::to_string(done) + " of " +
					 std::to_string(delta) + " microsteps");
	if (ret < 0) {
		/* Continue from where the table is, not from where it should have got. */
		targetRad_ = positionRad();
		return ret;
	}
	targetRad_ = targetRad;
	logger()->trace("moved {} microsteps to {}", delta, position_.load());
	return 0;
}

int Turntable::stop()
{
	stopRequests_.fetch_add(1, std::memory_order_acq_rel);
	doStop();
	return 0;
}

} // namespace relicscan::drivers
