/* Calibration through rendered boards on the virtual rig recovers the rig's truth. */
#include <chrono>
#include <cmath>
#include <cstdio>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "relicscan/sim/sim_calibration.h"

using namespace relicscan;

TEST(SimCalibration, RecoversIntrinsicsAndTurntableAxis)
{
	sim::SceneConfig scene = sim::defaultScene();
	scene.rig = sim::smallRig();
	const sim::VirtualRig rig(scene);
	const auto t0 = std::chrono::steady_clock::now();
	const auto r = sim::calibrateSim(rig);
	const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const sl::Calibration &c = r.calibration;
	const sl::CameraModel &tc = scene.rig.camera, &tp = scene.rig.projector;
	std::printf("%zu poses in %.1f s; camera fx %.2f fy %.2f cx %.2f cy %.2f (truth %.2f %.2f %.2f %.2f) rms %.3f\n", r.posesUsed,
		    seconds, c.camera.fx, c.camera.fy, c.camera.cx, c.camera.cy, tc.fx, tc.fy, tc.cx, tc.cy, c.rmsCamera);
	std::printf("projector fx %.2f fy %.2f cx %.2f cy %.2f (truth %.2f %.2f %.2f %.2f) rms %.3f, stereo %.3f\n",
		    c.projector.fx, c.projector.fy, c.projector.cx, c.projector.cy, tp.fx, tp.fy, tp.cx, tp.cy,
		    c.rmsProjector, c.rmsStereo);
	/* 7 placements x 6 angles; at the extreme angles a board 55 mm off the axis may leave the
	 * image and is not found. */
	EXPECT_GE(r.posesUsed, 38u);
	EXPECT_NEAR(c.camera.fx / tc.fx, 1.0, 0.005);
	EXPECT_NEAR(c.camera.fy / tc.fy, 1.0, 0.005);
	EXPECT_NEAR(c.projector.fx / tp.fx, 1.0, 0.005);
	EXPECT_NEAR(c.projector.fy / tp.fy, 1.0, 0.005);

	const sl::Pose truePC = rig.projectorFromCamera();
	const double tErr = (c.projectorFromCamera.t - truePC.t).norm();
	const double rErrDeg =
		Eigen::AngleAxisd(c.projectorFromCamera.R * truePC.R.transpose()).angle() * 180.0 / M_PI;
	std::printf("extrinsics: T error %.3f mm, R error %.4f deg\n", tErr, rErrDeg);
	EXPECT_LT(tErr, 0.5);
	EXPECT_LT(rErrDeg, 0.1);

	ASSERT_TRUE(c.hasAxis);
	const Eigen::Vector3d ta = rig.axisDirectionCamera(), tpnt = rig.axisPointCamera();
	const double angDeg = std::acos(std::clamp(c.axisDirection.dot(ta), -1.0, 1.0)) * 180.0 / M_PI;
	/* Distance of the axis lines (at the plate) and of the plate point. */
	const Eigen::Vector3d d = c.axisPoint - tpnt;
	const double lineDist = (d - d.dot(ta) * ta).norm();
	std::printf("axis: direction error %.4f deg, line offset %.4f mm, plate point error %.4f mm, fit rms %.4f mm\n",
		    angDeg, lineDist, d.norm(), r.axisRmsMm);
	/* The figures. Reached: 0.0023 deg, 0.018 mm (plate point 0.020 mm); with the noise
	 * seeds 11-13 instead of 7: up to 0.0063 deg, 0.047 mm. */
	EXPECT_LE(angDeg, 0.05);
	EXPECT_LE(lineDist, 0.1);
	EXPECT_LE(d.norm(), 0.1);

	/* The white balance from the board's white squares in colour: the rig's camera has no cast
	 * and the board's white is grey, so every gain is 1. */
	std::printf("white balance %.4f %.4f %.4f\n", c.whiteBalance.x(), c.whiteBalance.y(), c.whiteBalance.z());
	for (int k = 0; k < 3; ++k)
		EXPECT_NEAR(c.whiteBalance[k], 1.0, 0.01) << k;
}
