#pragma once

#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "meridian_polyline.h"
#include "projection.h"
#include "relicscan/unfold/bspline.h"
#include "relicscan/unfold/unfold.h"

namespace relicscan::unfold
{

/* The guide as a dense polyline (the centre line of a bent relic). */
struct GuideCurve {
	BSplineCurve curve; // xyz over [0, 1], bottom to top
	std::vector<Eigen::Vector3d> p; // dense samples
	std::vector<double> arc;
};

/* Index of the dense guide sample closest to q (the foot of q on the guide). */
size_t footOnGuide(const GuideCurve &g, const Eigen::Vector3d &q);

/* The guide's unit tangent at sample k, pointing up (+Z). */
Eigen::Vector3d guideTangent(const GuideCurve &g, size_t k);

/* The section's reference frame for the normal t: e1 the input's X made perpendicular to t (Y
 * when X is along t), e2 = t x e1. */
void referenceFrame(const Eigen::Vector3d &t, Eigen::Vector3d &e1, Eigen::Vector3d &e2);

/* Whether the rows should be split along the meridian (SplitMode::Auto): a quarter or more of
 * the wall's profile (from sample wallStart: past a base) runs within 20 degrees of flat, over
 * steps of 1 mm (a plate, a flaring rim, a shallow bowl), where equal steps of height would
 * stretch a row over a long run of the profile. */
bool chooseSplit(const MeridianPolyline &profile, size_t wallStart);

/* Whether the sections' heights rise steadily: every step more than a fifth of the mean step
 * (false where the rows are split along a flat or folded profile: points then find their row by
 * their foot on the profile, not by their height). */
bool sectionsRiseSteadily(const Sections &sections, int rows);

/* Where the rows + 1 cross-sections go (paper 3.3, Fig. 7 and 18). */
struct SectionPlan {
	int rows = 20;
	double angleRad = 0.0; // the dial: the prime meridian's angle
	GuideMode guide = GuideMode::Axis;
	SplitMode split = SplitMode::Guide;
	/* A base on the profile (base_profile.h): the wall starts at sample kBase; with cornerRow,
	 * row nBase lies on the corner cornerRZ (radius, height), the nBase rows below it across
	 * the base (split along the meridian) at radii r_corner i / nBase and heights baseRowZ. */
	size_t kBase = 0;
	bool haveCorner = false, cornerRow = false;
	Eigen::Vector2d cornerRZ = Eigen::Vector2d::Zero();
	int nBase = 0;
	double wallStartArc = 0.0; // the profile's arc length at the wall's start
	std::vector<double> baseRowZ;
};

struct PlacedSections {
	Sections sections; // rows + 1
	std::vector<Eigen::Vector3d> meridianPoints; // rows + 1: P_i0
	double zLow = 0.0, zHigh = 0.0; // the wall's lowest and highest heights on the meridian
};

/* The sections and P_i0: with the axis, level planes from the wall's lowest to its highest point
 * on the meridian (P_i0 where the meridian crosses them) or, split along the meridian, at equal
 * arcs of it; with the centre line, planes orthogonal to it; with the meridian guide (Fig. 18),
 * orthogonal to the meridian's B-spline at equal parameters. guide: the centre line (for
 * GuideMode::Centerline). */
PlacedSections placeSections(const MeridianPolyline &profile, const BSplineCurve &meridianCurve,
    const GuideCurve &guide, const SectionPlan &plan);

} // namespace relicscan::unfold
