/* The real capture of procam-kamino410 (a 1280 x 1024 camera and a 1024 x 768 projector, a 9 x 7
 * corner board in 5 poses under OpenCV's GrayCodePattern): decoding, plane-based calibration, and a
 * comparison with that project's own calibration_result.xml. */
#include <cmath>
#include <cstdio>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgcodecs.hpp>

#include "relicscan/sl/decode.h"
#include "relicscan/sl/procam_calibration.h"
#include "relicscan/sl/triangulate.h"
#include "test_data.h"

using namespace relicscan;

namespace {

sl::Image readGrey(const std::filesystem::path &p)
{
	cv::Mat m = cv::imread(p.string(), cv::IMREAD_GRAYSCALE);
	sl::Image img;
	if (m.empty())
		return img;
	img = sl::Image(m.cols, m.rows, 1);
	for (int y = 0; y < m.rows; ++y)
		std::copy(m.ptr<uint8_t>(y), m.ptr<uint8_t>(y) + m.cols, img.row(y));
	return img;
}

char name[64];

const char *frameName(int i)
{
	std::snprintf(name, sizeof name, "graycode_%02d.png", i);
	return name;
}

sl::PatternSet kaminoSet()
{
	return sl::makePatternSet({.projectorWidth = 1024, .projectorHeight = 768, .layout = sl::PatternLayout::OpenCvGrayCode})
		.set;
}

sl::BoardSpec kaminoBoard()
{
	return {.cols = 9, .rows = 7, .squareMm = 75.0, .liftMm = 0.0};
}

struct Pose {
	sl::DecodeResult decoded;
	sl::BoardObservation observation;
};

const std::vector<Pose> &kaminoPoses(const std::filesystem::path &dir)
{
	static std::vector<Pose> poses = [&] {
		std::vector<Pose> out;
		const sl::PatternSet set = kaminoSet();
		for (int c = 0; c < 5; ++c) {
			std::vector<sl::Image> frames;
			for (int i = 0; i < set.frameCount(); ++i)
				frames.push_back(readGrey(dir / ("capture_" + std::to_string(c)) / frameName(i)));
			Pose p;
			sl::DecodeOptions o;
			o.minContrast = 20;
			p.decoded = sl::decode(set, frames, o);
			p.observation = sl::observeBoard(frames[set.indexOf(sl::FrameKind::White)], p.decoded, kaminoBoard());
			out.push_back(std::move(p));
		}
		return out;
	}();
	return poses;
}

double readScalar(const cv::FileStorage &fs, const char *key)
{
	return static_cast<double>(fs[key]);
}

sl::CameraModel modelFrom(const cv::Mat &K, const cv::Mat &D, int w, int h)
{
	sl::CameraModel m{w, h, K.at<double>(0, 0), K.at<double>(1, 1), K.at<double>(0, 2), K.at<double>(1, 2), {}};
	for (int i = 0; i < 5; ++i)
		m.dist[i] = D.at<double>(i);
	return m;
}

/* Consistency of a calibration with the capture: every board sample triangulated ray-ray from
 * its pixel and decoded (column, row), reprojected into the projector (RMS, projector pixels). */
double denseReprojectionRms(const sl::Calibration &c, const std::vector<Pose> &poses)
{
	const sl::Pose cp = c.projectorFromCamera.inverse();
	double ss = 0.0;
	size_t n = 0;
	for (const auto &p : poses) {
		const auto &o = p.observation;
		for (size_t k = 0; k < o.cameraPixels.size(); ++k) {
			const Eigen::Vector2d xn = c.camera.pixelToNormalized(o.cameraPixels[k].cast<double>());
			const Eigen::Vector2d pn = c.projector.pixelToNormalized(o.projectorPixels[k].cast<double>());
			const Eigen::Vector3d a(xn.x(), xn.y(), 1.0), b = cp.R * Eigen::Vector3d(pn.x(), pn.y(), 1.0);
			const Eigen::Vector3d o2 = cp.t;
			const double aa = a.dot(a), bb = b.dot(b), ab = a.dot(b), ad = a.dot(o2), bd = b.dot(o2);
			const double den = aa * bb - ab * ab;
			if (den < 1e-12)
				continue;
			const Eigen::Vector3d X = 0.5 * ((ad * bb - ab * bd) / den * a + o2 + (ab * ad - aa * bd) / den * b);
			const Eigen::Vector3d Xp = c.projectorFromCamera.apply(X);
			if (X.z() <= 0 || Xp.z() <= 0)
				continue;
			ss += (c.projector.project(Xp) - o.projectorPixels[k].cast<double>()).squaredNorm();
			++n;
		}
	}
	return n ? std::sqrt(ss / n) : 1e9;
}

/* The projector's intrinsics alone, without any R, T: each pose's board samples (camera pixel ->
 * ray -> the board plane from the camera's pose of the corners) against their decoded projector
 * pixels, the projector's pose of that board solved freely (solvePnP) with the intrinsics given.
 * RMS over all poses, projector pixels. */
double projectorIntrinsicsRms(const sl::CameraModel &camera, const sl::CameraModel &projector, const std::vector<Pose> &poses,
			      const sl::BoardSpec &board)
{
	cv::Mat K = (cv::Mat_<double>(3, 3) << camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1);
	cv::Mat D(1, 5, CV_64F), P = (cv::Mat_<double>(3, 3) << projector.fx, 0, projector.cx, 0, projector.fy, projector.cy, 0, 0, 1);
	cv::Mat PD(1, 5, CV_64F);
	for (int i = 0; i < 5; ++i) {
		D.at<double>(i) = camera.dist[i];
		PD.at<double>(i) = projector.dist[i];
	}
	std::vector<cv::Point3f> objCorners;
	for (const auto &c : board.corners())
		objCorners.emplace_back(static_cast<float>(c.x()), static_cast<float>(c.y()), 0.0f);
	double ss = 0.0;
	size_t n = 0;
	for (const auto &p : poses) {
		const auto &o = p.observation;
		std::vector<cv::Point2f> img;
		for (const auto &c : o.corners)
			img.emplace_back(c.x(), c.y());
		cv::Mat rv, tv, R;
		cv::solvePnP(objCorners, img, K, D, rv, tv);
		cv::Rodrigues(rv, R);
		Eigen::Matrix3d Re;
		cv::cv2eigen(R, Re);
		const Eigen::Vector3d t(tv.at<double>(0), tv.at<double>(1), tv.at<double>(2));
		const Eigen::Vector3d nrm = Re.col(2);
		std::vector<cv::Point3f> obj;
		std::vector<cv::Point2f> proj;
		for (size_t k = 0; k < o.cameraPixels.size(); ++k) {
			const Eigen::Vector2d xn = camera.pixelToNormalized(o.cameraPixels[k].cast<double>());
			const Eigen::Vector3d ray(xn.x(), xn.y(), 1.0);
			const Eigen::Vector3d X = ray * (nrm.dot(t) / nrm.dot(ray));
			const Eigen::Vector3d B = Re.transpose() * (X - t);
			obj.emplace_back(static_cast<float>(B.x()), static_cast<float>(B.y()), 0.0f);
			proj.emplace_back(o.projectorPixels[k].x(), o.projectorPixels[k].y());
		}
		cv::Mat prv, ptv;
		cv::solvePnP(obj, proj, P, PD, prv, ptv, false, cv::SOLVEPNP_ITERATIVE);
		std::vector<cv::Point2f> back;
		cv::projectPoints(obj, prv, ptv, P, PD, back);
		for (size_t k = 0; k < back.size(); ++k) {
			const cv::Point2f d = back[k] - proj[k];
			ss += d.dot(d);
			++n;
		}
	}
	return n ? std::sqrt(ss / n) : 1e9;
}

} // namespace

TEST(RealCapture, OpenCvPatternLayoutMatchesTheProjectedImages)
{
	RELICSCAN_REQUIRE_DATA(dir, "procam-kamino410/graycode_pattern");
	const sl::PatternSet set = kaminoSet();
	for (int i = 0; i < set.frameCount(); ++i) {
		char n[64];
		std::snprintf(n, sizeof n, "pattern_%02d.png", i);
		const sl::Image projected = readGrey(dir / n);
		ASSERT_FALSE(projected.empty()) << n;
		const sl::Image ours = set.render(i);
		ASSERT_EQ(projected.width, ours.width);
		size_t differ = 0;
		for (size_t k = 0; k < ours.data.size(); ++k)
			differ += (projected.data[k] > 127) != (ours.data[k] > 127);
		EXPECT_EQ(differ, 0u) << "pattern " << i;
	}
}

TEST(RealCapture, CalibratesCameraWithin2PercentOfTheReference)
{
	RELICSCAN_REQUIRE_DATA(dir, "procam-kamino410/capture_4/graycode_41.png");
	const std::filesystem::path root = dir.parent_path().parent_path();
	const auto &poses = kaminoPoses(root);
	std::vector<sl::BoardObservation> obs;
	for (const auto &p : poses) {
		EXPECT_EQ(p.observation.corners.size(), 63u) << "corners found";
		EXPECT_GT(p.decoded.validCount, 100000u);
		obs.push_back(p.observation);
	}
	const auto r = sl::calibrateProcam(obs, kaminoBoard(), 1280, 1024, 1024, 768);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const sl::Calibration &c = r.calibration;

	cv::FileStorage ref((root / "calibration_result.xml").string(), cv::FileStorage::READ);
	ASSERT_TRUE(ref.isOpened());
	cv::Mat camK, projK, T;
	ref["cam_int"] >> camK;
	ref["proj_int"] >> projK;
	ref["translation"] >> T;
	const double refRms = readScalar(ref, "rms");
	std::printf("camera    fx %.1f fy %.1f cx %.1f cy %.1f (reference %.1f %.1f %.1f %.1f), rms %.3f px\n", c.camera.fx,
		    c.camera.fy, c.camera.cx, c.camera.cy, camK.at<double>(0, 0), camK.at<double>(1, 1),
		    camK.at<double>(0, 2), camK.at<double>(1, 2), c.rmsCamera);
	std::printf("projector fx %.1f fy %.1f cx %.1f cy %.1f (reference %.1f %.1f %.1f %.1f), rms %.3f px\n",
		    c.projector.fx, c.projector.fy, c.projector.cx, c.projector.cy, projK.at<double>(0, 0),
		    projK.at<double>(1, 1), projK.at<double>(0, 2), projK.at<double>(1, 2), c.rmsProjector);
	std::printf("stereo rms %.3f px (reference rms %.3f); |T| %.1f (reference %.1f), %zu projector points\n",
		    c.rmsStereo, refRms, c.projectorFromCamera.t.norm(), cv::norm(T), r.projectorPoints);
	auto within = [](double a, double b, double tol) { return std::fabs(a - b) <= tol * std::fabs(b); };
	EXPECT_TRUE(within(c.camera.fx, camK.at<double>(0, 0), 0.02));
	EXPECT_TRUE(within(c.camera.fy, camK.at<double>(1, 1), 0.02));
	EXPECT_TRUE(within(c.camera.cx, camK.at<double>(0, 2), 0.02));
	EXPECT_TRUE(within(c.camera.cy, camK.at<double>(1, 2), 0.02));
	/* The projector: the reference's focal lengths (about 3950 px) are twice ours and do not
	 * describe its own captures in 1024 x 768 projector pixels: the camera's 1280 pixels see about
	 * 705 projector columns at similar distances, which needs a projector focal length near 0.55 x
	 * the camera's. Halved, they fit nearly as well as ours (its calibrate.py multiplies projector
	 * coordinates by graycode_step; see docs/structured_light.md). The tests that decide: the dense
	 * samples reprojected with the extrinsics, and with the intrinsics alone. */
	cv::Mat camD, projD, refR;
	ref["cam_dist"] >> camD;
	ref["proj_dist"] >> projD;
	ref["roration"] >> refR;
	sl::Calibration reference;
	reference.camera = modelFrom(camK, camD, 1280, 1024);
	reference.projector = modelFrom(projK, projD, 1024, 768);
	cv::cv2eigen(refR, reference.projectorFromCamera.R);
	reference.projectorFromCamera.t = Eigen::Vector3d(T.at<double>(0), T.at<double>(1), T.at<double>(2));
	const double ours = denseReprojectionRms(c, poses);
	double refRms1 = denseReprojectionRms(reference, poses);
	/* Also the reference's R, T read the other way round (camera from projector). */
	reference.projectorFromCamera = reference.projectorFromCamera.inverse();
	const double refRms2 = denseReprojectionRms(reference, poses);
	std::printf("dense reprojection rms in the projector: %.3f px with our calibration, %.3f px with the "
		    "reference (%.3f px with its R, T inverted)\n",
		    ours, refRms1, refRms2);
	EXPECT_LT(ours, 1.0);
	EXPECT_LT(ours, std::min(refRms1, refRms2));
	/* The projector's intrinsics alone (no R, T: each board pose solved freely in the projector):
	 * ours, the reference's, and the reference's halved (as if its projector pixels were twice
	 * ours: a graycode_step of 2 or a 2048 x 1536 size given to its calibrate.py). */
	sl::CameraModel refHalf = reference.projector;
	refHalf.fx /= 2;
	refHalf.fy /= 2;
	refHalf.cx /= 2;
	refHalf.cy /= 2;
	const double intrOurs = projectorIntrinsicsRms(c.camera, c.projector, poses, kaminoBoard());
	const double intrRef = projectorIntrinsicsRms(c.camera, reference.projector, poses, kaminoBoard());
	const double intrHalf = projectorIntrinsicsRms(c.camera, refHalf, poses, kaminoBoard());
	std::printf("projector intrinsics alone (free board poses): %.3f px ours, %.3f px the reference's, %.3f px the "
		    "reference's halved\n",
		    intrOurs, intrRef, intrHalf);
	EXPECT_LT(intrOurs, 1.0);
	EXPECT_LT(intrOurs, intrRef);
	/* The reprojection errors are of a kind with the reference's 0.857 px: sub-pixel. Ours come
	 * from other points (dense plane samples with integer Gray codes, not corners). */
	EXPECT_LT(c.rmsCamera, refRms);
	EXPECT_LT(c.rmsProjector, 1.0);
	EXPECT_LT(c.rmsStereo, 1.0);
	EXPECT_TRUE(within(c.projectorFromCamera.t.norm(), cv::norm(T), 0.10));

	/* Each pose triangulated (ray-ray with the decoded rows) is a plane. */
	const sl::Triangulator tri(c);
	for (size_t k = 0; k < poses.size(); ++k) {
		const auto t = tri.triangulate(poses[k].decoded, nullptr, {.useRows = true, .maxRayGapMm = 20.0,
									      .minDepthMm = 10, .maxDepthMm = 1e6});
		ASSERT_TRUE(t.status.ok());
		/* Points on the board: the pixels the observation sampled. */
		std::vector<Eigen::Vector3d> pts;
		std::vector<char> onBoard(poses[k].decoded.state.size(), 0);
		for (const auto &px : poses[k].observation.cameraPixels)
			onBoard[static_cast<size_t>(px.y()) * 1280 + static_cast<size_t>(px.x())] = 1;
		for (size_t i = 0; i < t.pixel.size(); ++i)
			if (onBoard[t.pixel[i]])
				pts.push_back(t.cloud.points[i].cast<double>());
		ASSERT_GT(pts.size(), 500u);
		Eigen::Vector3d mean = Eigen::Vector3d::Zero();
		for (const auto &p : pts)
			mean += p;
		mean /= double(pts.size());
		Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
		for (const auto &p : pts)
			cov += (p - mean) * (p - mean).transpose();
		Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
		const double rms = std::sqrt(es.eigenvalues()(0) / double(pts.size()));
		std::printf("pose %zu: %zu board points, plane residual rms %.3f (board units; squares are 75)\n", k,
			    pts.size(), rms);
		EXPECT_LT(rms, 0.01 * 75.0 * 9); /* well under a percent of the board's size */
	}
}
