#include "relicscan/sim/sim_calibration.h"

#include <cmath>

#include "relicscan/sl/decode.h"
#include "relicscan/sl/reflectance.h"

namespace relicscan::sim {

sl::BoardSpec simBoardSpec(const SceneConfig &scene)
{
	return {scene.board.cols, scene.board.rows, scene.board.squareMm, scene.board.liftMm};
}

std::vector<BoardPlacement> defaultBoardPlacements()
{
	return {
		{0.0, {0.0, 0.0}, 0.0},
		{-25.0, {0.0, 0.0}, 0.0},
		{25.0, {0.0, 0.0}, 0.0},
		{0.0, {0.0, 55.0}, 0.0},
		{0.0, {0.0, -55.0}, 0.0},
		{20.0, {55.0, 0.0}, 0.0},
		{-20.0, {-55.0, 0.0}, 0.0},
	};
}

sl::ProcamCalibrationResult calibrateSim(const VirtualRig &rig, const SimCalibrationOptions &options)
{
	const RigConfig &cfg = rig.scene().rig;
	const sl::BoardSpec board = simBoardSpec(rig.scene());
	auto ps = sl::makePatternSet(rigPatternOptions(cfg, true));
	if (!ps.status.ok())
		return {ps.status, {}, 0, 0, 0.0};
	sl::DecodeOptions dopt;
	dopt.gamma = 1.0 / cfg.cameraGamma;
	std::vector<sl::BoardObservation> obs;
	/* The white balance from the board's white squares in colour, at the first angle of each
	 * placement (white and black frames as an RGB camera gives them). */
	std::vector<sl::WhiteBalanceResult> balance;
	sl::ReflectanceOptions ropt;
	ropt.gamma = dopt.gamma;
	const sl::Image whitePattern = ps.set.render(ps.set.indexOf(sl::FrameKind::White));
	const sl::Image blackPattern = ps.set.render(ps.set.indexOf(sl::FrameKind::Black));
	const int total = static_cast<int>(options.placements.size() * options.anglesDeg.size());
	int done = 0;
	uint64_t seed = options.seed;
	for (size_t p = 0; p < options.placements.size(); ++p) {
		const BoardPlacement &bp = options.placements[p];
		Subject subject;
		subject.kind = Subject::Kind::Board;
		subject.boardTiltDeg = bp.tiltDeg;
		subject.boardOffsetMm = bp.offsetMm;
		subject.boardYawDeg = bp.yawDeg;
		for (double angleDeg : options.anglesDeg) {
			if (options.cancel && options.cancel->load()) {
				sl::ProcamCalibrationResult cancelled;
				cancelled.status = {StatusCode::Internal, "calibration: cancelled on request"};
				return cancelled;
			}
			const double rad = angleDeg * M_PI / 180.0;
			const ViewGeometry view = rig.computeView(rad, subject);
			const std::vector<sl::Image> frames = captureSequence(rig, view, ps.set, seed);
			seed += 1000;
			const sl::DecodeResult decoded = sl::decode(ps.set, frames, dopt);
			sl::BoardObservation o =
				sl::observeBoard(frames[ps.set.indexOf(sl::FrameKind::White)], decoded, board);
			o.turntableRad = rad;
			o.placement = static_cast<int>(p);
			if (angleDeg == options.anglesDeg.front() && !o.corners.empty())
				balance.push_back(sl::measureWhiteBalance(rig.renderColor(view, whitePattern, seed + 1),
									  rig.renderColor(view, blackPattern, seed + 2), o.corners,
									  board, ropt));
			obs.push_back(std::move(o));
			if (options.progress)
				options.progress(++done, total);
		}
	}
	sl::ProcamCalibrationOptions copt;
	copt.estimateAxis = true;
	sl::ProcamCalibrationResult r = sl::calibrateProcam(obs, board, cfg.camera.width, cfg.camera.height,
							   cfg.projector.width, cfg.projector.height, copt);
	if (const sl::WhiteBalanceResult wb = sl::combineWhiteBalance(balance); r.status.ok() && wb.status.ok())
		r.calibration.whiteBalance = wb.gain;
	return r;
}

} // namespace relicscan::sim
