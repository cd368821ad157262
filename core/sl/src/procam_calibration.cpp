#include "relicscan/sl/procam_calibration.h"

#include "relicscan/common/log.h"
#include "relicscan/sl/turntable_axis.h"

namespace relicscan::sl {

ProcamCalibrationResult calibrateProcam(const std::vector<BoardObservation> &observations, const BoardSpec &board,
					int cameraWidth, int cameraHeight, int projectorWidth, int projectorHeight,
					const ProcamCalibrationOptions &options)
{
	ProcamCalibrationResult r;
	auto log = log::category("sl");
	std::vector<const BoardObservation *> found;
	std::vector<std::vector<Eigen::Vector2f>> corners;
	for (const auto &o : observations) {
		if (o.corners.empty())
			continue;
		found.push_back(&o);
		corners.push_back(o.corners);
	}
	r.posesUsed = found.size();
	CameraCalibrationResult cam = calibrateCameraFromCorners(corners, board, cameraWidth, cameraHeight);
	if (!cam.status.ok()) {
		r.status = cam.status;
		return r;
	}
	TurntableAxisResult axis;
	if (options.estimateAxis) {
		/* The turntable first: its known angles constrain the camera (refineWithTurntable()). */
		std::vector<AxisObservation> ax;
		for (size_t i = 0; i < found.size(); ++i)
			ax.push_back({cam.cameraFromBoard[i], found[i]->turntableRad, found[i]->placement});
		axis = estimateTurntableAxis(ax, board);
		if (!axis.status.ok()) {
			r.status = axis.status;
			return r;
		}
		const TurntableRefinementResult ref = refineWithTurntable(cam.camera, ax, corners, axis, board);
		if (ref.status.ok()) {
			log->info("turntable refinement: rms {:.4f} px (independent poses {:.4f} px)", ref.rmsPx, cam.rms);
			cam.camera = ref.camera;
			cam.cameraFromBoard = ref.cameraFromBoard;
			cam.rms = ref.rmsPx;
			/* The refined poses are exact turns about the refined axis; the fit of the
			 * independent poses says how well the board poses agreed with one axis. */
			const double fitRms = axis.rmsMm;
			axis = ref.axis;
			axis.rmsMm = fitRms;
		}
	}
	log->info("camera: fx {:.2f} fy {:.2f} cx {:.2f} cy {:.2f} rms {:.4f} px ({} poses)", cam.camera.fx,
		  cam.camera.fy, cam.camera.cx, cam.camera.cy, cam.rms, found.size());
	const ProjectorCalibrationResult proj =
		calibrateProjectorFromPlanes(cam.camera, cam.cameraFromBoard, found, projectorWidth, projectorHeight);
	if (!proj.status.ok()) {
		r.status = proj.status;
		return r;
	}
	log->info("projector: fx {:.2f} fy {:.2f} cx {:.2f} cy {:.2f} rms {:.4f} px, stereo rms {:.4f} px ({} points)",
		  proj.projector.fx, proj.projector.fy, proj.projector.cx, proj.projector.cy, proj.rmsProjector,
		  proj.rmsStereo, proj.points);
	Calibration &c = r.calibration;
	c.camera = cam.camera;
	c.projector = proj.projector;
	c.projectorFromCamera = proj.projectorFromCamera;
	c.rmsCamera = cam.rms;
	c.rmsProjector = proj.rmsProjector;
	c.rmsStereo = proj.rmsStereo;
	r.projectorPoints = proj.points;
	if (options.estimateAxis) {
		c.hasAxis = true;
		c.axisPoint = axis.point;
		c.axisDirection = axis.direction;
		r.axisRmsMm = axis.rmsMm;
		log->info("turntable axis: point ({:.3f}, {:.3f}, {:.3f}) direction ({:.5f}, {:.5f}, {:.5f}) rms {:.4f} mm",
			  axis.point.x(), axis.point.y(), axis.point.z(), axis.direction.x(), axis.direction.y(),
			  axis.direction.z(), axis.rmsMm);
	}
	return r;
}

} // namespace relicscan::sl
