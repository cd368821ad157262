#include "relicscan/sl/reflectance.h"

#include <algorithm>
#include <array>
#include <cmath>

#include <Eigen/Geometry>

namespace relicscan::sl
{

namespace
{

constexpr double kLumR = 0.299, kLumG = 0.587, kLumB = 0.114;

/* 8-bit value -> linear DN (0..255) through the camera's response. */
std::array<float, 256> linearTable(double gamma)
{
	std::array<float, 256> lut {};
	for (int v = 0; v < 256; ++v)
		lut[v] = static_cast<float>(255.0 * std::pow(v / 255.0, gamma));
	return lut;
}

Eigen::Vector3f pixelRgb(const Image &image, size_t pixel)
{
	const uint8_t *p = image.data.data() + pixel * image.channels;
	return image.channels >= 3 ? Eigen::Vector3f(p[0], p[1], p[2])
				   : Eigen::Vector3f::Constant(p[0]);
}

} // namespace

Eigen::Vector3d projectorCentre(const Calibration &c)
{
	return -c.projectorFromCamera.R.transpose() * c.projectorFromCamera.t;
}

double referenceDistanceMm(const Calibration &c)
{
	const Eigen::Vector3d o = projectorCentre(c);
	if (c.hasAxis)
		return (c.axisPoint - o).norm();
	/* The camera's optical axis (0 + s z) and the projector's (o + t a): the camera's point
	 * nearest. */
	const Eigen::Vector3d z = Eigen::Vector3d::UnitZ();
	const Eigen::Vector3d a = c.projectorFromCamera.R.transpose() * Eigen::Vector3d::UnitZ();
	const double ab = z.dot(a), den = 1.0 - ab * ab;
	const double s = den > 1e-9 ? (z.dot(o) - ab * a.dot(o)) / den : o.norm();
	return (s * z - o).norm();
}

double projectorIrradiance(const Eigen::Vector3d &p, const Eigen::Vector3d &n,
    const Eigen::Vector3d &centre, double referenceMm, double *cosIncidence)
{
	const Eigen::Vector3d l = centre - p;
	const double d = l.norm();
	const double c = d > 0.0 ? n.dot(l) / d : 0.0;
	if (cosIncidence)
		*cosIncidence = c;
	return c * (referenceMm / d) * (referenceMm / d);
}

std::vector<Eigen::Vector3f> gridNormals(const TriangulateResult &view, const CameraModel &camera,
    int step, const ReflectanceOptions &options)
{
	const size_t n = view.cloud.size();
	std::vector<Eigen::Vector3f> normals(n, Eigen::Vector3f::Zero());
	const int w = camera.width, h = camera.height;
	if (n == 0 || w <= 0 || h <= 0 || view.pixel.size() != n)
		return normals;
	std::vector<int32_t> at(static_cast<size_t>(w) * h, -1);
	for (size_t i = 0; i < n; ++i)
		if (view.pixel[i] < at.size())
			at[view.pixel[i]] = static_cast<int32_t>(i);
	const int r = std::max(1, options.normalRadiusPx) * std::max(1, step);
	const double fx = camera.fx > 0 ? camera.fx : 1.0;
	for (size_t i = 0; i < n; ++i) {
		const int x = static_cast<int>(view.pixel[i] % static_cast<uint32_t>(w));
		const int y = static_cast<int>(view.pixel[i] / static_cast<uint32_t>(w));
		const Eigen::Vector3f &p = view.cloud.points[i];
		/* Neighbours farther than a few frontal spacings are across a depth edge. */
		const float maxGap
		    = static_cast<float>(options.maxNeighbourSpacings * r * p.z() / fx);
		auto neighbour = [&](int xx, int yy) -> const Eigen::Vector3f * {
			if (xx < 0 || yy < 0 || xx >= w || yy >= h)
				return nullptr;
			const int32_t k = at[static_cast<size_t>(yy) * w + xx];
			if (k < 0 || (view.cloud.points[k] - p).norm() > maxGap)
				return nullptr;
			return &view.cloud.points[k];
		};
		auto tangent
		    = [&](const Eigen::Vector3f *a, const Eigen::Vector3f *b, Eigen::Vector3f &t) {
			      if (a && b)
				      t = *b - *a;
			      else if (b)
				      t = *b - p;
			      else if (a)
				      t = p - *a;
			      else
				      return false;
			      return true;
		      };
		/* At the edge of the valid pixels the nearer neighbours, one step away. */
		Eigen::Vector3f tx, ty;
		const int s1 = std::max(1, step);
		if (!tangent(neighbour(x - r, y), neighbour(x + r, y), tx)
		    && !tangent(neighbour(x - s1, y), neighbour(x + s1, y), tx))
			continue;
		if (!tangent(neighbour(x, y - r), neighbour(x, y + r), ty)
		    && !tangent(neighbour(x, y - s1), neighbour(x, y + s1), ty))
			continue;
		Eigen::Vector3f nn = tx.cross(ty);
		const float len = nn.norm();
		if (!(len > 0.0f))
			continue;
		nn /= len;
		if (nn.dot(p) > 0.0f)
			nn = -nn;
		normals[i] = nn;
	}
	return normals;
}

ReflectanceResult computeReflectance(const TriangulateResult &view, const Image &white,
    const Image &black, const Calibration &calibration, int step, const ReflectanceOptions &o,
    const std::vector<float> &signalScale)
{
	ReflectanceResult r;
	const CameraModel &cam = calibration.camera;
	const size_t n = view.cloud.size();
	for (const Image *im : {&white, &black})
		if (im->width != cam.width || im->height != cam.height
		    || (im->channels != 1 && im->channels != 3)) {
			r.status = {StatusCode::InvalidArgument,
			    "reflectance: the white and black frames must be the camera's size, "
			    "grey or RGB"};
			return r;
		}
	if (view.pixel.size() != n) {
		r.status = {StatusCode::InvalidArgument,
		    "reflectance: the view has no pixel index per point"};
		return r;
	}
	if (!signalScale.empty() && signalScale.size() != white.pixels()) {
		r.status = {StatusCode::InvalidArgument,
		    "reflectance: the signal scale must have one value per camera pixel"};
		return r;
	}
	r.normal = gridNormals(view, cam, step, o);
	r.colour.resize(n);
	r.weight.assign(n, 0.0f);
	r.cosIncidence.assign(n, 0.0f);
	const std::array<float, 256> lin = linearTable(o.gamma);
	const double inverseGamma = o.gamma > 0.0 ? 1.0 / o.gamma : 1.0;
	const Eigen::Vector3d centre = projectorCentre(calibration);
	const double reference = o.referenceDistanceMm > 0.0 ? o.referenceDistanceMm
							     : referenceDistanceMm(calibration);
	const Eigen::Vector3f gain = calibration.whiteBalance.cast<float>();
	const float saturated = static_cast<float>(o.saturatedLevel);
	for (size_t i = 0; i < n; ++i) {
		const Eigen::Vector3f wRaw = pixelRgb(white, view.pixel[i]);
		const Eigen::Vector3f bRaw = pixelRgb(black, view.pixel[i]);
		const Eigen::Vector3f &nrm = r.normal[i];
		if (nrm.isZero()) {
			/* No surface to divide the light out of: the white frame as it is, not
			 * blended in. */
			const float k = signalScale.empty() ? 1.0f : signalScale[view.pixel[i]];
			const Eigen::Vector3f c = (wRaw * k).cwiseMin(255.0f);
			r.colour[i] = {static_cast<uint8_t>(std::lround(c.x())),
			    static_cast<uint8_t>(std::lround(c.y())), static_cast<uint8_t>(std::lround(c.z()))};
			++r.withoutNormal;
			continue;
		}
		Eigen::Vector3f signal;
		for (int c = 0; c < 3; ++c)
			signal[c] = std::max(
			    0.0f, lin[static_cast<int>(wRaw[c])] - lin[static_cast<int>(bRaw[c])]);
		const Eigen::Vector3d p = view.cloud.points[i].cast<double>();
		double cosI = 0.0;
		projectorIrradiance(p, nrm.cast<double>(), centre, reference, &cosI);
		r.cosIncidence[i] = static_cast<float>(cosI);
		const double d = (centre - p).norm();
		const double irradiance
		    = std::max(cosI, o.minCosIncidence) * (reference / d) * (reference / d);
		const double cosView = -nrm.cast<double>().dot(p) / p.norm();
		const double luminance
		    = kLumR * signal.x() + kLumG * signal.y() + kLumB * signal.z();
		double quality = std::clamp(luminance / o.goodSignalDn, 0.0, 1.0);
		const double scale = signalScale.empty() ? 1.0 : signalScale[view.pixel[i]];
		if (wRaw.maxCoeff() >= saturated) {
			quality = 0.0;
			++r.clipped;
		}
		r.weight[i]
		    = cosI >= o.minCosIncidence ? blendWeight(cosView, cosI, quality) : 0.0f;
		for (int c = 0; c < 3; ++c) {
			/* Linear reflectance in DN at the reference, balanced, then through the
			 * camera's response again so that the colour reads like its frames. */
			const double v = std::clamp(
			    signal[c] * scale / irradiance * gain[c] / 255.0, 0.0, 1.0);
			const double encoded = inverseGamma == 1.0 ? v : std::pow(v, inverseGamma);
			r.colour[i][c] = static_cast<uint8_t>(std::lround(255.0 * encoded));
		}
	}
	return r;
}

void applyReflectance(TriangulateResult &view, const ReflectanceResult &reflectance)
{
	if (reflectance.colour.size() != view.cloud.size())
		return;
	view.cloud.colors = reflectance.colour;
	view.cloud.colorWeights = reflectance.weight;
}

WhiteBalanceResult measureWhiteBalance(const Image &white, const Image &black,
    const std::vector<Eigen::Vector2f> &corners, const BoardSpec &board,
    const ReflectanceOptions &o)
{
	WhiteBalanceResult r;
	if (corners.size() != static_cast<size_t>(board.cols) * board.rows || board.cols < 2
	    || board.rows < 2) {
		r.status = {StatusCode::InvalidArgument,
		    "white balance: the board's corners were not found"};
		return r;
	}
	if (white.width != black.width || white.height != black.height
	    || white.channels != black.channels) {
		r.status = {StatusCode::InvalidArgument,
		    "white balance: the white and black frames differ in size"};
		return r;
	}
	const std::array<float, 256> lin = linearTable(o.gamma);
	struct Square {
		Eigen::Vector3d sum = Eigen::Vector3d::Zero();
		size_t n = 0;
		double luminance = 0.0;
	};
	std::vector<Square> squares;
	auto corner
	    = [&](int i, int j) { return corners[static_cast<size_t>(j) * board.cols + i]; };
	for (int j = 0; j + 1 < board.rows; ++j)
		for (int i = 0; i + 1 < board.cols; ++i) {
			const Eigen::Vector2f a = corner(i, j), b = corner(i + 1, j),
					      c = corner(i, j + 1), d = corner(i + 1, j + 1);
			const Eigen::Vector2f mid = 0.25f * (a + b + c + d);
			/* A quarter of the square's side around its middle: clear of the edges'
			 * blur. */
			const float side = std::min(
			    {(b - a).norm(), (c - a).norm(), (d - c).norm(), (d - b).norm()});
			const int half = std::max(0, static_cast<int>(0.25f * side));
			Square s;
			for (int y = static_cast<int>(std::lround(mid.y())) - half;
			     y <= static_cast<int>(std::lround(mid.y())) + half; ++y)
				for (int x = static_cast<int>(std::lround(mid.x())) - half;
				     x <= static_cast<int>(std::lround(mid.x())) + half; ++x) {
					if (x < 0 || y < 0 || x >= white.width || y >= white.height)
						continue;
					const size_t px = static_cast<size_t>(y) * white.width + x;
					const Eigen::Vector3f wRaw = pixelRgb(white, px),
							      bRaw = pixelRgb(black, px);
					if (wRaw.maxCoeff() >= o.saturatedLevel)
						continue;
					for (int k = 0; k < 3; ++k)
						s.sum[k] += std::max(0.0f,
						    lin[static_cast<int>(wRaw[k])]
							- lin[static_cast<int>(bRaw[k])]);
					++s.n;
				}
			if (s.n == 0)
				continue;
			const Eigen::Vector3d m = s.sum / static_cast<double>(s.n);
			s.luminance = kLumR * m.x() + kLumG * m.y() + kLumB * m.z();
			squares.push_back(s);
		}
	if (squares.size() < 2) {
		r.status = {
		    StatusCode::TooFewPoints, "white balance: no unclipped squares on the board"};
		return r;
	}
	double lo = squares.front().luminance, hi = lo;
	for (const Square &s : squares) {
		lo = std::min(lo, s.luminance);
		hi = std::max(hi, s.luminance);
	}
	const double threshold = 0.5 * (lo + hi);
	Eigen::Vector3d sum = Eigen::Vector3d::Zero();
	for (const Square &s : squares)
		if (s.luminance > threshold) {
			sum += s.sum;
			r.samples += s.n;
		}
	if (r.samples == 0 || !(sum.minCoeff() > 0.0)) {
		r.status = {StatusCode::TooFewPoints,
		    "white balance: the board's white squares gave no signal"};
		return r;
	}
	r.white = sum / static_cast<double>(r.samples);
	const double luminance = kLumR * r.white.x() + kLumG * r.white.y() + kLumB * r.white.z();
	r.gain = luminance * r.white.cwiseInverse();
	return r;
}

WhiteBalanceResult combineWhiteBalance(const std::vector<WhiteBalanceResult> &boards)
{
	WhiteBalanceResult r;
	Eigen::Vector3d sum = Eigen::Vector3d::Zero();
	for (const WhiteBalanceResult &b : boards)
		if (b.status.ok() && b.samples > 0) {
			sum += b.white * static_cast<double>(b.samples);
			r.samples += b.samples;
		}
	if (r.samples == 0 || !(sum.minCoeff() > 0.0)) {
		r.status = {StatusCode::TooFewPoints, "white balance: no board gave its white"};
		return r;
	}
	r.white = sum / static_cast<double>(r.samples);
	const double luminance = kLumR * r.white.x() + kLumG * r.white.y() + kLumB * r.white.z();
	r.gain = luminance * r.white.cwiseInverse();
	return r;
}

} // namespace relicscan::sl
