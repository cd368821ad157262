#include "grid.h"

#include <algorithm>
#include <cmath>

#include <opencv2/core/utility.hpp>

namespace relicscan::unfold {

namespace {

constexpr double kTwoPi = 2.0 * M_PI;

} // namespace

ControlGrid buildControlGrid(const ControlGridInput &input, const ControlGridOptions &options)
{
	ControlGrid out;
	const int rows = options.rows, cols = options.cols, stride = cols + 1;
	const bool axisGuide = options.axisGuide;
	const int nBase = options.nBase;
	const Sections &sec = *input.sections;
	const std::span<const Eigen::Vector3d> meridianPoint = input.meridianPoints, mline = input.meridian;
	std::vector<Eigen::Vector3d> &P = out.P;
	P.resize((rows + 1) * stride);
	/* Where the profile runs flat (a base, a shoulder, a bowl's floor) a section's slab holds a
	 * range of radii and its fit says little about P_i0's radius: there the row takes P_i0's
	 * radius, shaped by the fit (r_i0 fit(a) / fit(a_0)), blended by the square of the profile's
	 * cosine to the axis (0 on a vertical wall, 1 on a flat base). */
	std::vector<double> &flatness = out.flatness;
	flatness.assign(rows + 1, 0.0);
	const bool flatRows = options.flatRows;
	for (int i = 0; i <= rows && flatRows; i++) {
		size_t k = 0;
		double bestDist = 1e300;
		for (size_t q = 0; q < mline.size(); q++) {
			const double d = (mline[q] - meridianPoint[i]).squaredNorm();
			if (d < bestDist) {
				bestDist = d;
				k = q;
			}
		}
		const size_t a = k > 0 ? k - 1 : 0, b = std::min(mline.size() - 1, k + 1);
		const Eigen::Vector3d tan = mline[b] - mline[a];
		const double along = tan.dot(sec.tangent[i]);
		const double across = (tan - along * sec.tangent[i]).norm();
		const double len2 = along * along + across * across;
		flatness[i] = len2 > 0 ? across * across / len2 : 0.0;
		/* The base's rows are flat, the corner's is the wall's foot. */
		if (i < nBase)
			flatness[i] = 1.0;
		else if (i == nBase && nBase > 0)
			flatness[i] = 0.0;
	}
	std::vector<SectionFitResult> &fits = out.fits;
	fits.resize(rows + 1);
	std::vector<double> &fitOffsets = out.fitOffsets;
	fitOffsets.assign(rows + 1, 0.0);
	/* The smooth radius of section i at angle a (in its frame): the fit, or P_i0's radius on flat
	 * stretches (see above), or the circle through P_i0 where the fit has nothing. */
	auto radiusFor = [&](int i, double a) {
		const SectionFitResult &fit = fits[i];
		const double fallback = (meridianPoint[i] - sec.origin[i]).norm();
		double r = fit.ok ? fit.radiusAt(a, fitOffsets[i]) : fallback;
		if (!(r > 0.0) || !std::isfinite(r))
			r = fallback;
		if (flatness[i] > 0.0 && fit.ok) {
			const double r0 = fit.radiusAt(sec.meridianAngle[i], fitOffsets[i]);
			if (r0 > 0.0 && std::isfinite(r0))
				r += flatness[i] * (fallback * r / r0 - r);
		}
		return r;
	};
	/* The sections are independent: fitted on both cores. */
	cv::parallel_for_(cv::Range(0, rows + 1), [&](const cv::Range &range) {
	for (int i = range.start; i < range.end; i++) {
		double fitOffset = 0.0;
		fits[i] = input.fitSection(i, fitOffset);
		fitOffsets[i] = fitOffset;
		/* With the axis and rows by height, P_i0 takes the section fit's radius at the meridian
		 * like every other column (the meridian's spline, 5 mm knots, follows a decoration on
		 * it that its neighbours do not); the spline still gives the rows' heights. */
		Eigen::Vector3d p0 = meridianPoint[i];
		if (options.meridianFromFit && fits[i].ok && i != options.keepRow && flatness[i] == 0.0) {
			const double a = sec.meridianAngle[i], r = fits[i].radiusAt(a, fitOffset);
			if (r > 0.0 && std::isfinite(r))
				p0 = sec.origin[i] + r * (std::cos(a) * sec.e1[i] + std::sin(a) * sec.e2[i]);
		}
		P[i * stride] = p0;
		P[i * stride + cols] = p0;
		for (int j = 1; j < cols; j++) {
			const double a = sec.meridianAngle[i] + kTwoPi * j / cols;
			const double r = radiusFor(i, a);
			P[i * stride + j] = sec.origin[i] + r * (std::cos(a) * sec.e1[i] + std::sin(a) * sec.e2[i]);
		}
	}
	});
	/* The smooth surface for the relief: each section's radius tabulated around it (linear
	 * interpolation between 1024 angles is exact to 1e-5 of the radius for a Fourier fit of
	 * order 4), and each row's position along the guide. */
	std::vector<float> &reliefTable = out.reliefTable;
	reliefTable.resize(static_cast<size_t>(rows + 1) * (kReliefAngles + 1));
	/* With every row's meridian at the same angle (the axis guide), the table's angles are the
	 * same for all rows: their sines and cosines once (radiusFor's arithmetic otherwise). */
	bool sameAngles = true;
	for (int i = 1; i <= rows; i++)
		sameAngles = sameAngles && sec.meridianAngle[i] == sec.meridianAngle[0];
	AngleHarmonics harmonics;
	if (sameAngles) {
		std::vector<double> angles(kReliefAngles);
		for (int k = 0; k < kReliefAngles; k++)
			angles[k] = sec.meridianAngle[0] + kTwoPi * k / kReliefAngles;
		harmonics.build(angles, options.fourierOrder);
	}
	cv::parallel_for_(cv::Range(0, rows + 1), [&](const cv::Range &range) {
		for (int i = range.start; i < range.end; i++) {
			float *row = &reliefTable[static_cast<size_t>(i) * (kReliefAngles + 1)];
			const SectionFitResult &fit = fits[i];
			if (!sameAngles || !fit.ok) {
				for (int k = 0; k < kReliefAngles; k++)
					row[k] = static_cast<float>(radiusFor(i, sec.meridianAngle[i] + kTwoPi * k / kReliefAngles));
			} else {
				/* radiusFor(i, angles[k]), its fit at the meridian once. */
				const double fallback = (meridianPoint[i] - sec.origin[i]).norm();
				const double r0 = flatness[i] > 0.0 ? fit.radiusAt(sec.meridianAngle[i], fitOffsets[i]) : 0.0;
				for (int k = 0; k < kReliefAngles; k++) {
					double r = fit.radiusAt(harmonics, k, fitOffsets[i]);
					if (!(r > 0.0) || !std::isfinite(r))
						r = fallback;
					if (flatness[i] > 0.0 && r0 > 0.0 && std::isfinite(r0))
						r += flatness[i] * (fallback * r / r0 - r);
					row[k] = static_cast<float>(r);
				}
			}
			row[kReliefAngles] = row[0];
		}
	});
	std::vector<double> &rowPos = out.rowPos;
	rowPos.assign(rows + 1, 0.0);
	for (int i = 1; i <= rows; i++)
		rowPos[i] = rowPos[i - 1] + (axisGuide ? sec.origin[i].z() - sec.origin[i - 1].z()
						       : (sec.origin[i] - sec.origin[i - 1]).norm());
	return out;
}

} // namespace relicscan::unfold
