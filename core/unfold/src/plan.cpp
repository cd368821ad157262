#include "plan.h"

#include <algorithm>
#include <cmath>

namespace relicscan::unfold
{

void startPlan(UnfoldPlan &plan, const UnfoldOptions &options)
{
	plan.rows = options.rows;
	plan.cols = options.cols;
	plan.angleRad = options.rotateDeg * M_PI / 180.0;
	plan.guide = options.guide;
	plan.method = options.method;
	plan.axisGuide = options.guide == GuideMode::Axis;
}

void planSections(UnfoldPlan &plan, const GuideCurve &guide)
{
	/* The sections along the guide and each row's meridian point (sections.h). */
	SectionPlan sp;
	sp.rows = plan.rows;
	sp.angleRad = plan.angleRad;
	sp.guide = plan.guide;
	sp.split = plan.split;
	sp.kBase = plan.base.kBase;
	sp.haveCorner = plan.base.haveCorner;
	sp.cornerRow = plan.rowOnCorner;
	sp.cornerRZ = plan.base.cornerRZ;
	sp.nBase = plan.nBase;
	sp.wallStartArc = plan.wallStartArc;
	sp.baseRowZ = plan.baseRowZ;
	plan.placed = placeSections(plan.profile, plan.meridian.curve, guide, sp);
	/* Whether the rows follow the heights (sections.h); where they do not, a point finds its
	 * row by its foot on the profile (planRows) and the grid measures each row's flatness. */
	plan.flatRows = plan.axisGuide && !sectionsRiseSteadily(plan.placed.sections, plan.rows);
}

void planDevelopment(UnfoldPlan &plan)
{
	/* Developed control points (3.4) and the analytic peers: development.h. */
	const std::vector<Eigen::Vector3d> &P = plan.grid.P;
	plan.peers = fitPeers(P, plan.rows, plan.cols, plan.placed.zLow, plan.method);
	plan.developed = developGrid(P, plan.rows, plan.cols, plan.peers);
	plan.patches = buildPatches(P, plan.rows, plan.cols);
}

void planRows(UnfoldPlan &plan)
{
	/* Rows by the profile's arc where the sections' heights do not rise steadily (a flat or
	 * folded profile split along the meridian): see ProfileLookup. The same lookup tells the
	 * base's points on the profile (parts.h). */
	const int rows = plan.rows, stride = plan.cols + 1;
	const MeridianPolyline &mline = plan.profile;
	plan.profileRows = plan.flatRows && plan.method == Method::Paper;
	plan.needLookup = plan.profileRows || (plan.base.kBase > 0 && plan.separateBase);
	if (plan.needLookup)
		plan.lookup.build(mline.p, mline.arc,
		    std::max(3.0 * plan.fits.wallGapMm, 0.75 * mline.arc.back() / rows));
	plan.rowArc.assign(rows + 1, 0.0);
	if (!plan.profileRows)
		return;
	const std::vector<Eigen::Vector3d> &P = plan.grid.P;
	for (int i = 0; i <= rows; i++) {
		double sa = 0.0;
		if (!plan.lookup.arcOf(
			std::hypot(P[i * stride].x(), P[i * stride].y()), P[i * stride].z(), sa))
			sa = mline.arc.back() * i / rows;
		plan.rowArc[i] = i > 0 ? std::max(sa, plan.rowArc[i - 1]) : sa;
	}
}

} // namespace relicscan::unfold
