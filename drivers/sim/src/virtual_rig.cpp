#include "relicscan/sim/virtual_rig.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "relicscan/sim/relic_surface.h"
#include "relicscan/sim/sherd_surface.h"

namespace relicscan::sim {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

Eigen::Matrix3d rotZ(double a)
{
	return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

float luminance(const Eigen::Vector3f &c)
{
	return 0.299f * c.x() + 0.587f * c.y() + 0.114f * c.z();
}

/* Blinn-Phong, normalised so that the lobe's energy stays about the same as it narrows. */
float blinnPhong(const Eigen::Vector3d &n, const Eigen::Vector3d &toLight, const Eigen::Vector3d &toEye, double ks,
		 double gloss)
{
	const Eigen::Vector3d h = (toLight + toEye).normalized();
	const double c = std::max(0.0, n.dot(h));
	return static_cast<float>(ks * (gloss + 8.0) / 8.0 * std::pow(c, gloss));
}

} // namespace

VirtualRig::VirtualRig(const SceneConfig &scene) : scene_(scene), relic_(std::make_unique<RelicSurface>(scene_.relic))
{
	if (scene_.sherd.enabled)
		sherd_ = std::make_unique<SherdSurface>(scene_.sherd, scene_.relic);
	const sl::CameraModel &cam = scene_.rig.camera;
	cameraRays_.resize(static_cast<size_t>(cam.width) * cam.height);
	cv::parallel_for_(cv::Range(0, cam.height), [&](const cv::Range &r) {
		for (int y = r.start; y < r.end; ++y)
			for (int x = 0; x < cam.width; ++x)
				cameraRays_[static_cast<size_t>(y) * cam.width + x] = cam.pixelToNormalized({double(x), double(y)});
	});
}

VirtualRig::~VirtualRig() = default;

sl::Pose VirtualRig::turntableFromBoard(const Subject &subject) const
{
	const BoardConfig &b = scene_.board;
	const double tau = subject.boardTiltDeg * M_PI / 180.0;
	const Eigen::Vector3d bx(0, 1, 0), by(std::sin(tau), 0, -std::cos(tau));
	const Eigen::Vector3d bz = bx.cross(by);
	sl::Pose p;
	p.R.col(0) = bx;
	p.R.col(1) = by;
	p.R.col(2) = bz;
	const double S = b.squareMm;
	p.t = Eigen::Vector3d(-(b.rows - 1) / 2.0 * S * std::sin(tau), -(b.cols - 1) / 2.0 * S,
			      b.liftMm + (b.rows - 1) * S * std::cos(tau));
	/* So far centred on the axis; then turned and moved on the plate. */
	const Eigen::Matrix3d yaw = rotZ(subject.boardYawDeg * M_PI / 180.0);
	p.R = yaw * p.R;
	p.t = yaw * p.t + Eigen::Vector3d(subject.boardOffsetMm.x(), subject.boardOffsetMm.y(), 0.0);
	return p;
}

sl::Pose VirtualRig::worldFromLabel(const Subject &subject) const
{
	const sl::Pose worldFromCamera = scene_.rig.cameraFromWorld.inverse();
	const double tilt = subject.labelTiltDeg * M_PI / 180.0;
	sl::Pose cameraFromLabel;
	cameraFromLabel.R = Eigen::AngleAxisd(tilt, Eigen::Vector3d::UnitX()).toRotationMatrix();
	cameraFromLabel.t = Eigen::Vector3d(0, 0, subject.labelDistanceMm);
	sl::Pose p;
	p.R = worldFromCamera.R * cameraFromLabel.R;
	p.t = worldFromCamera.R * cameraFromLabel.t + worldFromCamera.t;
	return p;
}

bool VirtualRig::labelHit(const Eigen::Vector3d &o, const Eigen::Vector3d &d, const Subject &subject,
			  const sl::Pose &pose, double &t, Eigen::Vector3d &normal, Eigen::Vector3f &albedo) const
{
	if (!subject.label || subject.label->empty())
		return false;
	const sl::Image &img = *subject.label;
	const Eigen::Vector3d ol = pose.R.transpose() * (o - pose.t);
	const Eigen::Vector3d dl = pose.R.transpose() * d;
	if (std::fabs(dl.z()) < 1e-12)
		return false;
	const double tl = -ol.z() / dl.z();
	if (tl <= 1e-9 || tl >= t)
		return false;
	const Eigen::Vector3d p = ol + tl * dl;
	const double w = subject.labelWidthMm, h = w * img.height / img.width;
	if (std::fabs(p.x()) > w / 2 || std::fabs(p.y()) > h / 2)
		return false;
	/* The printed picture, bilinear. */
	const double fx = std::clamp((p.x() / w + 0.5) * img.width - 0.5, 0.0, img.width - 1.0);
	const double fy = std::clamp((p.y() / h + 0.5) * img.height - 0.5, 0.0, img.height - 1.0);
	const int x0 = static_cast<int>(fx), y0 = static_cast<int>(fy);
	const int x1 = std::min(x0 + 1, img.width - 1), y1 = std::min(y0 + 1, img.height - 1);
	const double ax = fx - x0, ay = fy - y0;
	const double v = ((1 - ax) * (1 - ay) * img.at(x0, y0) + ax * (1 - ay) * img.at(x1, y0) +
			  (1 - ax) * ay * img.at(x0, y1) + ax * ay * img.at(x1, y1)) / 255.0;
	const BoardConfig &b = scene_.board;
	t = tl;
	normal = pose.R.col(2);
	albedo = Eigen::Vector3f::Constant(static_cast<float>(b.black + (b.white - b.black) * v));
	return true;
}

std::vector<Eigen::Vector3d> VirtualRig::boardCorners() const
{
	std::vector<Eigen::Vector3d> c;
	for (int j = 0; j < scene_.board.rows; ++j)
		for (int i = 0; i < scene_.board.cols; ++i)
			c.emplace_back(i * scene_.board.squareMm, j * scene_.board.squareMm, 0.0);
	return c;
}

double VirtualRig::boardAlbedo(const Eigen::Vector3d &p, double footprint) const
{
	/* The checker averaged over the pixel's footprint (a box of that width in board units): per
	 * axis a signed ramp across each edge, their product is the box-filtered checker. */
	const BoardConfig &b = scene_.board;
	const double S = b.squareMm, w = std::max(footprint, 1e-6);
	auto ramp = [&](double x, double lo, double hi) {
		/* +-1 by the parity of the square, ramping to 0 over w/2 at every edge; outside the
		 * checker area (lo..hi) the margin is white. */
		const double q = x / S;
		const double k = std::floor(q);
		const double edge = S * std::min(q - k, k + 1 - q);
		const double sign = (static_cast<long>(k) & 1) ? -1.0 : 1.0;
		double v = sign * std::clamp(edge / (0.5 * w), 0.0, 1.0);
		/* The outer edges of the checker area blend into the white margin. */
		const double out = std::clamp(0.5 + std::max(lo - x, x - hi) / w, 0.0, 1.0);
		return std::pair<double, double>(v, out);
	};
	const auto [sx, ox] = ramp(p.x(), -S, b.cols * S);
	const auto [sy, oy] = ramp(p.y(), -S, b.rows * S);
	const double inChecker = 0.5 - 0.5 * sx * sy; // 1 = white where the parities differ
	const double checker = b.black + (b.white - b.black) * inChecker;
	const double outside = std::max(ox, oy);
	return checker * (1.0 - outside) + b.white * outside;
}

bool VirtualRig::castRay(const Eigen::Vector3d &o, const Eigen::Vector3d &d, double tMax, const Subject &subject,
			 const sl::Pose &boardPose, double &t, Eigen::Vector3d &normal, Eigen::Vector3f &albedo,
			 HitKind &kind) const
{
	t = tMax;
	kind = HitKind::None;
	/* The plate, seen from above. */
	if (d.z() < 0 && o.z() > 0) {
		const double tp = -o.z() / d.z();
		if (tp > 1e-9 && tp < t) {
			const Eigen::Vector3d p = o + tp * d;
			if (p.x() * p.x() + p.y() * p.y() <= scene_.rig.plateRadiusMm * scene_.rig.plateRadiusMm) {
				t = tp;
				normal = Eigen::Vector3d::UnitZ();
				albedo = Eigen::Vector3f::Constant(static_cast<float>(scene_.rig.plateAlbedo));
				kind = HitKind::Plate;
			}
		}
	}
	if (subject.kind == Subject::Kind::Relic || subject.kind == Subject::Kind::Label) {
		SurfaceHit h;
		bool holder = false;
		if (sherd_) {
			if (sherd_->intersect(o, d, 1e-9, t, h, holder)) {
				t = h.t;
				normal = h.normal;
				albedo = h.albedo;
				kind = holder ? HitKind::Holder : HitKind::Sherd;
			}
		} else if (relic_->intersect(o, d, 1e-9, t, h)) {
			t = h.t;
			normal = h.normal;
			albedo = h.albedo;
			kind = h.side ? HitKind::RelicSide : HitKind::RelicLid;
		}
		if (subject.kind == Subject::Kind::Label && labelHit(o, d, subject, boardPose, t, normal, albedo))
			kind = HitKind::Label;
	} else {
		const Eigen::Vector3d ob = boardPose.R.transpose() * (o - boardPose.t);
		const Eigen::Vector3d db = boardPose.R.transpose() * d;
		if (std::fabs(db.z()) > 1e-12) {
			const double tb = -ob.z() / db.z();
			if (tb > 1e-9 && tb < t) {
				const Eigen::Vector3d p = ob + tb * db;
				const BoardConfig &b = scene_.board;
				const double S = b.squareMm, m = b.marginMm;
				if (p.x() >= -S - m && p.x() <= b.cols * S + m && p.y() >= -S - m && p.y() <= b.rows * S + m) {
					t = tb;
					normal = boardPose.R.col(2);
					const double footprint =
						tb / scene_.rig.camera.fx / std::max(0.2, std::fabs(db.z()));
					albedo = Eigen::Vector3f::Constant(static_cast<float>(boardAlbedo(p, footprint)));
					kind = HitKind::Board;
				}
			}
		}
	}
	return kind != HitKind::None;
}

ViewGeometry VirtualRig::computeView(double turntableRad, const Subject &subject) const
{
	const RigConfig &rig = scene_.rig;
	const sl::CameraModel &cam = rig.camera;
	ViewGeometry g;
	g.width = cam.width;
	g.height = cam.height;
	g.turntableRad = turntableRad;
	const size_t n = static_cast<size_t>(cam.width) * cam.height;
	const float nan = std::numeric_limits<float>::quiet_NaN();
	g.u.assign(n, nan);
	g.v.assign(n, nan);
	g.direct.assign(n, 0.0f);
	g.grey.assign(n, 0.0f);
	const bool glossy = scene_.relic.specular > 0 && scene_.relic.gloss > 0;
	if (glossy)
		g.specular.assign(n, 0.0f);
	g.albedo.assign(n, Eigen::Vector3f::Zero());
	g.point.assign(n, Eigen::Vector3f::Constant(nan));
	g.hit.assign(n, HitKind::None);

	const Eigen::Matrix3d toObject = rotZ(-turntableRad), toWorld = rotZ(turntableRad);
	const sl::Pose worldFromCamera = rig.cameraFromWorld.inverse();
	const Eigen::Vector3d camO = toObject * worldFromCamera.t;
	const Eigen::Matrix3d camToObject = toObject * worldFromCamera.R;
	const Eigen::Vector3d projO = toObject * rig.projectorFromWorld.inverse().t;
	sl::Pose boardPose = subject.kind == Subject::Kind::Board ? turntableFromBoard(subject) : sl::Pose{};
	if (subject.kind == Subject::Kind::Label) {
		/* The card is held before the camera, not turned with the plate: into this view's object frame. */
		const sl::Pose w = worldFromLabel(subject);
		boardPose.R = toObject * w.R;
		boardPose.t = toObject * w.t;
	}
	const double d0 = rig.nominalDistanceMm;

	cv::parallel_for_(cv::Range(0, cam.height), [&](const cv::Range &range) {
		for (int y = range.start; y < range.end; ++y) {
			for (int x = 0; x < cam.width; ++x) {
				const size_t i = static_cast<size_t>(y) * cam.width + x;
				const Eigen::Vector2d &xn = cameraRays_[i];
				const Eigen::Vector3d d = (camToObject * Eigen::Vector3d(xn.x(), xn.y(), 1.0)).normalized();
				double t;
				Eigen::Vector3d nrm;
				Eigen::Vector3f alb;
				HitKind kind;
				if (!castRay(camO, d, kInf, subject, boardPose, t, nrm, alb, kind))
					continue;
				const Eigen::Vector3d p = camO + t * d;
				if (nrm.dot(d) > 0)
					nrm = -nrm; // two-sided board: the side the camera sees
				g.hit[i] = kind;
				g.point[i] = p.cast<float>();
				g.albedo[i] = alb;
				g.grey[i] = luminance(alb);
				/* Projector coordinates of the point. */
				const Eigen::Vector3d pp = rig.projectorFromWorld.apply(toWorld * p);
				if (pp.z() <= 1.0)
					continue;
				const Eigen::Vector2d uv = rig.projector.project(pp);
				if (!rig.projector.contains(uv))
					continue;
				g.u[i] = static_cast<float>(uv.x());
				g.v[i] = static_cast<float>(uv.y());
				/* Light from the projector: facing it, not shadowed. */
				Eigen::Vector3d l = projO - p;
				const double dist = l.norm();
				l /= dist;
				const double cosi = nrm.dot(l);
				if (cosi <= 0)
					continue;
				double ts;
				Eigen::Vector3d ns;
				Eigen::Vector3f as;
				HitKind ks;
				if (castRay(p + 0.01 * nrm, l, dist, subject, boardPose, ts, ns, as, ks))
					continue;
				g.direct[i] = static_cast<float>(rig.exposure * cosi * (d0 / dist) * (d0 / dist));
				if (glossy && (kind == HitKind::RelicSide || kind == HitKind::RelicLid || kind == HitKind::Sherd))
					g.specular[i] = g.direct[i] * blinnPhong(nrm, l, -d, scene_.relic.specular, scene_.relic.gloss);
			}
		}
	});
	return g;
}

namespace {

/* The charge over a full well (signal over 1), a fraction of it spread into the neighbours. */
void bloomSpill(cv::Mat &signal, const RigConfig &rig)
{
	if (rig.bloom <= 0)
		return;
	cv::Mat excess;
	cv::max(signal - 1.0f, 0.0f, excess);
	if (cv::countNonZero(excess) == 0)
		return;
	cv::GaussianBlur(excess, excess, cv::Size(0, 0), std::max(rig.bloomPx, 0.3), std::max(rig.bloomPx, 0.3),
			 cv::BORDER_REPLICATE);
	signal += static_cast<float>(rig.bloom) * excess;
}

/* Blur, noise, the well's clipping, gain, response and quantisation of one linear signal plane
 * (0..1 = full well). */
void expose(cv::Mat &signal, const RigConfig &rig, cv::RNG &rng, uint8_t *out, int channels, int channel,
	    double gain = 1.0)
{
	if (rig.blurSigmaPx > 0.05)
		cv::GaussianBlur(signal, signal, cv::Size(0, 0), rig.blurSigmaPx, rig.blurSigmaPx, cv::BORDER_REPLICATE);
	bloomSpill(signal, rig);
	cv::Mat noise(signal.size(), CV_32F);
	rng.fill(noise, cv::RNG::NORMAL, 0.0, 1.0);
	const float fw = static_cast<float>(rig.fullWellElectrons);
	const float read2 = static_cast<float>(rig.readNoiseElectrons * rig.readNoiseElectrons);
	const float gamma = static_cast<float>(rig.cameraGamma);
	const int n = signal.rows * signal.cols;
	const float *s = signal.ptr<float>();
	const float *z = noise.ptr<float>();
	const bool linear = std::fabs(gamma - 1.0f) < 1e-6f;
	const float g = static_cast<float>(gain);
	for (int i = 0; i < n; ++i) {
		const float e = std::min(std::max(s[i], 0.0f), 1.0f) * fw; // the well holds fw electrons
		/* A full well reads full (its charge is clipped before the readout's noise). */
		const float noisy = e >= fw ? fw : std::clamp(e + z[i] * std::sqrt(e + read2), 0.0f, fw);
		float lin = std::min(g * noisy / fw, 1.0f);
		lin = linear ? lin : std::pow(lin, gamma);
		out[static_cast<size_t>(i) * channels + channel] = static_cast<uint8_t>(255.0f * lin + 0.5f);
	}
}

/* The projector's optics: each projector pixel spreads as a cubic B-spline (a blur of about 0.58
 * projector pixels), which is what makes the projected image continuous. */
inline void bsplineWeights(float f, float w[4])
{
	const float f2 = f * f, f3 = f2 * f;
	w[0] = (1 - f) * (1 - f) * (1 - f) / 6.0f;
	w[1] = (3 * f3 - 6 * f2 + 4) / 6.0f;
	w[2] = (-3 * f3 + 3 * f2 + 3 * f + 1) / 6.0f;
	w[3] = f3 / 6.0f;
}

float sampleEmission(const std::vector<float> &lin, int pw, int ph, float u, float v)
{
	const float fx = std::floor(u), fy = std::floor(v);
	const int x0 = static_cast<int>(fx), y0 = static_cast<int>(fy);
	float wx[4], wy[4];
	bsplineWeights(u - fx, wx);
	bsplineWeights(v - fy, wy);
	int xs[4];
	for (int k = 0; k < 4; ++k)
		xs[k] = std::clamp(x0 - 1 + k, 0, pw - 1);
	float sum = 0.0f;
	for (int j = 0; j < 4; ++j) {
		const float *row = lin.data() + static_cast<size_t>(std::clamp(y0 - 1 + j, 0, ph - 1)) * pw;
		sum += wy[j] * (wx[0] * row[xs[0]] + wx[1] * row[xs[1]] + wx[2] * row[xs[2]] + wx[3] * row[xs[3]]);
	}
	return sum;
}

} // namespace

namespace {

/* Linear projector emission per pattern pixel (display gamma). */
std::vector<float> emission(const sl::Image &pattern, double projectorGamma)
{
	float lut[256];
	for (int k = 0; k < 256; ++k)
		lut[k] = static_cast<float>(std::pow(k / 255.0, projectorGamma));
	std::vector<float> lin(pattern.data.size());
	for (size_t k = 0; k < lin.size(); ++k)
		lin[k] = lut[pattern.data[k]];
	return lin;
}

/* The light each camera pixel receives per unit reflectance: ambient + projector. */
std::vector<float> irradiance(const ViewGeometry &view, const std::vector<float> &lin, const sl::Image &pattern,
			      const RigConfig &rig)
{
	std::vector<float> e(static_cast<size_t>(view.width) * view.height);
	const float amb = static_cast<float>(rig.ambient * rig.exposure);
	cv::parallel_for_(cv::Range(0, view.height), [&](const cv::Range &r) {
		for (size_t i = static_cast<size_t>(r.start) * view.width; i < static_cast<size_t>(r.end) * view.width; ++i)
			e[i] = amb + (view.direct[i] > 0
					      ? view.direct[i] * sampleEmission(lin, pattern.width, pattern.height, view.u[i], view.v[i])
					      : 0.0f);
	});
	return e;
}

} // namespace

sl::Image VirtualRig::renderGray(const ViewGeometry &view, const sl::Image &pattern, uint64_t seed) const
{
	return renderGray(view, pattern, seed, SensorSettings{});
}

sl::Image VirtualRig::renderColor(const ViewGeometry &view, const sl::Image &pattern, uint64_t seed) const
{
	return renderColor(view, pattern, seed, SensorSettings{});
}

sl::Image VirtualRig::renderGray(const ViewGeometry &view, const sl::Image &pattern, uint64_t seed,
				 const SensorSettings &sensor) const
{
	const RigConfig &rig = scene_.rig;
	const std::vector<float> lin = emission(pattern, rig.projectorGamma);
	cv::Mat signal(view.height, view.width, CV_32F);
	float *s = signal.ptr<float>();
	const float k = static_cast<float>(sensor.exposureScale);
	const float amb = static_cast<float>(rig.ambient * rig.exposure);
	const bool glossy = !view.specular.empty();
	cv::parallel_for_(cv::Range(0, view.height), [&](const cv::Range &r) {
		for (size_t i = static_cast<size_t>(r.start) * view.width; i < static_cast<size_t>(r.end) * view.width; ++i) {
			const float e = view.direct[i] > 0
						? sampleEmission(lin, pattern.width, pattern.height, view.u[i], view.v[i])
						: 0.0f;
			s[i] = k * (view.grey[i] * (amb + view.direct[i] * e) + (glossy ? view.specular[i] * e : 0.0f));
		}
	});
	sl::Image out(view.width, view.height, 1);
	cv::RNG rng(seed * 0x9E3779B97F4A7C15ull + 1);
	expose(signal, rig, rng, out.data.data(), 1, 0, sensor.gain);
	return out;
}

sl::Image VirtualRig::renderColor(const ViewGeometry &view, const sl::Image &pattern, uint64_t seed,
				  const SensorSettings &sensor) const
{
	const RigConfig &rig = scene_.rig;
	const std::vector<float> lin = emission(pattern, rig.projectorGamma);
	const std::vector<float> e = irradiance(view, lin, pattern, rig);
	sl::Image out(view.width, view.height, 3);
	cv::RNG rng(seed * 0x9E3779B97F4A7C15ull + 7);
	const size_t n = static_cast<size_t>(view.width) * view.height;
	const float k = static_cast<float>(sensor.exposureScale);
	std::vector<float> spec;
	if (!view.specular.empty()) {
		spec.assign(n, 0.0f);
		for (size_t i = 0; i < n; ++i)
			if (view.specular[i] > 0)
				spec[i] = view.specular[i] *
					  sampleEmission(lin, pattern.width, pattern.height, view.u[i], view.v[i]);
	}
	for (int c = 0; c < 3; ++c) {
		cv::Mat signal(view.height, view.width, CV_32F);
		float *s = signal.ptr<float>();
		for (size_t i = 0; i < n; ++i)
			s[i] = k * (view.albedo[i][c] * e[i] + (spec.empty() ? 0.0f : spec[i]));
		expose(signal, rig, rng, out.data.data(), 3, c, sensor.gain);
	}
	return out;
}

Eigen::Vector3d VirtualRig::axisPointCamera() const
{
	return scene_.rig.cameraFromWorld.t;
}

Eigen::Vector3d VirtualRig::axisDirectionCamera() const
{
	return scene_.rig.cameraFromWorld.R.col(2);
}

sl::Pose VirtualRig::projectorFromCamera() const
{
	return scene_.rig.projectorFromWorld * scene_.rig.cameraFromWorld.inverse();
}

sl::Calibration VirtualRig::trueCalibration() const
{
	sl::Calibration c;
	c.camera = scene_.rig.camera;
	c.projector = scene_.rig.projector;
	c.projectorFromCamera = projectorFromCamera();
	c.hasAxis = true;
	c.axisPoint = axisPointCamera();
	c.axisDirection = axisDirectionCamera();
	return c;
}

std::vector<sl::Image> captureSequence(const VirtualRig &rig, const ViewGeometry &view, const sl::PatternSet &set,
				       uint64_t seed)
{
	std::vector<sl::Image> frames(set.frameCount());
	for (int i = 0; i < set.frameCount(); ++i)
		frames[i] = rig.renderGray(view, set.render(i), seed + static_cast<uint64_t>(i));
	return frames;
}

sl::PatternSetOptions rigPatternOptions(const RigConfig &rig, bool rows, int phaseSteps)
{
	sl::PatternSetOptions o;
	o.projectorWidth = rig.projector.width;
	o.projectorHeight = rig.projector.height;
	o.rows = rows;
	o.phaseSteps = phaseSteps;
	o.projectorGamma = rig.projectorGamma;
	return o;
}

} // namespace relicscan::sim
