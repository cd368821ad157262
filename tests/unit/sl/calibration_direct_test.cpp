/* The calibration's steps against a known rig: board poses turned about a known turntable axis
 * and seen by a known camera and projector. estimateTurntableAxis, refineWithTurntable,
 * calibrateCameraFromCorners and calibrateProjectorFromPlanes must give that rig back, and
 * findBoardCorners must find the corners of a rendered board where the camera projects them. */
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "relicscan/sl/calibrate_camera.h"
#include "relicscan/sl/calibrate_projector.h"
#include "relicscan/sl/calibration.h"
#include "relicscan/sl/turntable_axis.h"

using namespace relicscan;

namespace
{

sl::CameraModel trueCamera()
{
	sl::CameraModel c;
	c.width = 1280;
	c.height = 960;
	c.fx = 1400.0;
	c.fy = 1403.0;
	c.cx = 645.5;
	c.cy = 476.25;
	c.dist = {-0.08, 0.05, 3e-4, -2e-4, 0.0};
	return c;
}

sl::BoardSpec board()
{
	sl::BoardSpec b;
	b.cols = 9;
	b.rows = 7;
	b.squareMm = 12.0;
	b.liftMm = 15.0;
	return b;
}

/* The turntable axis in the camera frame: the plate 450 mm away, below the optical axis, its
 * axis tilted back by 25 degrees (the camera looks down on the plate). */
sl::Calibration axisTruth()
{
	sl::Calibration c;
	c.hasAxis = true;
	c.axisPoint = Eigen::Vector3d(6.0, 70.0, 450.0);
	c.axisDirection
	    = Eigen::Vector3d(0.03, -std::cos(25.0 * M_PI / 180.0), std::sin(25.0 * M_PI / 180.0))
		  .normalized();
	return c;
}

double angleDeg(const Eigen::Vector3d &a, const Eigen::Vector3d &b)
{
	return std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / M_PI;
}

double rotationDeg(const Eigen::Matrix3d &a, const Eigen::Matrix3d &b)
{
	return Eigen::AngleAxisd(a * b.transpose()).angle() * 180.0 / M_PI;
}

/* A board standing on the plate, facing the camera at turntable angle 0, tilted by tiltDeg about
 * the vertical and leaning back by leanDeg, its lowest row of corners board().liftMm above the
 * plate; seen at the turntable angles given: camera from board = (turntable from camera)^-1 Rz(a)
 * (turntable from board). */
std::vector<sl::AxisObservation> placement(
    int id, double offsetMm, double tiltDeg, double leanDeg, const std::vector<double> &anglesDeg)
{
	const sl::BoardSpec b = board();
	const sl::Pose cameraFromTurntable = axisTruth().turntableFromCamera().inverse();
	/* Board x along turntable +Y, board y down (-Z), board z away from the camera (-X). */
	Eigen::Matrix3d R;
	R.col(0) = Eigen::Vector3d(0, 1, 0);
	R.col(1) = Eigen::Vector3d(0, 0, -1);
	R.col(2) = R.col(0).cross(R.col(1));
	R = Eigen::AngleAxisd(tiltDeg * M_PI / 180.0, Eigen::Vector3d::UnitZ())
	    * Eigen::AngleAxisd(leanDeg * M_PI / 180.0, Eigen::Vector3d::UnitY()) * R;
	/* The lowest row's middle corner at (offsetMm, 0, liftMm). */
	const Eigen::Vector3d lowMiddle(
	    0.5 * (b.cols - 1) * b.squareMm, (b.rows - 1) * b.squareMm, 0.0);
	const sl::Pose turntableFromBoard {
	    R, Eigen::Vector3d(offsetMm, 0.0, b.liftMm) - R * lowMiddle};
	std::vector<sl::AxisObservation> out;
	for (double deg : anglesDeg) {
		sl::AxisObservation o;
		o.turntableRad = deg * M_PI / 180.0;
		o.placement = id;
		const sl::Pose turn {
		    Eigen::AngleAxisd(o.turntableRad, Eigen::Vector3d::UnitZ()).toRotationMatrix(),
		    Eigen::Vector3d::Zero()};
		o.cameraFromBoard = cameraFromTurntable * turn * turntableFromBoard;
		out.push_back(o);
	}
	return out;
}

/* Three placements (one upright, one turned and leaning back, one leaning forward), five angles
 * each. */
std::vector<sl::AxisObservation> observations()
{
	std::vector<sl::AxisObservation> all;
	for (const auto &p : {placement(0, 10.0, 0.0, 0.0, {-40, -20, 0, 20, 40}),
		 placement(1, -20.0, 25.0, 20.0, {-30, -10, 10, 30, 50}),
		 placement(2, 25.0, -20.0, -15.0, {-50, -25, 0, 25})})
		all.insert(all.end(), p.begin(), p.end());
	return all;
}

/* Hand-held views for Zhang's method, as a calibration guide asks for: the board 320 mm away at
 * nine places that cover the image, each tilted 25 degrees a different way. */
std::vector<sl::AxisObservation> handHeldViews()
{
	const sl::BoardSpec b = board();
	const Eigen::Vector3d centre(
	    0.5 * (b.cols - 1) * b.squareMm, 0.5 * (b.rows - 1) * b.squareMm, 0.0);
	std::vector<sl::AxisObservation> out;
	int k = 0;
	for (int iy = -1; iy <= 1; iy++)
		for (int ix = -1; ix <= 1; ix++, k++) {
			const double a = 2.0 * M_PI * k / 9.0, tilt = 25.0 * M_PI / 180.0;
			const Eigen::Matrix3d R
			    = sl::axisAngle(Eigen::Vector3d(std::cos(a), std::sin(a), 0.0), tilt)
			    * sl::axisAngle(Eigen::Vector3d::UnitZ(), 0.1 * (k - 4));
			const double z = 320.0 + 20.0 * (k % 3);
			sl::AxisObservation o;
			o.cameraFromBoard
			    = {R, Eigen::Vector3d(0.24 * ix * z, 0.15 * iy * z, z) - R * centre};
			out.push_back(o);
		}
	return out;
}

/* The corners the camera sees of each observation, with Gaussian noise of sigmaPx. */
std::vector<std::vector<Eigen::Vector2f>> projectCorners(
    const sl::CameraModel &camera, const std::vector<sl::AxisObservation> &obs, double sigmaPx)
{
	std::mt19937 rng(5);
	std::normal_distribution<double> noise(0.0, sigmaPx);
	std::vector<std::vector<Eigen::Vector2f>> out;
	for (const auto &o : obs) {
		std::vector<Eigen::Vector2f> v;
		for (const Eigen::Vector3d &p : board().corners()) {
			const Eigen::Vector2d px = camera.project(o.cameraFromBoard.apply(p));
			EXPECT_TRUE(camera.contains(px, 5.0)) << px.transpose();
			v.emplace_back(static_cast<float>(px.x() + noise(rng)),
			    static_cast<float>(px.y() + noise(rng)));
		}
		out.push_back(std::move(v));
	}
	return out;
}

} // namespace

/* Exact poses turned about a known axis: the axis within 0.01 degrees, the plate point on the axis
 * at the plate within 1e-6 mm, residual 0. */
TEST(CalibrationDirect, EstimateTurntableAxisGivesTheAxisBack)
{
	const auto obs = observations();
	const sl::Calibration truth = axisTruth();
	const sl::TurntableAxisResult r = sl::estimateTurntableAxis(obs, board());
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	std::printf("axis error %.2e deg, plate point error %.2e mm, rms %.2e mm\n",
	    angleDeg(r.direction, truth.axisDirection), (r.point - truth.axisPoint).norm(),
	    r.rmsMm);
	EXPECT_LT(angleDeg(r.direction, truth.axisDirection), 0.01);
	EXPECT_GT(r.direction.dot(truth.axisDirection), 0.0); // up, not down
	EXPECT_LT((r.point - truth.axisPoint).norm(), 1e-6);
	EXPECT_LT(r.rmsMm, 1e-6);

	/* Poses with errors (0.02 deg, 0.05 mm, as a board's pose from corners has): still within
	 * 0.05 deg, 0.3 mm. */
	auto noisy = obs;
	std::mt19937 rng(9);
	std::normal_distribution<double> n(0.0, 1.0);
	for (auto &o : noisy) {
		const Eigen::Vector3d w(n(rng), n(rng), n(rng));
		o.cameraFromBoard.R = sl::axisAngle(w, 0.02 * M_PI / 180.0) * o.cameraFromBoard.R;
		o.cameraFromBoard.t += 0.05 * Eigen::Vector3d(n(rng), n(rng), n(rng));
	}
	const sl::TurntableAxisResult rn = sl::estimateTurntableAxis(noisy, board());
	ASSERT_TRUE(rn.status.ok());
	EXPECT_LT(angleDeg(rn.direction, truth.axisDirection), 0.05);
	const Eigen::Vector3d d = rn.point - truth.axisPoint;
	EXPECT_LT((d - d.dot(truth.axisDirection) * truth.axisDirection).norm(), 0.3);
	EXPECT_GT(rn.rmsMm, 0.01);

	/* Two poses are too few. */
	const std::vector<sl::AxisObservation> two(obs.begin(), obs.begin() + 2);
	EXPECT_EQ(sl::estimateTurntableAxis(two, board()).status.code(), StatusCode::TooFewPoints);
}

/* Zhang's method on corners projected by a known camera (0.05 px of noise) from views that cover
 * the image: the camera within 0.2 % (focal lengths), 1.5 px (principal point), 0.01 and 0.05 (k1,
 * k2), 2e-4 (p1, p2); the board poses within 0.1 deg and 0.5 mm; the rms about the noise. */
TEST(CalibrationDirect, CalibrateCameraFromCornersGivesTheCameraBack)
{
	const sl::CameraModel truth = trueCamera();
	const auto obs = handHeldViews();
	const auto corners = projectCorners(truth, obs, 0.05);
	const sl::CameraCalibrationResult r
	    = sl::calibrateCameraFromCorners(corners, board(), truth.width, truth.height);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	std::printf("fx %.3f fy %.3f cx %.3f cy %.3f k1 %.5f k2 %.5f rms %.4f px (truth %.3f %.3f "
		    "%.3f %.3f %.5f %.5f)\n",
	    r.camera.fx, r.camera.fy, r.camera.cx, r.camera.cy, r.camera.dist[0], r.camera.dist[1],
	    r.rms, truth.fx, truth.fy, truth.cx, truth.cy, truth.dist[0], truth.dist[1]);
	EXPECT_EQ(r.camera.width, truth.width);
	EXPECT_EQ(r.camera.height, truth.height);
	EXPECT_NEAR(r.camera.fx / truth.fx, 1.0, 0.002);
	EXPECT_NEAR(r.camera.fy / truth.fy, 1.0, 0.002);
	EXPECT_NEAR(r.camera.cx, truth.cx, 1.5);
	EXPECT_NEAR(r.camera.cy, truth.cy, 1.5);
	EXPECT_NEAR(r.camera.dist[0], truth.dist[0], 0.01);
	EXPECT_NEAR(r.camera.dist[1], truth.dist[1], 0.05);
	EXPECT_NEAR(r.camera.dist[2], truth.dist[2], 2e-4);
	EXPECT_NEAR(r.camera.dist[3], truth.dist[3], 2e-4);
	EXPECT_GT(r.rms, 0.03);
	EXPECT_LT(r.rms, 0.08);
	ASSERT_EQ(r.cameraFromBoard.size(), obs.size());
	for (size_t k = 0; k < obs.size(); k++) {
		EXPECT_LT(rotationDeg(r.cameraFromBoard[k].R, obs[k].cameraFromBoard.R), 0.1) << k;
		EXPECT_LT((r.cameraFromBoard[k].t - obs[k].cameraFromBoard.t).norm(), 0.5) << k;
	}
	/* The same corners, pixel for pixel, through the calibrated camera and poses: within 0.2
	 * px. */
	double worst = 0.0;
	for (size_t k = 0; k < obs.size(); k++)
		for (size_t j = 0; j < corners[k].size(); j++) {
			const Eigen::Vector3d X
			    = obs[k].cameraFromBoard.apply(board().corners()[j]);
			worst = std::max(worst,
			    (r.camera.project(r.cameraFromBoard[k].apply(board().corners()[j]))
				- truth.project(X))
				.norm());
		}
	EXPECT_LT(worst, 0.2);

	/* A view with a corner missing, and too few views. */
	auto short1 = corners;
	short1[1].pop_back();
	EXPECT_EQ(sl::calibrateCameraFromCorners(short1, board(), truth.width, truth.height)
		      .status.code(),
	    StatusCode::InvalidArgument);
	const std::vector<std::vector<Eigen::Vector2f>> two(corners.begin(), corners.begin() + 2);
	EXPECT_EQ(
	    sl::calibrateCameraFromCorners(two, board(), truth.width, truth.height).status.code(),
	    StatusCode::TooFewPoints);
}

/* The turntable bundle adjustment from a perturbed start (fx +1 %, cx +4 px, k1 off by 0.02, the
 * axis 0.3 degrees and 2 mm off) on exact corners: the camera within 1e-4 relative and 0.05 px,
 * the axis within 0.01 degrees and 0.05 mm of the line, the rms under 1e-3 px. */
TEST(CalibrationDirect, RefineWithTurntableGivesTheRigBack)
{
	const sl::CameraModel truth = trueCamera();
	const sl::Calibration axis = axisTruth();
	const auto obs = observations();
	const auto corners = projectCorners(truth, obs, 0.0);
	sl::CameraModel start = truth;
	start.fx *= 1.01;
	start.fy *= 0.993;
	start.cx += 4.0;
	start.cy -= 3.0;
	start.dist[0] += 0.02;
	sl::TurntableAxisResult axisStart;
	const Eigen::Vector3d tilt = axis.axisDirection.unitOrthogonal();
	axisStart.direction = sl::axisAngle(tilt, 0.3 * M_PI / 180.0) * axis.axisDirection;
	axisStart.point = axis.axisPoint + 2.0 * axis.axisDirection.cross(tilt);
	/* The poses the refinement starts from: the true ones (it takes one per placement). */
	const sl::TurntableRefinementResult r
	    = sl::refineWithTurntable(start, obs, corners, axisStart, board());
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	std::printf("refined fx %.4f fy %.4f cx %.4f cy %.4f k1 %.6f; axis %.2e deg; rms %.2e px\n",
	    r.camera.fx, r.camera.fy, r.camera.cx, r.camera.cy, r.camera.dist[0],
	    angleDeg(r.axis.direction, axis.axisDirection), r.rmsPx);
	EXPECT_NEAR(r.camera.fx / truth.fx, 1.0, 1e-4);
	EXPECT_NEAR(r.camera.fy / truth.fy, 1.0, 1e-4);
	EXPECT_NEAR(r.camera.cx, truth.cx, 0.05);
	EXPECT_NEAR(r.camera.cy, truth.cy, 0.05);
	EXPECT_NEAR(r.camera.dist[0], truth.dist[0], 1e-3);
	EXPECT_LT(angleDeg(r.axis.direction, axis.axisDirection), 0.01);
	const Eigen::Vector3d d = r.axis.point - axis.axisPoint;
	EXPECT_LT((d - d.dot(axis.axisDirection) * axis.axisDirection).norm(), 0.05);
	EXPECT_LT(r.rmsPx, 1e-3);
	ASSERT_EQ(r.cameraFromBoard.size(), obs.size());
	for (size_t k = 0; k < obs.size(); k++) {
		EXPECT_LT(rotationDeg(r.cameraFromBoard[k].R, obs[k].cameraFromBoard.R), 0.01) << k;
		EXPECT_LT((r.cameraFromBoard[k].t - obs[k].cameraFromBoard.t).norm(), 0.05) << k;
	}
}

/* The plane-based projector calibration on samples of the boards whose projector pixels a known
 * projector gives (exact but for the pixels' float storage): the projector within 1e-4 and 0.1 px,
 * k1 within 1e-3, its pose within 0.005 degrees and 0.05 mm, both rms under 0.01 px. */
TEST(CalibrationDirect, CalibrateProjectorFromPlanesGivesTheProjectorBack)
{
	const sl::CameraModel camera = trueCamera();
	sl::CameraModel projector;
	projector.width = 1280;
	projector.height = 800;
	projector.fx = 1750.0;
	projector.fy = 1748.0;
	projector.cx = 630.0;
	projector.cy = 600.0; // an offset projector throws upwards
	projector.dist = {0.02, -0.01, 0.0, 0.0, 0.0};
	const sl::Pose projectorFromCamera {
	    sl::axisAngle(Eigen::Vector3d(0.1, 1.0, 0.05), -12.0 * M_PI / 180.0),
	    Eigen::Vector3d(110.0, -15.0, 20.0)};
	const auto obs = observations();
	std::vector<sl::BoardObservation> boards(obs.size());
	std::vector<sl::Pose> poses;
	std::vector<const sl::BoardObservation *> pointers;
	const sl::BoardSpec b = board();
	for (size_t k = 0; k < obs.size(); k++) {
		poses.push_back(obs[k].cameraFromBoard);
		for (double y = 0.0; y <= (b.rows - 1) * b.squareMm; y += 2.5)
			for (double x = 0.0; x <= (b.cols - 1) * b.squareMm; x += 2.5) {
				const Eigen::Vector3d Xc
				    = obs[k].cameraFromBoard.apply({x, y, 0.0});
				const Eigen::Vector3d Xp = projectorFromCamera.apply(Xc);
				const Eigen::Vector2d pc = camera.project(Xc),
						      pp = projector.project(Xp);
				if (!camera.contains(pc) || !projector.contains(pp) || Xp.z() <= 0)
					continue;
				boards[k].cameraPixels.push_back(pc.cast<float>());
				boards[k].projectorPixels.push_back(pp.cast<float>());
			}
		pointers.push_back(&boards[k]);
	}
	for (size_t k = 0; k < boards.size(); k++)
		ASSERT_GT(boards[k].cameraPixels.size(), 500u) << k;
	const sl::ProjectorCalibrationResult r = sl::calibrateProjectorFromPlanes(
	    camera, poses, pointers, projector.width, projector.height);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const double rErr = rotationDeg(r.projectorFromCamera.R, projectorFromCamera.R);
	const double tErr = (r.projectorFromCamera.t - projectorFromCamera.t).norm();
	std::printf("projector fx %.3f fy %.3f cx %.3f cy %.3f k1 %.5f; R %.4f deg, T %.4f mm; rms "
		    "%.4f / %.4f px, %zu points\n",
	    r.projector.fx, r.projector.fy, r.projector.cx, r.projector.cy, r.projector.dist[0],
	    rErr, tErr, r.rmsProjector, r.rmsStereo, r.points);
	EXPECT_EQ(r.projector.width, projector.width);
	EXPECT_EQ(r.projector.height, projector.height);
	EXPECT_NEAR(r.projector.fx / projector.fx, 1.0, 1e-4);
	EXPECT_NEAR(r.projector.fy / projector.fy, 1.0, 1e-4);
	EXPECT_NEAR(r.projector.cx, projector.cx, 0.1);
	EXPECT_NEAR(r.projector.cy, projector.cy, 0.1);
	EXPECT_NEAR(r.projector.dist[0], projector.dist[0], 1e-3);
	EXPECT_LT(rErr, 0.005);
	EXPECT_LT(tErr, 0.05);
	EXPECT_LT(r.rmsProjector, 0.01);
	EXPECT_LT(r.rmsStereo, 0.01);
	size_t total = 0;
	for (const auto &o : boards)
		total += o.cameraPixels.size();
	EXPECT_EQ(r.points, total);

	/* Two poses with samples are too few. */
	const std::vector<const sl::BoardObservation *> two(pointers.begin(), pointers.begin() + 2);
	const std::vector<sl::Pose> twoPoses(poses.begin(), poses.begin() + 2);
	EXPECT_EQ(sl::calibrateProjectorFromPlanes(
		      camera, twoPoses, two, projector.width, projector.height)
		      .status.code(),
	    StatusCode::TooFewPoints);
}

namespace
{

/* A grey image of the board seen by a pinhole camera: each pixel is the mean of 4 x 4 rays
 * meeting the board's plane; squares alternate black (first square, above-left of corner 0) and
 * white, with a white margin of one square around them, on a mid-grey background. */
sl::Image renderBoard(const sl::CameraModel &camera, const sl::Pose &cameraFromBoard)
{
	const sl::BoardSpec b = board();
	sl::Image img(camera.width, camera.height, 1, 0);
	const sl::Pose boardFromCamera = cameraFromBoard.inverse();
	const Eigen::Vector3d n = cameraFromBoard.R.col(2);
	const double d = n.dot(cameraFromBoard.t);
	for (int v = 0; v < camera.height; v++)
		for (int u = 0; u < camera.width; u++) {
			double sum = 0.0;
			for (int sy = 0; sy < 4; sy++)
				for (int sx = 0; sx < 4; sx++) {
					const Eigen::Vector3d ray(
					    ((u - 0.375 + 0.25 * sx) - camera.cx) / camera.fx,
					    ((v - 0.375 + 0.25 * sy) - camera.cy) / camera.fy, 1.0);
					const Eigen::Vector3d q
					    = boardFromCamera.apply(ray * (d / n.dot(ray)));
					const double i = std::floor(q.x() / b.squareMm),
						     j = std::floor(q.y() / b.squareMm);
					if (i < -2 || j < -2 || i > b.cols || j > b.rows)
						sum += 128.0;
					else if (i < -1 || j < -1 || i > b.cols - 1
					    || j > b.rows - 1)
						sum += 235.0;
					else
						sum += (static_cast<int>(i + j) % 2 == 0) ? 20.0
											  : 235.0;
				}
			img.row(v)[u] = static_cast<uint8_t>(std::lround(sum / 16.0));
		}
	return img;
}

} // namespace

/* Rendered boards, upright and upside down in the image: every inner corner within 0.1 px of where
 * the camera projects it, row by row, the first the one nearer the image's top-left. */
TEST(CalibrationDirect, FindBoardCornersFindsTheProjectedCorners)
{
	sl::CameraModel camera;
	camera.width = 800;
	camera.height = 600;
	camera.fx = camera.fy = 900.0;
	camera.cx = 401.0;
	camera.cy = 297.5;
	const sl::BoardSpec b = board();
	const Eigen::Vector3d centre(
	    0.5 * (b.cols - 1) * b.squareMm, 0.5 * (b.rows - 1) * b.squareMm, 0.0);
	for (double rollDeg : {8.0, 188.0}) {
		SCOPED_TRACE(rollDeg);
		/* Board facing the camera 300 mm away, turned 20 degrees about its vertical, rolled
		 * in the image. */
		const Eigen::Matrix3d R
		    = sl::axisAngle(Eigen::Vector3d::UnitZ(), rollDeg * M_PI / 180.0)
		    * sl::axisAngle(Eigen::Vector3d::UnitY(), 20.0 * M_PI / 180.0);
		const sl::Pose cameraFromBoard {R, Eigen::Vector3d(0.0, 0.0, 300.0) - R * centre};
		const sl::Image img = renderBoard(camera, cameraFromBoard);
		const std::vector<Eigen::Vector2f> found = sl::findBoardCorners(img, b);
		ASSERT_EQ(found.size(), static_cast<size_t>(b.cols * b.rows));
		/* The truth, in the order findBoardCorners promises: reversed when corner 0 is the
		 * farther from the top-left. */
		std::vector<Eigen::Vector2d> truth;
		for (const Eigen::Vector3d &p : b.corners())
			truth.push_back(camera.project(cameraFromBoard.apply(p)));
		if (truth.front().sum() > truth.back().sum())
			std::reverse(truth.begin(), truth.end());
		double worst = 0.0;
		for (size_t k = 0; k < truth.size(); k++)
			worst = std::max(worst, (found[k].cast<double>() - truth[k]).norm());
		std::printf("roll %.0f deg: worst corner error %.4f px\n", rollDeg, worst);
		EXPECT_LT(worst, 0.1);
		EXPECT_LT(found.front().sum(), found.back().sum());
	}
	/* A blank image, a colour image: no board. */
	EXPECT_TRUE(sl::findBoardCorners(sl::Image(800, 600, 1, 128), b).empty());
	EXPECT_TRUE(sl::findBoardCorners(sl::Image(800, 600, 3, 128), b).empty());
}
