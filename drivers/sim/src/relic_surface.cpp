#include "relicscan/sim/relic_surface.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "cone_ray.h"

namespace relicscan::sim {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

double wrapTheta(double theta)
{
	theta = std::fmod(theta, 2.0 * M_PI);
	return theta < 0 ? theta + 2.0 * M_PI : theta;
}

} // namespace

RelicSurface::RelicSurface(const RelicConfig &config) : profile_(config.profile), config_(config)
{
	zMax_ = profile_.back().x();
	double smax = 1.0;
	for (size_t i = 0; i + 1 < profile_.size(); ++i) {
		const double k = (profile_[i + 1].y() - profile_[i].y()) / (profile_[i + 1].x() - profile_[i].x());
		slope_.push_back(k);
		stretch_.push_back(std::sqrt(1.0 + k * k));
		smax = std::max(smax, stretch_.back());
	}
	for (const auto &p : profile_)
		maxRadius_ = std::max(maxRadius_, p.y());
	envelopeOffset_ = config.reliefLevels.empty() ? 0.0 : config.reliefDepthMm * smax + 1e-6;
	maxRadius_ += envelopeOffset_;
}

double RelicSurface::smoothRadius(double z, double *slope) const
{
	size_t i = 0;
	while (i + 2 < profile_.size() && z > profile_[i + 1].x())
		++i;
	if (slope)
		*slope = slope_[i];
	return profile_[i].y() + slope_[i] * (z - profile_[i].x());
}

double RelicSurface::relief(double thetaRad, double z) const
{
	if (config_.reliefLevels.empty())
		return 0.0;
	const int w = config_.relief.width, h = config_.relief.height;
	const double c = w * wrapTheta(thetaRad) / (2.0 * M_PI);
	const double r = std::clamp((h - 1) * (1.0 - z / zMax_), 0.0, double(h - 1));
	const int c0 = static_cast<int>(std::floor(c)) % w, r0 = std::min(static_cast<int>(r), h - 1);
	const int c1 = (c0 + 1) % w, r1 = std::min(r0 + 1, h - 1);
	const double fc = c - std::floor(c), fr = r - r0;
	const float *L = config_.reliefLevels.data();
	const double top = L[r0 * w + c0] * (1 - fc) + L[r0 * w + c1] * fc;
	const double bot = L[r1 * w + c0] * (1 - fc) + L[r1 * w + c1] * fc;
	return config_.reliefDepthMm * (top * (1 - fr) + bot * fr);
}

double RelicSurface::radius(double thetaRad, double z) const
{
	size_t i = 0;
	while (i + 2 < profile_.size() && z > profile_[i + 1].x())
		++i;
	const double r = profile_[i].y() + slope_[i] * (z - profile_[i].x());
	return r + relief(thetaRad, z) * stretch_[i];
}

Eigen::Vector3f RelicSurface::albedo(double thetaRad, double z) const
{
	const float k = static_cast<float>(config_.albedoScale);
	if (config_.albedo.empty())
		return k * config_.uniformAlbedo.cast<float>();
	const sl::Image &a = config_.albedo;
	const int c = static_cast<int>(a.width * wrapTheta(thetaRad) / (2.0 * M_PI)) % a.width;
	const int r = std::clamp(static_cast<int>(std::lround((a.height - 1) * (1.0 - z / zMax_))), 0, a.height - 1);
	const uint8_t *p = a.row(r) + c * a.channels;
	if (a.channels == 1)
		return Eigen::Vector3f::Constant(k * p[0] / 255.0f);
	return {k * p[0] / 255.0f, k * p[1] / 255.0f, k * p[2] / 255.0f};
}

double RelicSurface::gap(const Eigen::Vector3d &p) const
{
	const double rho = std::hypot(p.x(), p.y());
	return rho - radius(std::atan2(p.y(), p.x()), std::clamp(p.z(), 0.0, zMax_));
}

double RelicSurface::sideDistance(const Eigen::Vector3d &p) const
{
	const double g = gap(p);
	const Eigen::Vector3d n = sideNormal(p);
	/* gap is measured radially; the normal's radial component converts it to a distance. */
	const double rho = std::hypot(p.x(), p.y());
	const Eigen::Vector3d er(p.x() / rho, p.y() / rho, 0.0);
	return g * std::fabs(n.dot(er));
}

Eigen::Vector3d RelicSurface::sideNormal(const Eigen::Vector3d &p) const
{
	const double rho = std::hypot(p.x(), p.y());
	const double theta = std::atan2(p.y(), p.x());
	const double z = std::clamp(p.z(), 1e-3, zMax_ - 1e-3);
	const double hz = 0.02, ht = 0.02 / std::max(rho, 1.0);
	const double dRdz = (radius(theta, std::min(z + hz, zMax_)) - radius(theta, std::max(z - hz, 0.0))) /
			    (std::min(z + hz, zMax_) - std::max(z - hz, 0.0));
	const double dRdt = (radius(theta + ht, z) - radius(theta - ht, z)) / (2 * ht);
	const Eigen::Vector3d er(std::cos(theta), std::sin(theta), 0.0), et(-std::sin(theta), std::cos(theta), 0.0);
	return (er - (dRdt / rho) * et - dRdz * Eigen::Vector3d::UnitZ()).normalized();
}

double RelicSurface::coneHit(const Eigen::Vector3d &o, const Eigen::Vector3d &d, double tMin, double tMax,
			     bool envelope) const
{
	double best = kInf;
	const double off = envelope ? envelopeOffset_ : 0.0;
	for (size_t i = 0; i + 1 < profile_.size(); ++i) {
		const double z0 = profile_[i].x(), z1 = profile_[i + 1].x();
		const double k = slope_[i];
		const double a = profile_[i].y() + off + k * (o.z() - z0);
		double roots[2];
		const int n = coneRayRoots(o, d, a, k, roots);
		for (int j = 0; j < n; ++j) {
			const double t = roots[j];
			if (t <= tMin || t >= tMax || t >= best)
				continue;
			const double z = o.z() + t * d.z();
			if (z < z0 || z > z1 || a + k * t * d.z() < 0)
				continue;
			best = t;
		}
	}
	return best;
}

double RelicSurface::sideHit(const Eigen::Vector3d &o, const Eigen::Vector3d &d, double tMin, double tMax,
			     int depth) const
{
	/* The side wall lies between the smooth surface and its envelope offset by the relief depth:
	 * march through the shell from where the ray is in it to where it meets the smooth surface or
	 * leaves the shell, bisect at the first sign change; a ray that leaves the shell may enter it
	 * again further on. */
	if (depth > 6 || tMin >= tMax)
		return kInf;
	const Eigen::Vector3d o0 = o + tMin * d;
	const bool inside = o0.z() >= 0 && o0.z() <= zMax_ &&
			    std::hypot(o0.x(), o0.y()) < smoothRadius(o0.z()) + envelopeOffset_;
	double tStart = inside ? tMin : coneHit(o, d, tMin, tMax, true);
	if (tStart == kInf)
		return kInf;
	if (envelopeOffset_ == 0.0)
		return inside ? coneHit(o, d, tMin, tMax, false) : tStart;
	const double tInner = coneHit(o, d, tStart, tMax, false);
	double tEnd = std::min(tInner, coneHit(o, d, tStart + 1e-7, tMax, true));
	if (std::fabs(d.z()) > 1e-12) {
		for (double zp : {0.0, zMax_}) {
			const double t = (zp - o.z()) / d.z();
			if (t > tStart)
				tEnd = std::min(tEnd, t);
		}
	}
	tEnd = std::min(tEnd, tMax);
	if (tEnd == kInf)
		return kInf;
	auto g = [&](double t) {
		const Eigen::Vector3d p = o + t * d;
		if (p.z() < 0 || p.z() > zMax_)
			return 1.0;
		return gap(p);
	};
	const double step = 0.2;
	double ta = tStart, ga = g(ta);
	while (ta < tEnd) {
		const double tb = std::min(ta + step, tEnd);
		const double gb = g(tb);
		if (gb <= 0.0 && ga > 0.0) {
			double lo = ta, hi = tb;
			for (int it = 0; it < 16; ++it) {
				const double tm = 0.5 * (lo + hi);
				if (g(tm) > 0.0)
					lo = tm;
				else
					hi = tm;
			}
			return 0.5 * (lo + hi);
		}
		ta = tb;
		ga = gb;
	}
	if (tEnd == tInner)
		return tInner; /* on the smooth surface where the relief is 0 */
	if (tEnd >= tMax)
		return kInf;
	return sideHit(o, d, tEnd + 1e-6, tMax, depth + 1);
}

bool RelicSurface::intersect(const Eigen::Vector3d &o, const Eigen::Vector3d &d, double tMin, double tMax,
			     SurfaceHit &hit) const
{
	/* The lid. */
	double tCap = tMax;
	if (std::fabs(d.z()) > 1e-12) {
		const double t = (zMax_ - o.z()) / d.z();
		if (t > tMin && t < tMax) {
			const Eigen::Vector3d p = o + t * d;
			if (std::hypot(p.x(), p.y()) <= smoothRadius(zMax_))
				tCap = t;
		}
	}
	const double tSide = sideHit(o, d, tMin, std::min(tMax, tCap), 0);
	if (tSide == kInf && tCap >= tMax)
		return false;
	if (tCap <= tSide) {
		hit.t = tCap;
		hit.normal = Eigen::Vector3d::UnitZ();
		const Eigen::Vector3d p = o + tCap * d;
		hit.albedo = albedo(std::atan2(p.y(), p.x()), zMax_);
		hit.side = false;
		return true;
	}
	const Eigen::Vector3d p = o + tSide * d;
	hit.t = tSide;
	hit.normal = sideNormal(p);
	hit.albedo = albedo(std::atan2(p.y(), p.x()), p.z());
	hit.side = true;
	return true;
}

} // namespace relicscan::sim
