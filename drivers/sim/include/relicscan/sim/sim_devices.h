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

	/* The camera's exposure: manual (exposureUs > 0, gain) or its own auto exposure (exposureUs
	 * 0), which after each frame moves the next frame's exposure toward a mean level of the rig's
	 * autoExposureTarget, as a camera left on auto does between the patterns of a scan. */
	void setExposure(double exposureUs, double gain);
	/* The exposure the next frame gets (microseconds) and the gain. */
	double exposureUs() const;
	double gain() const;
	bool manualExposure() const;
	/* Frames exposed under the camera's auto exposure so far. */
	uint64_t autoExposedFrames() const;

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
	bool manual_ = false;
	double exposureUs_;
	double gain_ = 1.0;
	uint64_t autoFrames_ = 0;
};

/* The world "sim" devices attach to; the default scene's when none was set. */
void setSimWorld(std::shared_ptr<SimWorld> world);
std::shared_ptr<SimWorld> simWorld();

/* Registers the "sim" scheme for the turntable, camera and projector with the drivers' factory
 * (idempotent). 0 or a negative errno. */
int registerSimBackends();

} // namespace relicscan::sim
