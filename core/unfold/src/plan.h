#pragma once

#include <vector>

#include <Eigen/Core>

#include "base_profile.h"
#include "development.h"
#include "grid.h"
#include "meridian_polyline.h"
#include "projection.h"
#include "relicscan/unfold/prime_meridian.h"
#include "relicscan/unfold/section_fit.h"
#include "relicscan/unfold/unfold.h"
#include "sections.h"

namespace relicscan::unfold
{

/* What the unfolding's stages decided, in the order they decide it (Unfolder::run is the list of
 * stages; each reads the fields above its own and writes its own). A decision one stage makes is
 * a field here, not a flag the next stage recomputes, so that a stage can be changed, and tested,
 * with a plan built by hand. All in the axis-aligned frame. */
struct UnfoldPlan {
	/* From the options. */
	int rows = 20, cols = 36;
	double angleRad = 0.0; // the dial: the prime meridian's angle
	GuideMode guide = GuideMode::Axis;
	Method method = Method::Paper;
	bool axisGuide = true; // the straight axis: level sections, the cached angles

	/* The prime meridian (planMeridian): its band and B-spline, the dense profile through it
	 * (through the base's fitted corner once planBase has run). */
	MeridianResult meridian;
	MeridianPolyline profile;

	/* The base and the split (planBase). */
	BaseProfile base; // kBase, the corner; its profile moved to `profile`
	SplitMode split = SplitMode::Guide;
	bool separateBase = true; // a base on the profile is drawn apart (base.png), not developed
	int nBase = 0; // rows across a base developed along the meridian
	int cornerRow = 0; // the row on the base's corner (nBase)
	bool rowOnCorner = false; // ... when there is such a row
	double wallStartArc = 0.0; // the profile's arc where the developed wall starts
	std::vector<double> baseRowZ; // the heights of the nBase rows across the base

	/* The sections along the guide and each row's meridian point (planSections). */
	PlacedSections placed;

	/* The control grid from the section fits (planControlGrid). */
	SectionFitOptions fits;
	bool gridOnProfile = false; // a fragment's rows: the smooth profile's radius, the fits' shape
	ControlGrid grid;

	/* The development (planDevelopment). */
	PeerDevelopment peers;
	GridDevelopment developed;
	std::vector<Patch> patches;

	/* How a point finds its row (planRows): by its height, or, where the sections' heights do
	 * not rise steadily, by its foot on the profile (lookup, rowArc). */
	bool flatRows = false; // the sections' heights do not rise steadily (axis guide)
	bool profileRows = false; // ... so the paper's method takes rows by the profile's arc
	bool needLookup
	    = false; // the profile lookup is built (profile rows or a base on the profile)
	ProfileLookup lookup;
	std::vector<double> rowArc;

	/* The relief's smooth surface (planRelief): with the straight axis and rows by height, the
	 * smooth profile r0(z) (Unfolder's prepareSmoothProfile); else the control grid's relief
	 * table (grid.reliefTable, grid.rowPos). */
	bool thetaIsAngle = false; // a point's angle in the sections' frame is its cached angle
	bool useProfile = false; // the relief is measured from the smooth profile
	bool reliefFromProfile = false; // the meridian guide: the relief is r - r0(z) along the profile's normal
};

/* The stages that read the plan alone (the others read the cloud too: Unfolder::Impl). */

/* The plan's fields that come from the options: rows, columns, the dial, the guide, the method. */
void startPlan(UnfoldPlan &plan, const UnfoldOptions &options);

/* The sections along the guide (the centre line with GuideMode::Centerline) and each row's
 * meridian point from the profile, the base and the split; whether the rows follow the heights. */
void planSections(UnfoldPlan &plan, const GuideCurve &guide);

/* The developed control points, the analytic peers and the patches, from the control grid. */
void planDevelopment(UnfoldPlan &plan);

/* How a point finds its row: rows by the profile's arc where the sections' heights do not rise
 * steadily (the paper's method), and the profile lookup where it or the base's parts need it. */
void planRows(UnfoldPlan &plan);

} // namespace relicscan::unfold
