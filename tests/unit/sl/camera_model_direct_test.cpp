/* CameraModel against truth: distortNormalized against the five-term formula written out and
 * against OpenCV's projectPoints, undistortNormalized as its inverse over the whole image, and
 * project / pixelRay as inverses of each other on the ray through the point. */
#include <cmath>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>

#include "relicscan/sl/camera_model.h"

using namespace relicscan;

namespace
{

/* A 1280 x 960 camera with strong barrel distortion, both tangential terms and k3. */
sl::CameraModel distortedCamera()
{
	sl::CameraModel c;
	c.width = 1280;
	c.height = 960;
	c.fx = 1100.0;
	c.fy = 1090.0;
	c.cx = 641.3;
	c.cy = 478.6;
	c.dist = {-0.21, 0.09, 8e-4, -6e-4, -0.015};
	return c;
}

} // namespace

/* The formula of OpenCV's model, term by term, at hand-picked points (radial only, tangential
 * only). */
TEST(CameraModelDirect, DistortNormalizedIsTheFiveTermFormula)
{
	sl::CameraModel c;
	c.dist = {0.1, 0.0, 0.0, 0.0, 0.0};
	/* k1 alone: x (1 + k1 r^2); r^2 = 0.09 + 0.16 = 0.25: factor 1.025. */
	const Eigen::Vector2d a = c.distortNormalized({0.3, -0.4});
	EXPECT_NEAR(a.x(), 0.3 * 1.025, 1e-14);
	EXPECT_NEAR(a.y(), -0.4 * 1.025, 1e-14);
	/* k2 and k3: 1 + k2 r^4 + k3 r^6 = 1 + 0.5 * 0.0625 + 2 * 0.015625 = 1.0625. */
	c.dist = {0.0, 0.5, 0.0, 0.0, 2.0};
	const Eigen::Vector2d b = c.distortNormalized({0.3, -0.4});
	EXPECT_NEAR(b.x(), 0.3 * 1.0625, 1e-14);
	EXPECT_NEAR(b.y(), -0.4 * 1.0625, 1e-14);
	/* p1 alone: dx = 2 p1 x y, dy = p1 (r^2 + 2 y^2); p2 alone: dx = p2 (r^2 + 2 x^2), dy = 2
	 * p2 x y. */
	c.dist = {0.0, 0.0, 0.01, 0.0, 0.0};
	const Eigen::Vector2d p1 = c.distortNormalized({0.3, -0.4});
	EXPECT_NEAR(p1.x(), 0.3 + 2 * 0.01 * 0.3 * -0.4, 1e-14);
	EXPECT_NEAR(p1.y(), -0.4 + 0.01 * (0.25 + 2 * 0.16), 1e-14);
	c.dist = {0.0, 0.0, 0.0, 0.01, 0.0};
	const Eigen::Vector2d p2 = c.distortNormalized({0.3, -0.4});
	EXPECT_NEAR(p2.x(), 0.3 + 0.01 * (0.25 + 2 * 0.09), 1e-14);
	EXPECT_NEAR(p2.y(), -0.4 + 2 * 0.01 * 0.3 * -0.4, 1e-14);
	/* No distortion: the identity. */
	c.dist = {};
	EXPECT_EQ(c.distortNormalized({0.3, -0.4}), Eigen::Vector2d(0.3, -0.4));
}

/* project() equals cv::projectPoints (identity pose) within 1e-9 px over points filling the image.
 */
TEST(CameraModelDirect, ProjectEqualsOpenCvsProjectPoints)
{
	const sl::CameraModel c = distortedCamera();
	std::vector<cv::Point3d> pts;
	for (double x = -0.55; x <= 0.55; x += 0.05)
		for (double y = -0.42; y <= 0.42; y += 0.05)
			pts.emplace_back(x * 300.0, y * 300.0, 300.0);
	const cv::Matx33d K(c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1);
	const std::vector<double> D(c.dist.begin(), c.dist.end());
	std::vector<cv::Point2d> cvPx;
	cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, D, cvPx);
	double worst = 0.0;
	for (size_t k = 0; k < pts.size(); k++) {
		const Eigen::Vector2d p = c.project({pts[k].x, pts[k].y, pts[k].z});
		worst = std::max(worst, std::hypot(p.x() - cvPx[k].x, p.y() - cvPx[k].y));
	}
	EXPECT_LT(worst, 1e-9) << "px";
}

/* Every 8th pixel of the image: undistort then distort gives the pixel back within 1e-6 px, and
 * distort of an undistorted point whose pixel is in the image gives the point back. */
TEST(CameraModelDirect, UndistortInvertsDistortOverTheImage)
{
	const sl::CameraModel c = distortedCamera();
	double worstPx = 0.0, worstBack = 0.0;
	for (int v = 0; v < c.height; v += 8)
		for (int u = 0; u < c.width; u += 8) {
			const Eigen::Vector2d px(u, v);
			const Eigen::Vector2d xd((u - c.cx) / c.fx, (v - c.cy) / c.fy);
			const Eigen::Vector2d xn = c.undistortNormalized(xd);
			const Eigen::Vector2d again = c.distortNormalized(xn);
			worstPx = std::max(worstPx,
			    std::hypot((again.x() - xd.x()) * c.fx, (again.y() - xd.y()) * c.fy));
			/* The other way: this undistorted point, distorted and undistorted. */
			const Eigen::Vector2d back = c.undistortNormalized(c.distortNormalized(xn));
			worstBack = std::max(worstBack,
			    std::hypot((back.x() - xn.x()) * c.fx, (back.y() - xn.y()) * c.fy));
			/* pixelToNormalized is the same undistortion of the pixel. */
			const Eigen::Vector2d viaPixel = c.pixelToNormalized(px);
			ASSERT_LT((viaPixel - xn).norm(), 1e-12);
		}
	EXPECT_LT(worstPx, 1e-6);
	EXPECT_LT(worstBack, 1e-6);
}

/* project then pixelRay: the unit ray through the 3D point within 1e-9 (camera frame), at
 * distances 100 mm to 2 m, over the image; without distortion, pixelRay is the pinhole ray. */
TEST(CameraModelDirect, PixelRayOfAProjectionIsTheRayThroughThePoint)
{
	const sl::CameraModel c = distortedCamera();
	double worst = 0.0;
	int n = 0;
	for (double z : {100.0, 450.0, 2000.0})
		for (double x = -0.5; x <= 0.5; x += 0.0625)
			for (double y = -0.38; y <= 0.38; y += 0.0625) {
				const Eigen::Vector3d p(x * z, y * z, z);
				const Eigen::Vector2d px = c.project(p);
				ASSERT_TRUE(c.contains(px)) << px.transpose();
				const Eigen::Vector3d ray = c.pixelRay(px);
				EXPECT_NEAR(ray.norm(), 1.0, 1e-12);
				worst = std::max(worst, (ray - p.normalized()).norm());
				n++;
			}
	EXPECT_GT(n, 600);
	EXPECT_LT(worst, 1e-9);

	sl::CameraModel pinhole = c;
	pinhole.dist = {};
	const Eigen::Vector3d ray = pinhole.pixelRay({c.cx + 220.0, c.cy - 109.0});
	const Eigen::Vector3d truth
	    = Eigen::Vector3d(220.0 / c.fx, -109.0 / c.fy, 1.0).normalized();
	EXPECT_LT((ray - truth).norm(), 1e-14);
	/* The principal point looks straight down the optical axis. */
	EXPECT_LT((c.pixelRay({c.cx, c.cy}) - Eigen::Vector3d::UnitZ()).norm(), 1e-14);
}
