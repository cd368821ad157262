#include "relicscan/sl/camera_model.h"

#include <cmath>

#include <Eigen/Geometry>

namespace relicscan::sl {

Eigen::Vector2d CameraModel::distortNormalized(const Eigen::Vector2d &xn) const
{
	const double x = xn.x(), y = xn.y();
	const double r2 = x * x + y * y;
	const double radial = 1.0 + r2 * (dist[0] + r2 * (dist[1] + r2 * dist[4]));
	const double xd = x * radial + 2.0 * dist[2] * x * y + dist[3] * (r2 + 2.0 * x * x);
	const double yd = y * radial + dist[2] * (r2 + 2.0 * y * y) + 2.0 * dist[3] * x * y;
	return {xd, yd};
}

Eigen::Vector2d CameraModel::undistortNormalized(const Eigen::Vector2d &xd) const
{
	Eigen::Vector2d x = xd;
	for (int it = 0; it < 20; ++it) {
		const Eigen::Vector2d f = distortNormalized(x) - xd;
		if (f.squaredNorm() < 1e-26)
			break;
		/* Numerical Jacobian: cheap and robust for the five-term model. */
		const double h = 1e-7;
		Eigen::Matrix2d J;
		J.col(0) = (distortNormalized(x + Eigen::Vector2d(h, 0)) - xd - f) / h;
		J.col(1) = (distortNormalized(x + Eigen::Vector2d(0, h)) - xd - f) / h;
		x -= J.inverse() * f;
	}
	return x;
}

Eigen::Vector2d CameraModel::project(const Eigen::Vector3d &p) const
{
	const Eigen::Vector2d d = distortNormalized({p.x() / p.z(), p.y() / p.z()});
	return {fx * d.x() + cx, fy * d.y() + cy};
}

Eigen::Vector2d CameraModel::pixelToNormalized(const Eigen::Vector2d &pixel) const
{
	return undistortNormalized({(pixel.x() - cx) / fx, (pixel.y() - cy) / fy});
}

Eigen::Vector3d CameraModel::pixelRay(const Eigen::Vector2d &pixel) const
{
	const Eigen::Vector2d n = pixelToNormalized(pixel);
	return Eigen::Vector3d(n.x(), n.y(), 1.0).normalized();
}

Eigen::Matrix3d axisAngle(const Eigen::Vector3d &axis, double angleRad)
{
	return Eigen::AngleAxisd(angleRad, axis.normalized()).toRotationMatrix();
}

} // namespace relicscan::sl
