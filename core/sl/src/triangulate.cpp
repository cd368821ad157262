#include "relicscan/sl/triangulate.h"

#include <algorithm>
#include <cmath>

#include <opencv2/core.hpp>

namespace relicscan::sl {

Triangulator::Triangulator(const Calibration &calibration) : calib_(calibration)
{
	const CameraModel &cam = calib_.camera;
	rays_.resize(static_cast<size_t>(cam.width) * cam.height);
	cv::parallel_for_(cv::Range(0, cam.height), [&](const cv::Range &r) {
		for (int y = r.start; y < r.end; ++y)
			for (int x = 0; x < cam.width; ++x)
				rays_[static_cast<size_t>(y) * cam.width + x] =
					cam.pixelToNormalized({double(x), double(y)}).cast<float>();
	});
}

bool Triangulator::columnPoint(const Eigen::Vector2d &xn, double column, Eigen::Vector3d &point) const
{
	const Eigen::Matrix3d &R = calib_.projectorFromCamera.R;
	const Eigen::Vector3d &T = calib_.projectorFromCamera.t;
	const Eigen::Vector3d d(xn.x(), xn.y(), 1.0);
	const Eigen::Vector3d Rd = R * d;
	double row = calib_.projector.cy;
	for (int it = 0; it < 5; ++it) {
		/* The column's plane at this row: projector points with x / z = xpn. */
		const double xpn = calib_.projector.pixelToNormalized({column, row}).x();
		const Eigen::Vector3d n(1.0, 0.0, -xpn);
		const double den = n.dot(Rd);
		if (std::fabs(den) < 1e-12)
			return false;
		const double s = -n.dot(T) / den;
		point = s * d;
		const Eigen::Vector3d pp = Rd * s + T;
		if (pp.z() <= 0)
			return false;
		const double newRow = calib_.projector.project(pp).y();
		if (std::fabs(newRow - row) < 1e-4)
			break;
		row = newRow;
	}
	return true;
}

TriangulateResult Triangulator::triangulate(const DecodeResult &d, const Image *colour,
					    const TriangulateOptions &options) const
{
	TriangulateResult r;
	const CameraModel &cam = calib_.camera;
	if (d.width != cam.width || d.height != cam.height) {
		r.status = {StatusCode::InvalidArgument, "triangulate: decoded view is " + std::to_string(d.width) + "x" +
								 std::to_string(d.height) + ", the calibration's camera " +
								 std::to_string(cam.width) + "x" + std::to_string(cam.height)};
		return r;
	}
	if (colour && (colour->width != cam.width || colour->height != cam.height)) {
		r.status = {StatusCode::InvalidArgument, "triangulate: colour image size differs from the camera's"};
		return r;
	}
	if (options.useRows && d.row.empty()) {
		r.status = {StatusCode::InvalidArgument, "triangulate: rows requested but not decoded"};
		return r;
	}
	const int step = std::max(1, options.step);
	const int rowsOut = (cam.height + step - 1) / step;
	/* Per output row, then concatenated: rows in parallel without locks. */
	std::vector<TriangulateResult> parts(rowsOut);
	const Pose cameraFromProjector = calib_.projectorFromCamera.inverse();
	cv::parallel_for_(cv::Range(0, rowsOut), [&](const cv::Range &range) {
		for (int ry = range.start; ry < range.end; ++ry) {
			const int y = ry * step;
			TriangulateResult &part = parts[ry];
			for (int x = 0; x < cam.width; x += step) {
				const size_t i = static_cast<size_t>(y) * cam.width + x;
				if (!d.valid(i) || d.confidence[i] < options.minConfidence)
					continue;
				const Eigen::Vector2d xn = rays_[i].cast<double>();
				Eigen::Vector3d p;
				if (options.useRows) {
					const Eigen::Vector2d pn = calib_.projector.pixelToNormalized({d.column[i], d.row[i]});
					const Eigen::Vector3d a(xn.x(), xn.y(), 1.0);
					const Eigen::Vector3d o2 = cameraFromProjector.t;
					const Eigen::Vector3d b = cameraFromProjector.R * Eigen::Vector3d(pn.x(), pn.y(), 1.0);
					/* Closest points of o1 + s a and o2 + t b. */
					const double aa = a.dot(a), bb = b.dot(b), ab = a.dot(b);
					const double ad = a.dot(o2), bd = b.dot(o2);
					const double den = aa * bb - ab * ab;
					if (den < 1e-12)
						continue;
					const double s = (ad * bb - ab * bd) / den;
					const double t = (ab * ad - aa * bd) / den;
					const Eigen::Vector3d p1 = s * a, p2 = o2 + t * b;
					if ((p1 - p2).norm() > options.maxRayGapMm)
						continue;
					p = 0.5 * (p1 + p2);
				} else if (!columnPoint(xn, d.column[i], p)) {
					continue;
				}
				if (!(p.z() >= options.minDepthMm && p.z() <= options.maxDepthMm))
					continue;
				part.cloud.points.push_back(p.cast<float>());
				cloud::Rgb c{200, 200, 200};
				if (colour) {
					const uint8_t *px = colour->row(y) + x * colour->channels;
					c = colour->channels >= 3 ? cloud::Rgb{px[0], px[1], px[2]} : cloud::Rgb{px[0], px[0], px[0]};
				}
				part.cloud.colors.push_back(c);
				part.quality.push_back(d.confidence[i]);
				part.pixel.push_back(static_cast<uint32_t>(i));
			}
		}
	});
	size_t total = 0;
	for (const auto &p : parts)
		total += p.cloud.size();
	r.cloud.points.reserve(total);
	r.cloud.colors.reserve(total);
	r.quality.reserve(total);
	r.pixel.reserve(total);
	for (auto &p : parts) {
		r.cloud.points.insert(r.cloud.points.end(), p.cloud.points.begin(), p.cloud.points.end());
		r.cloud.colors.insert(r.cloud.colors.end(), p.cloud.colors.begin(), p.cloud.colors.end());
		r.quality.insert(r.quality.end(), p.quality.begin(), p.quality.end());
		r.pixel.insert(r.pixel.end(), p.pixel.begin(), p.pixel.end());
	}
	return r;
}

} // namespace relicscan::sl
