#include "relicscan/sim/sherd_surface.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "cone_ray.h"

#include <Eigen/Geometry>

namespace relicscan::sim
{

namespace
{

constexpr double kInf = std::numeric_limits<double>::infinity();

Eigen::Matrix3d rot(const Eigen::Vector3d &axis, double deg)
{
	return Eigen::AngleAxisd(deg * M_PI / 180.0, axis).toRotationMatrix();
}

double wrapTheta(double theta)
{
	theta = std::fmod(theta, 2.0 * M_PI);
	return theta < 0 ? theta + 2.0 * M_PI : theta;
}

} // namespace

std::vector<Eigen::Vector2d> sherdInnerProfile(
    const std::vector<Eigen::Vector2d> &outer, double thickness)
{
	/* Each segment's line moved inward along its normal ((z, r): the normal of a direction (dz,
	 * dr) is (-dr, dz), outward for a wall), consecutive lines met at the new knots. */
	const size_t n = outer.size();
	std::vector<Eigen::Vector2d> dir(n - 1), nrm(n - 1);
	for (size_t i = 0; i + 1 < n; ++i) {
		dir[i] = (outer[i + 1] - outer[i]).normalized();
		nrm[i] = Eigen::Vector2d(-dir[i].y(), dir[i].x());
	}
	std::vector<Eigen::Vector2d> in(n);
	in[0] = outer[0] - thickness * nrm[0];
	in[n - 1] = outer[n - 1] - thickness * nrm[n - 2];
	for (size_t j = 1; j + 1 < n; ++j) {
		const Eigen::Vector2d a = outer[j] - thickness * nrm[j - 1],
				      b = outer[j] - thickness * nrm[j];
		const double cross = dir[j - 1].x() * dir[j].y() - dir[j - 1].y() * dir[j].x();
		if (std::fabs(cross) < 1e-9) {
			in[j] = b;
			continue;
		}
		/* a + s dir[j-1] = b + u dir[j] */
		const Eigen::Vector2d w = b - a;
		const double s = (w.x() * dir[j].y() - w.y() * dir[j].x()) / cross;
		in[j] = a + s * dir[j - 1];
	}
	return in;
}

SherdSurface::SherdSurface(const SherdConfig &config, const RelicConfig &relic)
    : config_(config)
    , relic_(relic)
{
	outer_ = config.profile.empty() ? relic.profile : config.profile;
	inner_ = sherdInnerProfile(outer_, config.thicknessMm);
	relicZMax_ = relic.profile.empty() ? 1.0 : relic.profile.back().x();
	halfArc_ = 0.5 * config.arcDeg * M_PI / 180.0;
	z0_ = config.z0Mm;
	z1_ = config.z1Mm;
	tanLo_ = std::tan(config.breakLowDeg * M_PI / 180.0);
	tanHi_ = std::tan(config.breakHighDeg * M_PI / 180.0);
	double rMax = 0.0;
	for (const auto &q : outer_)
		rMax = std::max(rMax, q.y());
	const double yMax = rMax * std::sin(std::min(halfArc_, M_PI / 2)) + 1.0;
	zLoExt_ = z0_ - std::fabs(tanLo_) * yMax;
	zHiExt_ = z1_ + std::fabs(tanHi_) * yMax;
	const double zc = 0.5 * (z0_ + z1_);
	const Eigen::Vector3d c(0.5 * (outerRadius(zc) + innerRadius(zc)), 0.0, zc);
	const Eigen::Matrix3d M = rot(Eigen::Vector3d::UnitZ(), config.yawDeg)
	    * rot(Eigen::Vector3d::UnitX(), config.rollDeg)
	    * rot(Eigen::Vector3d::UnitY(), -config.tiltDeg);
	worldFromVessel_.R = M;
	worldFromVessel_.t = Eigen::Vector3d(config.offsetMm.x(), config.offsetMm.y(), 0.0) - M * c;
	/* Lifted so that its lowest point (over dense samples of every face) is liftMm up. */
	double zMin = kInf;
	rMax = 0.0;
	Eigen::Vector3d lowest = Eigen::Vector3d::Zero();
	for (Face f : {Face::Outer, Face::Inner, Face::BreakLow, Face::BreakHigh, Face::BreakStart,
		 Face::BreakEnd})
		for (const Eigen::Vector3d &p : sampleFace(f, 0.5)) {
			if (p.z() < zMin) {
				zMin = p.z();
				lowest = p;
			}
			rMax = std::max(rMax,
			    (p - Eigen::Vector3d(config.offsetMm.x(), config.offsetMm.y(), 0.0))
				.norm());
		}
	worldFromVessel_.t.z() += config.liftMm - zMin;
	holderTop_ = config.liftMm;
	holderCentre_ = lowest.head<2>();
	boundCentre_
	    = Eigen::Vector3d(config.offsetMm.x(), config.offsetMm.y(), config.liftMm - zMin);
	boundRadius_ = rMax + 1.0;
}

double SherdSurface::eval(const std::vector<Eigen::Vector2d> &poly, double z, double *slope)
{
	size_t i = 0;
	while (i + 2 < poly.size() && z > poly[i + 1].x())
		++i;
	const double k = (poly[i + 1].y() - poly[i].y()) / (poly[i + 1].x() - poly[i].x());
	if (slope)
		*slope = k;
	return poly[i].y() + k * (z - poly[i].x());
}

bool SherdSurface::inHeights(const Eigen::Vector3d &p) const
{
	return p.z() >= z0_ + tanLo_ * p.y() && p.z() <= z1_ + tanHi_ * p.y();
}

bool SherdSurface::inArc(double x, double y) const
{
	return std::fabs(std::atan2(y, x)) <= halfArc_;
}

double SherdSurface::coneHits(const std::vector<Eigen::Vector2d> &poly, const Eigen::Vector3d &o,
    const Eigen::Vector3d &d, double tMin, double tMax) const
{
	double best = kInf;
	for (size_t i = 0; i + 1 < poly.size(); ++i) {
		/* The first and last segments run on beyond the polyline's ends (the heights may
		 * lie outside it by the offset). */
		const double za = i == 0 ? -kInf : poly[i].x(),
			     zb = i + 2 == poly.size() ? kInf : poly[i + 1].x();
		const double lo = std::max(za, zLoExt_), hi = std::min(zb, zHiExt_);
		if (lo > hi)
			continue;
		const double k = (poly[i + 1].y() - poly[i].y()) / (poly[i + 1].x() - poly[i].x());
		const double a = poly[i].y() + k * (o.z() - poly[i].x());
		double roots[2];
		const int n = coneRayRoots(o, d, a, k, roots);
		for (int j = 0; j < n; ++j) {
			const double t = roots[j];
			if (t <= tMin || t >= tMax || t >= best)
				continue;
			const Eigen::Vector3d p = o + t * d;
			if (p.z() < lo || p.z() > hi || a + k * t * d.z() < 0
			    || !inArc(p.x(), p.y()) || !inHeights(p))
				continue;
			best = t;
		}
	}
	return best;
}

double SherdSurface::hitVessel(
    const Eigen::Vector3d &o, const Eigen::Vector3d &d, double tMin, double tMax, Face &face) const
{
	double best = tMax;
	face = Face::None;
	auto take = [&](double t, Face f) {
		if (t > tMin && t < best) {
			best = t;
			face = f;
		}
	};
	take(coneHits(outer_, o, d, tMin, best), Face::Outer);
	take(coneHits(inner_, o, d, tMin, best), Face::Inner);
	/* The breaks at the bottom and the top: the planes z = zc + tan y (through the arc's
	 * middle, sloping across the arc). */
	for (const auto &[zc, tn, f] :
	    {std::tuple {z0_, tanLo_, Face::BreakLow}, std::tuple {z1_, tanHi_, Face::BreakHigh}}) {
		const double den = d.z() - tn * d.y();
		if (std::fabs(den) < 1e-12)
			continue;
		const double t = (zc + tn * o.y() - o.z()) / den;
		if (t <= tMin || t >= best)
			continue;
		const Eigen::Vector3d p = o + t * d;
		const double rho = std::hypot(p.x(), p.y());
		if (rho >= innerRadius(p.z()) && rho <= outerRadius(p.z()) && inArc(p.x(), p.y()))
			take(t, f);
	}
	/* The meridian breaks at the arc's ends. */
	for (const auto &[th, f] :
	    {std::pair {-halfArc_, Face::BreakStart}, std::pair {halfArc_, Face::BreakEnd}}) {
		const Eigen::Vector3d e(-std::sin(th), std::cos(th), 0.0),
		    er(std::cos(th), std::sin(th), 0.0);
		const double dn = d.dot(e);
		if (std::fabs(dn) < 1e-12)
			continue;
		const double t = -o.dot(e) / dn;
		if (t <= tMin || t >= best)
			continue;
		const Eigen::Vector3d p = o + t * d;
		const double rho = p.dot(er);
		if (inHeights(p) && rho >= innerRadius(p.z()) && rho <= outerRadius(p.z()))
			take(t, f);
	}
	return face == Face::None ? kInf : best;
}

Eigen::Vector3d SherdSurface::normalVessel(const Eigen::Vector3d &p, Face face) const
{
	const double rho = std::max(std::hypot(p.x(), p.y()), 1e-9);
	const Eigen::Vector3d er(p.x() / rho, p.y() / rho, 0.0);
	double k = 0.0;
	switch (face) {
	case Face::Outer:
		eval(outer_, p.z(), &k);
		return (er - k * Eigen::Vector3d::UnitZ()).normalized();
	case Face::Inner:
		eval(inner_, p.z(), &k);
		return -(er - k * Eigen::Vector3d::UnitZ()).normalized();
	case Face::BreakLow:
		return -Eigen::Vector3d(0.0, -tanLo_, 1.0).normalized();
	case Face::BreakHigh:
		return Eigen::Vector3d(0.0, -tanHi_, 1.0).normalized();
	case Face::BreakStart:
		return {-std::sin(halfArc_), -std::cos(halfArc_), 0.0};
	case Face::BreakEnd:
		return {-std::sin(halfArc_), std::cos(halfArc_), 0.0};
	default:
		return Eigen::Vector3d::UnitZ();
	}
}

bool SherdSurface::intersect(const Eigen::Vector3d &o, const Eigen::Vector3d &d, double tMin,
    double tMax, SurfaceHit &hit, bool &holder) const
{
	double best = tMax;
	holder = false;
	/* The holder: a box from the plate to its top, its sides along the sherd's yaw. */
	{
		const Eigen::Matrix3d Y = rot(Eigen::Vector3d::UnitZ(), config_.yawDeg);
		const Eigen::Vector3d c(holderCentre_.x(), holderCentre_.y(), 0.5 * holderTop_);
		const Eigen::Vector3d half(0.5 * config_.holderSizeMm.x(),
		    0.5 * config_.holderSizeMm.y(), 0.5 * holderTop_);
		const Eigen::Vector3d ol = Y.transpose() * (o - c), dl = Y.transpose() * d;
		double t0 = tMin, t1 = best;
		int axis = -1;
		bool ok = half.z() > 0;
		for (int a = 0; a < 3 && ok; ++a) {
			if (std::fabs(dl[a]) < 1e-12) {
				ok = std::fabs(ol[a]) <= half[a];
				continue;
			}
			double ta = (-half[a] - ol[a]) / dl[a], tb = (half[a] - ol[a]) / dl[a];
			if (ta > tb)
				std::swap(ta, tb);
			if (ta > t0) {
				t0 = ta;
				axis = a;
			}
			t1 = std::min(t1, tb);
			ok = t0 <= t1;
		}
		if (ok && axis >= 0 && t0 > tMin && t0 < best) {
			best = t0;
			Eigen::Vector3d nl = Eigen::Vector3d::Zero();
			nl[axis] = dl[axis] > 0 ? -1.0 : 1.0;
			hit.t = t0;
			hit.normal = Y * nl;
			hit.albedo
			    = Eigen::Vector3f::Constant(static_cast<float>(config_.holderAlbedo));
			hit.side = false;
			holder = true;
		}
	}
	/* The sherd, in the vessel's frame, when the ray passes its bounding sphere. */
	const Eigen::Vector3d oc = o - boundCentre_;
	const double b = oc.dot(d), c = oc.squaredNorm() - boundRadius_ * boundRadius_;
	if (b * b - c < 0)
		return holder;
	const sl::Pose &W = worldFromVessel_;
	const Eigen::Vector3d ov = W.R.transpose() * (o - W.t), dv = W.R.transpose() * d;
	Face face;
	const double t = hitVessel(ov, dv, tMin, best, face);
	if (t == kInf)
		return holder;
	const Eigen::Vector3d p = ov + t * dv;
	hit.t = t;
	hit.normal = W.R * normalVessel(p, face);
	hit.side = true;
	holder = false;
	const float k = static_cast<float>(relic_.albedoScale);
	if (face == Face::Outer) {
		if (relic_.albedo.empty()) {
			hit.albedo = k * relic_.uniformAlbedo.cast<float>();
		} else {
			/* The relic's albedo image, as it lies on the whole vessel (angle 0 at the
			 * arc's middle). */
			const sl::Image &a = relic_.albedo;
			const double theta = std::atan2(p.y(), p.x());
			const int cc
			    = static_cast<int>(a.width * wrapTheta(theta) / (2.0 * M_PI)) % a.width;
			const int r = std::clamp(static_cast<int>(std::lround(
						     (a.height - 1) * (1.0 - p.z() / relicZMax_))),
			    0, a.height - 1);
			const uint8_t *px = a.row(r) + cc * a.channels;
			hit.albedo = a.channels == 1 ? Eigen::Vector3f::Constant(k * px[0] / 255.0f)
						     : Eigen::Vector3f(k * px[0] / 255.0f,
							 k * px[1] / 255.0f, k * px[2] / 255.0f);
		}
	} else if (face == Face::Inner) {
		hit.albedo = k * config_.innerAlbedo.cast<float>();
	} else {
		hit.albedo = k * config_.breakAlbedo.cast<float>();
	}
	return true;
}

std::vector<Eigen::Vector3d> SherdSurface::sampleFace(Face face, double spacing) const
{
	std::vector<Eigen::Vector3d> out;
	auto put = [&](double rho, double theta, double z) {
		out.push_back(
		    worldFromVessel_.apply({rho * std::cos(theta), rho * std::sin(theta), z}));
	};
	if (face == Face::Outer || face == Face::Inner) {
		const std::vector<Eigen::Vector2d> &poly = face == Face::Outer ? outer_ : inner_;
		/* Arc length along the meridian between z0 and z1, cells of about spacing. */
		const int fine = 2000;
		std::vector<double> s(fine + 1, 0.0);
		for (int i = 1; i <= fine; ++i) {
			const double za = zLoExt_ + (zHiExt_ - zLoExt_) * (i - 1) / fine,
				     zb = zLoExt_ + (zHiExt_ - zLoExt_) * i / fine;
			s[i] = s[i - 1] + std::hypot(zb - za, eval(poly, zb) - eval(poly, za));
		}
		const int nz = std::max(1, static_cast<int>(std::ceil(s[fine] / spacing)));
		for (int iz = 0; iz < nz; ++iz) {
			const double target = s[fine] * (iz + 0.5) / nz;
			const int j = static_cast<int>(
			    std::lower_bound(s.begin(), s.end(), target) - s.begin());
			const double f
			    = j > 0 ? (target - s[j - 1]) / std::max(s[j] - s[j - 1], 1e-12) : 0.0;
			const double z
			    = zLoExt_ + (zHiExt_ - zLoExt_) * (std::max(j - 1, 0) + f) / fine;
			const double rho = eval(poly, z);
			const int nt = std::max(
			    1, static_cast<int>(std::ceil(2.0 * halfArc_ * rho / spacing)));
			for (int it = 0; it < nt; ++it) {
				const double th = -halfArc_ + 2.0 * halfArc_ * (it + 0.5) / nt;
				if (inHeights({rho * std::cos(th), rho * std::sin(th), z}))
					put(rho, th, z);
			}
		}
	} else if (face == Face::BreakLow || face == Face::BreakHigh) {
		/* On its plane: rings about the axis between the faces' radii at the arc's middle,
		 * each point kept where it lies between the faces. */
		const double zc = face == Face::BreakLow ? z0_ : z1_,
			     tn = face == Face::BreakLow ? tanLo_ : tanHi_;
		const double r0 = innerRadius(zc) - 2.0 * std::fabs(tn) - 2.0,
			     r1 = outerRadius(zc) + 2.0 * std::fabs(tn) + 2.0;
		const int nr = std::max(1, static_cast<int>(std::ceil((r1 - r0) / spacing)));
		for (int ir = 0; ir < nr; ++ir) {
			const double rho = r0 + (r1 - r0) * (ir + 0.5) / nr;
			const int nt = std::max(
			    1, static_cast<int>(std::ceil(2.0 * halfArc_ * rho / spacing)));
			for (int it = 0; it < nt; ++it) {
				const double th = -halfArc_ + 2.0 * halfArc_ * (it + 0.5) / nt;
				const double z = zc + tn * rho * std::sin(th);
				if (rho >= innerRadius(z) && rho <= outerRadius(z))
					put(rho, th, z);
			}
		}
	} else if (face == Face::BreakStart || face == Face::BreakEnd) {
		const double theta = face == Face::BreakStart ? -halfArc_ : halfArc_;
		const int nz
		    = std::max(1, static_cast<int>(std::ceil((zHiExt_ - zLoExt_) / spacing)));
		for (int iz = 0; iz < nz; ++iz) {
			const double z = zLoExt_ + (zHiExt_ - zLoExt_) * (iz + 0.5) / nz;
			const double r0 = innerRadius(z), r1 = outerRadius(z);
			const int nr
			    = std::max(1, static_cast<int>(std::ceil((r1 - r0) / spacing)));
			for (int ir = 0; ir < nr; ++ir) {
				const double rho = r0 + (r1 - r0) * (ir + 0.5) / nr;
				if (inHeights({rho * std::cos(theta), rho * std::sin(theta), z}))
					put(rho, theta, z);
			}
		}
	}
	return out;
}

double SherdSurface::distance(const Eigen::Vector3d &pw, Face *face) const
{
	const Eigen::Vector3d p = worldFromVessel_.R.transpose() * (pw - worldFromVessel_.t);
	const double rho = std::hypot(p.x(), p.y());
	double kO = 0.0, kI = 0.0;
	const double rO = eval(outer_, p.z(), &kO), rI = eval(inner_, p.z(), &kI);
	/* The solid is the intersection of six half-spaces: the largest signed distance (exact
	 * inside, a lower bound outside beyond an edge). */
	const double d[6]
	    = {(rho - rO) / std::sqrt(1.0 + kO * kO), (rI - rho) / std::sqrt(1.0 + kI * kI),
		(z0_ + tanLo_ * p.y() - p.z()) / std::sqrt(1.0 + tanLo_ * tanLo_),
		(p.z() - z1_ - tanHi_ * p.y()) / std::sqrt(1.0 + tanHi_ * tanHi_),
		p.dot(Eigen::Vector3d(-std::sin(halfArc_), -std::cos(halfArc_), 0.0)),
		p.dot(Eigen::Vector3d(-std::sin(halfArc_), std::cos(halfArc_), 0.0))};
	const int k = static_cast<int>(std::max_element(d, d + 6) - d);
	if (face)
		*face = static_cast<Face>(k);
	return std::fabs(d[k]);
}

} // namespace relicscan::sim
