#include "base_profile.h"

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace relicscan::unfold
{

BaseProfile findBaseProfile(
    MeridianPolyline mline, const BaseProfileOptions &options, const CornerRefiner &refine)
{
	BaseProfile out;
	size_t kBase = 0;
	bool haveCorner = false, refinedCorner = false;
	BaseCorner bc;
	Eigen::Vector2d cornerRZ = Eigen::Vector2d::Zero(),
			cornerWallDir = Eigen::Vector2d::UnitY(),
			cornerBaseDir = -Eigen::Vector2d::UnitX();
	const double rho = options.angleRad;
	if (mline.p.size() > 1) {
		double rMaxM = 0.0;
		for (size_t k = 0; k < mline.p.size(); k++)
			rMaxM = std::max(rMaxM, radiusAt(mline, k));
		if (radiusAt(mline, 0) < 0.35 * rMaxM) {
			const double flat = std::tan(20.0 * M_PI / 180.0);
			size_t k = 0;
			double startAngle = 0.0;
			size_t bendStart = SIZE_MAX;
			const double kBend = 5.0 * M_PI / 180.0;
			for (; k + 1 < mline.p.size(); k++) {
				const size_t k2 = sampleAfter(mline, k, 1.0);
				const double dr = radiusAt(mline, k2) - radiusAt(mline, k);
				const double dz = mline.p[k2].z() - mline.p[k].z();
				if (!(dr > 0.0) || std::abs(dz) > flat * dr)
					break;
				/* ... and straight: a plate's rim, flat too, bends away from the
				 * base for good, a mark on the base for a few mm (the bend must
				 * last 8 mm; the base ends where it began). */
				const double angle = std::atan2(dz, dr);
				if (k == 0)
					startAngle = angle;
				if (std::abs(angle - startAngle) <= kBend) {
					bendStart = SIZE_MAX;
				} else if (bendStart == SIZE_MAX) {
					bendStart = k;
				} else if (mline.arc[k] - mline.arc[bendStart] >= 8.0) {
					k = bendStart;
					break;
				}
			}
			if (mline.arc[k] > std::max(3.0 * options.spacingMm, 0.1 * rMaxM)
			    && k + 10 < mline.p.size())
				kBase = k;
		}
	}
	/* The spline rounds the corner between base and wall (its knots are 5 mm apart), so the
	 * slope passes 20 degrees a little up the wall: the corner is where the base's line (its
	 * first 70 %) meets the wall's (2 to 6 mm past that point). */
	if (kBase > 0) {
		auto rAt = [&](size_t k) { return radiusAt(mline, k); };
		const size_t kb = static_cast<size_t>(0.7 * kBase),
			     kw0 = sampleAfter(mline, kBase, 2.0),
			     kw1 = sampleAfter(mline, kBase, 6.0);
		const Eigen::Vector2d b0(rAt(0), mline.p[0].z()), b1(rAt(kb), mline.p[kb].z());
		const Eigen::Vector2d w0(rAt(kw0), mline.p[kw0].z()),
		    w1(rAt(kw1), mline.p[kw1].z());
		const Eigen::Vector2d db = b1 - b0, dw = w1 - w0;
		const double det = db.x() * dw.y() - db.y() * dw.x();
		if (std::abs(det) > 1e-6 * db.norm() * dw.norm() && kw1 > kw0) {
			const Eigen::Vector2d rhs = w0 - b0;
			const double tb = (rhs.x() * dw.y() - rhs.y() * dw.x()) / det;
			const Eigen::Vector2d corner = b0 + tb * db;
			size_t best = kBase;
			double bestDist = 1e300;
			for (size_t k = kb; k <= kw1; k++) {
				const double d = (Eigen::Vector2d(rAt(k), mline.p[k].z()) - corner)
						     .squaredNorm();
				if (d < bestDist) {
					bestDist = d;
					best = k;
				}
			}
			kBase = best;
			haveCorner = true;
			cornerRZ = corner;
			cornerWallDir = dw.normalized();
			cornerBaseDir = -db.normalized();
			if (refine && refine(b0, b1, corner, dw, bc)) {
				refinedCorner = true;
				cornerRZ = bc.point;
				cornerWallDir = bc.wallDir;
				cornerBaseDir = bc.baseDir;
			}
		}
	}
	/* The profile through the corner: the spline up to 5 mm before it, the base's line to it,
	 * the wall's curve for 8 mm from it (both fitted where the spline is not rounded), then the
	 * spline again; it starts on the axis (the base's line from the spline's first sample). The
	 * rows' heights, the split along the meridian and the base's relief follow it. */
	if (refinedCorner) {
		auto rAt = [&](size_t k) { return radiusAt(mline, k); };
		const double c = std::cos(rho), sn = std::sin(rho),
			     step = std::max(0.01, mline.arc.back() / 4000.0);
		MeridianPolyline sharp;
		auto push = [&](const Eigen::Vector2d &q) {
			const Eigen::Vector3d p(q.x() * c, q.x() * sn, q.y());
			sharp.arc.push_back(
			    sharp.p.empty() ? 0.0 : sharp.arc.back() + (p - sharp.p.back()).norm());
			sharp.p.push_back(p);
		};
		const double rJoin = std::max(0.0, cornerRZ.x() - 5.0), tJoin = 8.0;
		if (rAt(0) > 0.0 && rAt(0) < rJoin)
			push({0.0, mline.p[0].z() - bc.baseB * rAt(0)});
		size_t k = 0;
		for (; k < kBase && rAt(k) < rJoin; k++)
			push({rAt(k), mline.p[k].z()});
		const double r0
		    = sharp.p.empty() ? 0.0 : std::hypot(sharp.p.back().x(), sharp.p.back().y());
		const int nb = std::max(2, static_cast<int>(std::ceil((cornerRZ.x() - r0) / step)));
		for (int q = sharp.p.empty() ? 0 : 1; q <= nb; q++) {
			const double r = r0 + (cornerRZ.x() - r0) * q / nb;
			push(q == nb ? cornerRZ : Eigen::Vector2d(r, bc.baseZ(r)));
		}
		const size_t corner = sharp.p.size() - 1;
		const int nw
		    = std::max(2, static_cast<int>(std::ceil((tJoin - bc.tCorner) / step)));
		for (int q = 1; q <= nw; q++)
			push(bc.wallAt(bc.tCorner + (tJoin - bc.tCorner) * q / nw));
		for (; k < mline.p.size(); k++)
			if (k > kBase
			    && (Eigen::Vector2d(rAt(k), mline.p[k].z()) - bc.origin).dot(bc.w)
				> tJoin)
				break;
		for (; k < mline.p.size(); k++)
			push({rAt(k), mline.p[k].z()});
		mline = std::move(sharp);
		kBase = corner;
	}
	out.kBase = kBase;
	out.haveCorner = haveCorner;
	out.refinedCorner = refinedCorner;
	out.corner = bc;
	out.cornerRZ = cornerRZ;
	out.cornerWallDir = cornerWallDir;
	out.cornerBaseDir = cornerBaseDir;
	out.profile = std::move(mline);
	return out;
}

} // namespace relicscan::unfold
