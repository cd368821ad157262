#include "sections.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

namespace relicscan::unfold
{

size_t footOnGuide(const GuideCurve &g, const Eigen::Vector3d &q)
{
	size_t best = 0;
	double bestDist = 1e300;
	for (size_t k = 0; k < g.p.size(); k++) {
		const double d = (g.p[k] - q).squaredNorm();
		if (d < bestDist) {
			bestDist = d;
			best = k;
		}
	}
	return best;
}

Eigen::Vector3d guideTangent(const GuideCurve &g, size_t k)
{
	const size_t a = k > 0 ? k - 1 : 0, b = std::min(g.p.size() - 1, k + 1);
	Eigen::Vector3d t = g.p[b] - g.p[a];
	if (t.norm() < 1e-12)
		return Eigen::Vector3d::UnitZ();
	t.normalize();
	return t.z() < 0 ? Eigen::Vector3d(-t) : t;
}

void referenceFrame(const Eigen::Vector3d &t, Eigen::Vector3d &e1, Eigen::Vector3d &e2)
{
	e1 = Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitX().dot(t) * t;
	if (e1.norm() < 1e-6)
		e1 = Eigen::Vector3d::UnitY() - Eigen::Vector3d::UnitY().dot(t) * t;
	e1.normalize();
	e2 = t.cross(e1);
}

bool chooseSplit(const MeridianPolyline &profile, size_t wallStart)
{
	const size_t m = profile.p.size();
	if (m < 2 || wallStart + 1 >= m || profile.arc.size() != m)
		return false;
	const double flat = std::tan(20.0 * M_PI / 180.0);
	double flatArc = 0.0;
	size_t k = wallStart;
	while (k + 1 < m) {
		const size_t k2 = sampleAfter(profile, k, 1.0);
		const double dr = radiusAt(profile, k2) - radiusAt(profile, k);
		const double dz = profile.p[k2].z() - profile.p[k].z();
		if (std::abs(dz) <= flat * std::abs(dr))
			flatArc += profile.arc[k2] - profile.arc[k];
		k = k2;
	}
	const double wall = profile.arc.back() - profile.arc[wallStart];
	return wall > 0.0 && flatArc >= 0.25 * wall;
}

PlacedSections placeSections(const MeridianPolyline &profile, const BSplineCurve &meridianCurve,
    const GuideCurve &guide, const SectionPlan &plan)
{
	PlacedSections out;
	const int rows = plan.rows, nBase = plan.nBase;
	const double rho = plan.angleRad, wallStartArc = plan.wallStartArc;
	const size_t kBase = plan.kBase;
	const bool haveCorner = plan.haveCorner;
	const Eigen::Vector2d &cornerRZ = plan.cornerRZ;
	const std::vector<double> &baseRowZ = plan.baseRowZ;
	const bool axisGuide = plan.guide == GuideMode::Axis,
		   meridianGuide = plan.guide == GuideMode::Meridian;
	if (rows < 1 || profile.p.empty())
		return out;
	double zlo = 1e300, zhi = -1e300;
	size_t klo = 0, khi = 0;
	for (size_t k = kBase; k < profile.p.size(); k++) {
		if (profile.p[k].z() < zlo) {
			zlo = profile.p[k].z();
			klo = k;
		}
		if (profile.p[k].z() > zhi) {
			zhi = profile.p[k].z();
			khi = k;
		}
	}
	/* The wall's first row on the corner itself (the spline passes a little inside it). */
	if (haveCorner && cornerRZ.y() < zhi)
		zlo = cornerRZ.y();
	const Eigen::Vector3d corner3(
	    cornerRZ.x() * std::cos(rho), cornerRZ.x() * std::sin(rho), cornerRZ.y());
	Sections &sec = out.sections;
	std::vector<Eigen::Vector3d> &meridianPoint = out.meridianPoints;
	meridianPoint.resize(rows + 1);
	sec.origin.resize(rows + 1);
	sec.tangent.resize(rows + 1);
	sec.e1.resize(rows + 1);
	sec.e2.resize(rows + 1);
	sec.meridianAngle.resize(rows + 1);
	for (int i = 0; i <= rows; i++) {
		Eigen::Vector3d o, t;
		if (meridianGuide) {
			/* Fig. 18: the meridian's B-spline split by its parameter; the
			 * cross-section is orthogonal to its tangent at the split point and centred
			 * where it meets the axis (on the split point's level where the tangent
			 * runs flatter than 60 degrees from the axis: such a plane meets the axis
			 * far away or not at all). */
			const double par = static_cast<double>(i) / rows;
			const Eigen::VectorXd rz = meridianCurve.evaluate(par),
					      d = meridianCurve.derivative(par);
			const double c = std::cos(rho), sn = std::sin(rho);
			meridianPoint[i] = Eigen::Vector3d(
			    std::max(0.0, rz(0)) * c, std::max(0.0, rz(0)) * sn, rz(1));
			t = Eigen::Vector3d(d(0) * c, d(0) * sn, d(1));
			if (!(t.norm() > 1e-12))
				t = Eigen::Vector3d::UnitZ();
			t.normalize();
			if (t.z() < 0.5) {
				t = Eigen::Vector3d::UnitZ();
				o = Eigen::Vector3d(0, 0, meridianPoint[i].z());
			} else {
				o = Eigen::Vector3d(0, 0,
				    meridianPoint[i].z()
					+ (meridianPoint[i].x() * t.x()
					      + meridianPoint[i].y() * t.y())
					    / t.z());
			}
		} else if (plan.split == SplitMode::Meridian) {
			const double s = i < nBase ? wallStartArc * i / nBase
						   : wallStartArc
				+ (profile.arc.back() - wallStartArc) * (i - nBase)
				    / (rows - nBase);
			meridianPoint[i] = atArc(profile, s);
			if (i < nBase) {
				const double r = cornerRZ.x() * i / nBase;
				meridianPoint[i] = Eigen::Vector3d(
				    r * std::cos(rho), r * std::sin(rho), baseRowZ[i]);
			}
			if (axisGuide) {
				o = Eigen::Vector3d(0, 0, meridianPoint[i].z());
				t = Eigen::Vector3d::UnitZ();
			} else {
				const size_t k = footOnGuide(guide, meridianPoint[i]);
				o = guide.p[k];
				t = guideTangent(guide, k);
			}
		} else {
			if (axisGuide) {
				o = Eigen::Vector3d(0, 0, zlo + (zhi - zlo) * i / rows);
				t = Eigen::Vector3d::UnitZ();
			} else {
				const size_t k0 = footOnGuide(guide, profile.p[klo]);
				const size_t k1 = footOnGuide(guide, profile.p[khi]);
				const double s
				    = guide.arc[k0] + (guide.arc[k1] - guide.arc[k0]) * i / rows;
				size_t k = static_cast<size_t>(
				    std::lower_bound(guide.arc.begin(), guide.arc.end(), s)
				    - guide.arc.begin());
				k = std::min(k, guide.p.size() - 1);
				o = guide.p[k];
				t = guideTangent(guide, k);
			}
			meridianPoint[i] = crossPlane(profile, o, t);
		}
		if (i == nBase && plan.cornerRow && !meridianGuide) {
			meridianPoint[i] = corner3;
			o = Eigen::Vector3d(0, 0, corner3.z());
		}
		sec.origin[i] = o;
		sec.tangent[i] = t;
		referenceFrame(t, sec.e1[i], sec.e2[i]);
		const Eigen::Vector3d rad = meridianPoint[i] - o;
		sec.meridianAngle[i]
		    = axisGuide ? rho : std::atan2(rad.dot(sec.e2[i]), rad.dot(sec.e1[i]));
	}
	out.zLow = zlo;
	out.zHigh = zhi;
	return out;
}

bool sectionsRiseSteadily(const Sections &sections, int rows)
{
	const double meanStep = (sections.origin[rows].z() - sections.origin[0].z()) / rows;
	for (int i = 0; i < rows; i++)
		if (!(sections.origin[i + 1].z() - sections.origin[i].z() > 0.2 * meanStep))
			return false;
	return true;
}

} // namespace relicscan::unfold
