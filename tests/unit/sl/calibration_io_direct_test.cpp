/* writeCalibration / readCalibration: every field comes back (the YAML holds doubles to 17
 * digits, so exactly), an absent axis stays absent, and missing or broken files are refused. */
#include <cmath>
#include <fstream>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "relicscan/sl/calibration.h"
#include "test_data.h"

using namespace relicscan;

namespace
{

/* Values with full mantissas (no short decimal form), so that a lossy write shows. */
sl::Calibration fullCalibration()
{
	sl::Calibration c;
	c.camera.width = 1456;
	c.camera.height = 1088;
	c.camera.fx = 1834.123456789012345;
	c.camera.fy = 1836.987654321098765;
	c.camera.cx = 727.3141592653589793;
	c.camera.cy = 541.2718281828459045;
	c.camera.dist = {-0.1234567890123457, 0.0987654321098765, 1.2345678901234567e-4,
	    -9.876543210987654e-5, -0.0111111111111111};
	c.projector.width = 1920;
	c.projector.height = 1080;
	c.projector.fx = 2401.7320508075688772;
	c.projector.fy = 2402.2360679774997897;
	c.projector.cx = 961.4142135623730950;
	c.projector.cy = 1079.6180339887498949;
	c.projector.dist
	    = {0.0314159265358979, -0.0271828182845905, 3.3e-5 / 7.0, -1e-4 / 3.0, 0.001 / 9.0};
	c.projectorFromCamera.R = sl::axisAngle(Eigen::Vector3d(0.3, -1.0, 0.2), 0.41234567890123);
	c.projectorFromCamera.t
	    = Eigen::Vector3d(-151.23456789012345, 3.14159265358979, 12.718281828459045);
	c.hasAxis = true;
	c.axisPoint = Eigen::Vector3d(10.123456789012345, 61.98765432109876, 402.71828182845904);
	c.axisDirection = Eigen::Vector3d(0.01, -0.92, -0.39).normalized();
	c.rmsCamera = 0.12345678901234567;
	c.rmsProjector = 0.23456789012345678;
	c.rmsStereo = 0.34567890123456789;
	c.whiteBalance = Eigen::Vector3d(1.0987654321098765, 0.9123456789012345, 1.3141592653589793);
	return c;
}

void expectModelsEqual(const sl::CameraModel &a, const sl::CameraModel &b, const char *which)
{
	SCOPED_TRACE(which);
	EXPECT_EQ(a.width, b.width);
	EXPECT_EQ(a.height, b.height);
	EXPECT_EQ(a.fx, b.fx);
	EXPECT_EQ(a.fy, b.fy);
	EXPECT_EQ(a.cx, b.cx);
	EXPECT_EQ(a.cy, b.cy);
	for (int i = 0; i < 5; i++)
		EXPECT_EQ(a.dist[i], b.dist[i]) << "dist[" << i << "]";
}

} // namespace

TEST(CalibrationIoDirect, EveryFieldRoundTrips)
{
	test::TempDir dir;
	const sl::Calibration c = fullCalibration();
	const auto path = dir.path() / "calibration.yml";
	ASSERT_TRUE(sl::writeCalibration(path, c).ok());
	const sl::CalibrationReadResult r = sl::readCalibration(path);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const sl::Calibration &b = r.calibration;
	expectModelsEqual(c.camera, b.camera, "camera");
	expectModelsEqual(c.projector, b.projector, "projector");
	for (int i = 0; i < 3; i++) {
		for (int j = 0; j < 3; j++)
			EXPECT_EQ(c.projectorFromCamera.R(i, j), b.projectorFromCamera.R(i, j))
			    << "R(" << i << "," << j << ")";
		EXPECT_EQ(c.projectorFromCamera.t[i], b.projectorFromCamera.t[i])
		    << "T[" << i << "]";
		EXPECT_EQ(c.axisPoint[i], b.axisPoint[i]) << "axis point[" << i << "]";
		/* The reader normalises the direction: a unit vector may move by an ulp. */
		EXPECT_NEAR(c.axisDirection[i], b.axisDirection[i], 1e-15)
		    << "axis direction[" << i << "]";
	}
	EXPECT_TRUE(b.hasAxis);
	EXPECT_EQ(c.rmsCamera, b.rmsCamera);
	EXPECT_EQ(c.rmsProjector, b.rmsProjector);
	EXPECT_EQ(c.rmsStereo, b.rmsStereo);
	for (int i = 0; i < 3; i++)
		EXPECT_EQ(c.whiteBalance[i], b.whiteBalance[i]) << "white balance[" << i << "]";
	/* The same file twice: written by a second write, the same bytes. */
	const auto again = dir.path() / "again.yml";
	ASSERT_TRUE(sl::writeCalibration(again, b).ok());
	std::ifstream fa(path), fb(again);
	const std::string ta((std::istreambuf_iterator<char>(fa)), {}),
	    tb((std::istreambuf_iterator<char>(fb)), {});
	EXPECT_FALSE(ta.empty());
	EXPECT_EQ(ta, tb);
}

TEST(CalibrationIoDirect, WithoutAnAxisTheAxisStaysAbsent)
{
	test::TempDir dir;
	sl::Calibration c = fullCalibration();
	c.hasAxis = false;
	const auto path = dir.path() / "calibration.yml";
	ASSERT_TRUE(sl::writeCalibration(path, c).ok());
	const sl::CalibrationReadResult r = sl::readCalibration(path);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_FALSE(r.calibration.hasAxis);
	EXPECT_EQ(r.calibration.axisDirection, Eigen::Vector3d::UnitZ());
	EXPECT_EQ(r.calibration.axisPoint, Eigen::Vector3d::Zero());
	expectModelsEqual(c.camera, r.calibration.camera, "camera");
}

TEST(CalibrationIoDirect, MissingAndBrokenFilesAreRefused)
{
	test::TempDir dir;
	const sl::CalibrationReadResult missing = sl::readCalibration(dir.path() / "absent.yml");
	EXPECT_EQ(missing.status.code(), StatusCode::NotFound);

	/* A calibration without its projector: the projector's keys cut out of a written one. */
	const auto full = dir.path() / "full.yml";
	ASSERT_TRUE(sl::writeCalibration(full, fullCalibration()).ok());
	std::ifstream in(full);
	const std::string text((std::istreambuf_iterator<char>(in)), {});
	const size_t from = text.find("projector_matrix"), to = text.find("\nR:");
	ASSERT_NE(from, std::string::npos);
	ASSERT_NE(to, std::string::npos);
	const auto partial = dir.path() / "partial.yml";
	std::ofstream(partial) << text.substr(0, from) << text.substr(to + 1);
	const sl::CalibrationReadResult p = sl::readCalibration(partial);
	EXPECT_EQ(p.status.code(), StatusCode::BadInput);
	EXPECT_NE(p.status.message().find("projector"), std::string::npos) << p.status.message();

	const auto garbage = dir.path() / "garbage.yml";
	{
		std::ofstream f(garbage);
		f << "\x01\x02 not yaml {{{ [[[\n";
	}
	EXPECT_FALSE(sl::readCalibration(garbage).status.ok());
}

/* The turntable frame from the calibration: the axis point goes to the origin, the axis to +Z,
 * the camera centre onto the +X half-plane. */
TEST(CalibrationIoDirect, TurntableFromCameraPutsTheAxisOnZAndTheCameraOnX)
{
	const sl::Calibration c = fullCalibration();
	const sl::Pose t = c.turntableFromCamera();
	EXPECT_LT((t.R * t.R.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
	EXPECT_NEAR(t.R.determinant(), 1.0, 1e-12);
	EXPECT_LT(t.apply(c.axisPoint).norm(), 1e-9);
	EXPECT_LT((t.R * c.axisDirection - Eigen::Vector3d::UnitZ()).norm(), 1e-12);
	const Eigen::Vector3d camera = t.apply(Eigen::Vector3d::Zero());
	EXPECT_GT(camera.x(), 100.0);
	EXPECT_NEAR(camera.y(), 0.0, 1e-9);
	/* Its distance from the axis is the camera centre's. */
	const Eigen::Vector3d d = -c.axisPoint;
	EXPECT_NEAR(camera.x(), (d - d.dot(c.axisDirection) * c.axisDirection).norm(), 1e-9);
}

/* A file written before the white balance (no white_balance key) reads with gains 1 1 1; a
 * white_balance of the wrong size or with a gain not above 0 is refused. */
TEST(CalibrationIoDirect, TheWhiteBalanceDefaultsToOneAndIsChecked)
{
	test::TempDir dir;
	const auto path = dir.path() / "calibration.yml";
	ASSERT_TRUE(sl::writeCalibration(path, fullCalibration()).ok());
	std::ifstream f(path);
	std::string text((std::istreambuf_iterator<char>(f)), {});
	const size_t at = text.find("white_balance");
	ASSERT_NE(at, std::string::npos);
	const std::string before = text.substr(0, at);
	auto write = [&](const std::string &name, const std::string &tail) {
		const auto p = dir.path() / name;
		std::ofstream(p) << before << tail;
		return p;
	};
	const sl::CalibrationReadResult old = sl::readCalibration(write("old.yml", ""));
	ASSERT_TRUE(old.status.ok()) << old.status.message();
	EXPECT_EQ(old.calibration.whiteBalance, Eigen::Vector3d::Ones());
	EXPECT_EQ(old.calibration.rmsStereo, fullCalibration().rmsStereo);
	const char *matrix = "white_balance: !!opencv-matrix\n   rows: %d\n   cols: 1\n   dt: d\n   data: [ %s ]\n";
	char two[200], negative[200];
	std::snprintf(two, sizeof two, matrix, 2, "1., 1.");
	std::snprintf(negative, sizeof negative, matrix, 3, "1., -0.5, 1.");
	EXPECT_FALSE(sl::readCalibration(write("two.yml", two)).status.ok());
	EXPECT_FALSE(sl::readCalibration(write("negative.yml", negative)).status.ok());
	char good[200];
	std::snprintf(good, sizeof good, matrix, 3, "1.25, 1., 0.75");
	const sl::CalibrationReadResult r = sl::readCalibration(write("good.yml", good));
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.calibration.whiteBalance, Eigen::Vector3d(1.25, 1.0, 0.75));
}
