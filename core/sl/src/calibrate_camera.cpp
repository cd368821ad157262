#include "relicscan/sl/calibrate_camera.h"

#include <algorithm>

#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>

namespace relicscan::sl {

std::vector<Eigen::Vector3d> BoardSpec::corners() const
{
	std::vector<Eigen::Vector3d> c;
	c.reserve(static_cast<size_t>(cols) * rows);
	for (int j = 0; j < rows; ++j)
		for (int i = 0; i < cols; ++i)
			c.emplace_back(i * squareMm, j * squareMm, 0.0);
	return c;
}

std::vector<Eigen::Vector2f> findBoardCorners(const Image &grey, const BoardSpec &board)
{
	std::vector<Eigen::Vector2f> out;
	if (grey.empty() || grey.channels != 1)
		return out;
	cv::Mat m(grey.height, grey.width, CV_8U, const_cast<uint8_t *>(grey.data.data()));
	std::vector<cv::Point2f> corners;
	const cv::Size size(board.cols, board.rows);
	bool found = cv::findChessboardCorners(m, size, corners,
					       cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
	if (!found)
		return out;
	/* The sub-pixel window: a third of the smallest corner spacing. */
	double spacing = 1e9;
	for (int j = 0; j < board.rows; ++j)
		for (int i = 0; i + 1 < board.cols; ++i)
			spacing = std::min<double>(spacing, cv::norm(corners[j * board.cols + i + 1] - corners[j * board.cols + i]));
	const int win = std::clamp(static_cast<int>(spacing / 3), 2, 11);
	cv::cornerSubPix(m, corners, cv::Size(win, win), cv::Size(-1, -1),
			 cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-4));
	const cv::Point2f a = corners.front(), b = corners.back();
	if (a.x + a.y > b.x + b.y)
		std::reverse(corners.begin(), corners.end());
	for (const cv::Point2f &p : corners)
		out.emplace_back(p.x, p.y);
	return out;
}

CameraCalibrationResult calibrateCameraFromCorners(const std::vector<std::vector<Eigen::Vector2f>> &corners,
						   const BoardSpec &board, int width, int height)
{
	CameraCalibrationResult r;
	std::vector<std::vector<cv::Point3f>> obj;
	std::vector<std::vector<cv::Point2f>> img;
	std::vector<cv::Point3f> boardPts;
	for (const Eigen::Vector3d &p : board.corners())
		boardPts.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()), 0.0f);
	for (const auto &view : corners) {
		if (view.size() != boardPts.size()) {
			r.status = {StatusCode::InvalidArgument, "calibrate camera: a view has the wrong number of corners"};
			return r;
		}
		obj.push_back(boardPts);
		std::vector<cv::Point2f> v;
		for (const auto &c : view)
			v.emplace_back(c.x(), c.y());
		img.push_back(std::move(v));
	}
	if (obj.size() < 3) {
		r.status = {StatusCode::TooFewPoints,
			    "calibrate camera: the board was found in " + std::to_string(obj.size()) + " views, 3 needed"};
		return r;
	}
	cv::Mat K, D;
	std::vector<cv::Mat> rvecs, tvecs;
	try {
		r.rms = cv::calibrateCamera(obj, img, cv::Size(width, height), K, D, rvecs, tvecs, 0,
					    cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-12));
	} catch (const cv::Exception &e) {
		r.status = {StatusCode::Internal, std::string("calibrate camera: ") + e.what()};
		return r;
	}
	r.camera = {width, height, K.at<double>(0, 0), K.at<double>(1, 1), K.at<double>(0, 2), K.at<double>(1, 2), {}};
	for (int i = 0; i < 5 && i < static_cast<int>(D.total()); ++i)
		r.camera.dist[i] = D.at<double>(i);
	for (size_t v = 0; v < rvecs.size(); ++v) {
		cv::Mat R;
		cv::Rodrigues(rvecs[v], R);
		Pose p;
		cv::cv2eigen(R, p.R);
		cv::Mat t = tvecs[v];
		p.t = Eigen::Vector3d(t.at<double>(0), t.at<double>(1), t.at<double>(2));
		r.cameraFromBoard.push_back(p);
	}
	return r;
}

} // namespace relicscan::sl
