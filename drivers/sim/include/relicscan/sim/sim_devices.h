#pragma once

#include <memory>
#include <mutex>

#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/image.h"

namespace relicscan::sim {

/* What the sim camera, projector and turntable share: the rig, the table's angle, what the
 * projector shows, and the view geometry of the current angle (computed once per angle). */
class SimWorld
{
public:
	explicit SimWorld(const SceneConfig &scene);

	const VirtualRig &rig() const { return rig_; }

	void setTurntableRad(double angleRad);
	double turntableRad() const;
	void show(sl::Image pattern);
	/* What stands on the plate: the relic (the default) or the calibration board in a placement,
	 * as a person would stand it there during a calibration on the station's devices. */
	void setSubject(const Subject &subject);
	/* The camera's frame of what is shown now, grey or RGB. The view's geometry is cast once per
	 * turntable angle; each frame gets its own noise. */
	sl::Image capture(bool colour);

private:
	VirtualRig rig_;
	mutable std::mutex mutex_;
	double angleRad_ = 0.0;
	sl::Image pattern_;
	std::unique_ptr<ViewGeometry> view_;
	double viewAngle_ = 0.0;
	Subject subject_;
	bool subjectChanged_ = false;
	uint64_t frames_ = 0;
};

/* The world "sim" devices attach to; the default scene's when none was set. */
void setSimWorld(std::shared_ptr<SimWorld> world);
std::shared_ptr<SimWorld> simWorld();

/* Registers the "sim" scheme for the turntable, camera and projector with the drivers' factory
 * (idempotent). 0 or a negative errno. */
int registerSimBackends();

} // namespace relicscan::sim
