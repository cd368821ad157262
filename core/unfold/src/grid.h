#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "relicscan/unfold/section_fit.h"
#include "projection.h"

namespace relicscan::unfold {

struct ControlGridOptions {
	int rows = 20, cols = 36;
	int fourierOrder = 4;          // the section fits' order (the relief table's harmonics)
	bool axisGuide = true;         // the sections are the planes z = origin.z across the straight axis
	/* P_i0 takes its section fit's radius at the meridian like every other column (the axis
	 * with rows by height; not on flat rows nor on row keepRow, a base's corner). */
	bool meridianFromFit = false;
	int keepRow = -1;
	/* With a base developed along the meridian: its rows (0..nBase - 1) are flat, row nBase is
	 * the wall's foot. */
	int nBase = 0;
	/* The sections' heights do not rise steadily (the axis guide split along a flat profile,
	 * sectionsRiseSteadily): each row's flatness is measured from the profile. */
	bool flatRows = false;
};

/* What the control grid is made of (aligned frame): the sections, each row's meridian point and
 * the dense meridian (for how flat the profile runs at each row), and the section fits. */
struct ControlGridInput {
	const Sections *sections = nullptr;        // rows + 1
	std::span<const Eigen::Vector3d> meridianPoints; // rows + 1: P_i0
	std::span<const Eigen::Vector3d> meridian;       // the dense profile at the dial's angle
	/* The fit of section i and the section's offset from the fit's plane (called on all cores). */
	std::function<SectionFitResult(int i, double &offset)> fitSection;
};

struct ControlGrid {
	/* (rows + 1) x (cols + 1) control points, row-major (column cols repeats column 0): P_i0 on
	 * the meridian, P_ij at angle meridianAngle_i + 2 pi j / cols at the section fit's radius. */
	std::vector<Eigen::Vector3d> P;
	std::vector<double> flatness;   // per row: 0 on a wall along the guide, 1 across it (a base)
	std::vector<SectionFitResult> fits;
	std::vector<double> fitOffsets;
	/* The smooth surface of the relief: per row the radius at kReliefAngles + 1 angles from the
	 * row's meridian, and each row's position along the guide. */
	std::vector<float> reliefTable;
	std::vector<double> rowPos;
};

/* The control grid (paper 3.3) from the sections' robust fits. */
ControlGrid buildControlGrid(const ControlGridInput &input, const ControlGridOptions &options);

} // namespace relicscan::unfold
