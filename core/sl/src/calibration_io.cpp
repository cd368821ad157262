#include "relicscan/sl/calibration.h"

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>

#include "relicscan/common/atomic_dir.h"

namespace relicscan::sl {

namespace {

cv::Mat cameraMatrix(const CameraModel &m)
{
	return (cv::Mat_<double>(3, 3) << m.fx, 0, m.cx, 0, m.fy, m.cy, 0, 0, 1);
}

cv::Mat distortion(const CameraModel &m)
{
	return (cv::Mat_<double>(1, 5) << m.dist[0], m.dist[1], m.dist[2], m.dist[3], m.dist[4]);
}

bool readModel(const cv::FileStorage &fs, const std::string &prefix, CameraModel &m)
{
	cv::Mat K, D, S;
	fs[prefix + "_matrix"] >> K;
	fs[prefix + "_distortion"] >> D;
	fs[prefix + "_size"] >> S;
	if (K.rows != 3 || K.cols != 3 || D.total() < 4 || S.total() != 2)
		return false;
	K.convertTo(K, CV_64F);
	D.convertTo(D, CV_64F);
	S.convertTo(S, CV_64F);
	m.fx = K.at<double>(0, 0);
	m.fy = K.at<double>(1, 1);
	m.cx = K.at<double>(0, 2);
	m.cy = K.at<double>(1, 2);
	m.dist = {};
	for (size_t i = 0; i < std::min<size_t>(5, D.total()); ++i)
		m.dist[i] = D.at<double>(static_cast<int>(i));
	m.width = static_cast<int>(S.at<double>(0));
	m.height = static_cast<int>(S.at<double>(1));
	return m.fx > 0 && m.fy > 0 && m.width > 0 && m.height > 0;
}

} // namespace

Pose Calibration::turntableFromCamera() const
{
	/* Rows of R: the turntable axes in camera coordinates. X points from the axis towards the
	 * camera centre (the origin of the camera frame), made perpendicular to the axis. */
	const Eigen::Vector3d z = axisDirection.normalized();
	Eigen::Vector3d x = -axisPoint;
	x -= x.dot(z) * z;
	x.normalize();
	const Eigen::Vector3d y = z.cross(x);
	Pose p;
	p.R.row(0) = x.transpose();
	p.R.row(1) = y.transpose();
	p.R.row(2) = z.transpose();
	p.t = -p.R * axisPoint;
	return p;
}

Status writeCalibration(const std::filesystem::path &path, const Calibration &c)
{
	std::string text;
	try {
		cv::FileStorage fs(".yml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY);
		fs << "camera_matrix" << cameraMatrix(c.camera);
		fs << "camera_distortion" << distortion(c.camera);
		fs << "camera_size" << (cv::Mat_<int>(1, 2) << c.camera.width, c.camera.height);
		fs << "projector_matrix" << cameraMatrix(c.projector);
		fs << "projector_distortion" << distortion(c.projector);
		fs << "projector_size" << (cv::Mat_<int>(1, 2) << c.projector.width, c.projector.height);
		cv::Mat R, T, P, D;
		cv::eigen2cv(c.projectorFromCamera.R, R);
		cv::eigen2cv(c.projectorFromCamera.t, T);
		fs << "R" << R << "T" << T;
		if (c.hasAxis) {
			cv::eigen2cv(c.axisPoint, P);
			cv::eigen2cv(c.axisDirection, D);
			fs << "turntable_axis_point" << P << "turntable_axis_direction" << D;
		}
		fs << "rms_camera" << c.rmsCamera << "rms_projector" << c.rmsProjector << "rms_stereo" << c.rmsStereo;
		cv::Mat W;
		cv::eigen2cv(c.whiteBalance, W);
		fs << "white_balance" << W;
		text = fs.releaseAndGetString();
	} catch (const cv::Exception &e) {
		return {StatusCode::Internal, std::string("cannot serialise calibration: ") + e.what()};
	}
	return writeFileAtomic(path, text);
}

CalibrationReadResult readCalibration(const std::filesystem::path &path)
{
	CalibrationReadResult r;
	if (!std::filesystem::exists(path)) {
		r.status = {StatusCode::NotFound, "calibration file " + path.string() + " does not exist"};
		return r;
	}
	try {
		cv::FileStorage fs(path.string(), cv::FileStorage::READ);
		if (!fs.isOpened()) {
			r.status = {StatusCode::BadInput, "cannot parse calibration file " + path.string()};
			return r;
		}
		Calibration &c = r.calibration;
		if (!readModel(fs, "camera", c.camera) || !readModel(fs, "projector", c.projector)) {
			r.status = {StatusCode::BadInput, path.string() + ": camera_/projector_ matrix, distortion or size missing"};
			return r;
		}
		cv::Mat R, T;
		fs["R"] >> R;
		fs["T"] >> T;
		if (R.rows != 3 || R.cols != 3 || T.total() != 3) {
			r.status = {StatusCode::BadInput, path.string() + ": R (3x3) or T (3x1) missing"};
			return r;
		}
		R.convertTo(R, CV_64F);
		T = T.reshape(1, 3);
		T.convertTo(T, CV_64F);
		cv::cv2eigen(R, c.projectorFromCamera.R);
		cv::cv2eigen(T, c.projectorFromCamera.t);
		cv::Mat P, D;
		fs["turntable_axis_point"] >> P;
		fs["turntable_axis_direction"] >> D;
		if (P.total() == 3 && D.total() == 3) {
			P = P.reshape(1, 3);
			D = D.reshape(1, 3);
			P.convertTo(P, CV_64F);
			D.convertTo(D, CV_64F);
			cv::cv2eigen(P, c.axisPoint);
			cv::cv2eigen(D, c.axisDirection);
			c.axisDirection.normalize();
			c.hasAxis = true;
		}
		c.rmsCamera = static_cast<double>(fs["rms_camera"].empty() ? 0.0 : (double)fs["rms_camera"]);
		c.rmsProjector = static_cast<double>(fs["rms_projector"].empty() ? 0.0 : (double)fs["rms_projector"]);
		c.rmsStereo = static_cast<double>(fs["rms_stereo"].empty() ? 0.0 : (double)fs["rms_stereo"]);
		/* Files written before the white balance have none: the gains stay 1 1 1. */
		cv::Mat W;
		fs["white_balance"] >> W;
		if (!W.empty()) {
			if (W.total() != 3) {
				r.status = {StatusCode::BadInput, path.string() + ": white_balance must be 3 gains (R G B)"};
				return r;
			}
			W = W.reshape(1, 3);
			W.convertTo(W, CV_64F);
			cv::cv2eigen(W, c.whiteBalance);
			if (!(c.whiteBalance.minCoeff() > 0.0) || !c.whiteBalance.allFinite()) {
				r.status = {StatusCode::BadInput, path.string() + ": white_balance gains must be > 0"};
				return r;
			}
		}
	} catch (const cv::Exception &e) {
		r.status = {StatusCode::BadInput, "cannot parse calibration file " + path.string() + ": " + e.what()};
	}
	return r;
}

} // namespace relicscan::sl
