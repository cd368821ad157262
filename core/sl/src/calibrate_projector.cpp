#include "relicscan/sl/calibrate_projector.h"

#include <algorithm>
#include <cmath>

#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

namespace relicscan::sl {

BoardObservation observeBoard(const Image &white, const DecodeResult &decoded, const BoardSpec &board,
			      const ObserveOptions &options)
{
	BoardObservation o;
	o.corners = findBoardCorners(white, board);
	if (o.corners.empty() || decoded.row.empty() || decoded.width != white.width || decoded.height != white.height)
		return o;
	/* Board frame -> image by a homography of the corners (distortion is small over a square),
	 * used only to pick pixels on the squares: [-S, cols*S] x [-S, rows*S], less a margin. */
	std::vector<cv::Point2f> bp, ip;
	const auto pts = board.corners();
	for (size_t i = 0; i < pts.size(); ++i) {
		bp.emplace_back(static_cast<float>(pts[i].x()), static_cast<float>(pts[i].y()));
		ip.emplace_back(o.corners[i].x(), o.corners[i].y());
	}
	cv::Mat H = cv::findHomography(ip, bp);
	if (H.empty())
		return o;
	const double S = board.squareMm, m = 0.1 * S;
	const double x0 = -S + m, x1 = board.cols * S - m, y0 = -S + m, y1 = board.rows * S - m;
	std::vector<uint32_t> candidates;
	const int w = decoded.width, h = decoded.height;
	float minX = 1e9f, maxX = -1e9f, minY = 1e9f, maxY = -1e9f;
	for (const auto &c : o.corners) {
		minX = std::min(minX, c.x());
		maxX = std::max(maxX, c.x());
		minY = std::min(minY, c.y());
		maxY = std::max(maxY, c.y());
	}
	const float grow = 0.5f * std::max(maxX - minX, maxY - minY);
	const int ax = std::max(0, int(minX - grow)), bx = std::min(w - 1, int(maxX + grow));
	const int ay = std::max(0, int(minY - grow)), by = std::min(h - 1, int(maxY + grow));
	for (int y = ay; y <= by; ++y) {
		for (int x = ax; x <= bx; ++x) {
			const size_t i = static_cast<size_t>(y) * w + x;
			if (!decoded.valid(i))
				continue;
			const double X = H.at<double>(0, 0) * x + H.at<double>(0, 1) * y + H.at<double>(0, 2);
			const double Y = H.at<double>(1, 0) * x + H.at<double>(1, 1) * y + H.at<double>(1, 2);
			const double Z = H.at<double>(2, 0) * x + H.at<double>(2, 1) * y + H.at<double>(2, 2);
			const double bxm = X / Z, bym = Y / Z;
			if (bxm < x0 || bxm > x1 || bym < y0 || bym > y1)
				continue;
			candidates.push_back(static_cast<uint32_t>(i));
		}
	}
	const size_t n = candidates.size();
	const size_t keep = std::min<size_t>(n, static_cast<size_t>(std::max(1, options.maxSamples)));
	for (size_t k = 0; k < keep; ++k) {
		const uint32_t i = candidates[k * n / keep];
		o.cameraPixels.emplace_back(static_cast<float>(i % w), static_cast<float>(i / w));
		o.projectorPixels.emplace_back(decoded.column[i], decoded.row[i]);
	}
	return o;
}

ProjectorCalibrationResult calibrateProjectorFromPlanes(const CameraModel &camera,
							const std::vector<Pose> &cameraFromBoard,
							const std::vector<const BoardObservation *> &observations,
							int projectorWidth, int projectorHeight)
{
	ProjectorCalibrationResult r;
	std::vector<std::vector<cv::Point3f>> obj;
	std::vector<std::vector<cv::Point2f>> camPts, projPts;
	for (size_t v = 0; v < observations.size(); ++v) {
		const BoardObservation &o = *observations[v];
		const Pose &cb = cameraFromBoard[v];
		const Eigen::Vector3d n = cb.R.col(2);
		const double dPlane = n.dot(cb.t);
		const Pose bc = cb.inverse();
		std::vector<cv::Point3f> ov;
		std::vector<cv::Point2f> cv_, pv;
		for (size_t k = 0; k < o.cameraPixels.size(); ++k) {
			const Eigen::Vector2d xn = camera.pixelToNormalized(o.cameraPixels[k].cast<double>());
			const Eigen::Vector3d ray(xn.x(), xn.y(), 1.0);
			const double den = n.dot(ray);
			if (std::fabs(den) < 1e-9)
				continue;
			const Eigen::Vector3d pc = (dPlane / den) * ray;
			const Eigen::Vector3d pb = bc.apply(pc);
			ov.emplace_back(static_cast<float>(pb.x()), static_cast<float>(pb.y()), 0.0f);
			cv_.emplace_back(o.cameraPixels[k].x(), o.cameraPixels[k].y());
			pv.emplace_back(o.projectorPixels[k].x(), o.projectorPixels[k].y());
		}
		if (ov.size() < 50)
			continue;
		r.points += ov.size();
		obj.push_back(std::move(ov));
		camPts.push_back(std::move(cv_));
		projPts.push_back(std::move(pv));
	}
	if (obj.size() < 3) {
		r.status = {StatusCode::TooFewPoints, "calibrate projector: " + std::to_string(obj.size()) +
							      " board poses with decoded points, 3 needed"};
		return r;
	}
	cv::Mat Kc = (cv::Mat_<double>(3, 3) << camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1);
	cv::Mat Dc = (cv::Mat_<double>(1, 5) << camera.dist[0], camera.dist[1], camera.dist[2], camera.dist[3],
		      camera.dist[4]);
	cv::Mat Kp, Dp, R, T, E, F;
	std::vector<cv::Mat> rvecs, tvecs;
	const cv::Size psize(projectorWidth, projectorHeight);
	const auto crit = cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-12);
	try {
		r.rmsProjector = cv::calibrateCamera(obj, projPts, psize, Kp, Dp, rvecs, tvecs, 0, crit);
		r.rmsStereo = cv::stereoCalibrate(obj, camPts, projPts, Kc, Dc, Kp, Dp, psize, R, T, E, F,
						  cv::CALIB_FIX_INTRINSIC, crit);
	} catch (const cv::Exception &e) {
		r.status = {StatusCode::Internal, std::string("calibrate projector: ") + e.what()};
		return r;
	}
	r.projector = {projectorWidth, projectorHeight, Kp.at<double>(0, 0), Kp.at<double>(1, 1), Kp.at<double>(0, 2),
		       Kp.at<double>(1, 2), {}};
	for (int i = 0; i < 5 && i < static_cast<int>(Dp.total()); ++i)
		r.projector.dist[i] = Dp.at<double>(i);
	cv::cv2eigen(R, r.projectorFromCamera.R);
	r.projectorFromCamera.t = Eigen::Vector3d(T.at<double>(0), T.at<double>(1), T.at<double>(2));
	return r;
}

} // namespace relicscan::sl
