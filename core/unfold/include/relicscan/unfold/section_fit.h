#pragma once

#include <vector>

#include <Eigen/Core>

namespace relicscan::unfold {

/* One sample of a slab of points around a cross-section, in the section's frame. */
struct SectionSample {
	float angle;  // radians, in the section's reference frame
	float offset; // signed distance from the section plane (mm)
	float radius; // distance from the guide (mm)
};

struct SectionFitOptions {
	int fourierOrder = 4;     // highest harmonic of the radius as a function of the angle
	double wallGapMm = 2.0;   // points farther inside the outer envelope are an inner wall
	size_t maxSamples = 2500; // the fit uses at most this many (evenly strided)
};

/* cos ka and sin ka (k = 1..order) at a list of angles, as SectionFitResult::radiusAt computes
 * them: sections evaluated at the same angles (a table around each row) share them. */
struct AngleHarmonics {
	int order = 0;
	std::vector<double> angles;
	std::vector<double> cs; // per angle: cos a, sin a, cos 2a, sin 2a, ... up to order

	void build(const std::vector<double> &anglesRad, int maxOrder);
};

/* The radius of a cross-section as a smooth function of the angle:
 * r(a, s) = a0 + sum_k (a_k cos ka + b_k sin ka) + g1 s + g2 s^2, fitted with Huber weights to the
 * outer wall of the slab; angles without data fall back to the fitted circle (a0). */
struct SectionFitResult {
	bool ok = false;
	int order = 0;
	Eigen::VectorXd coefficients; // a0, a1, b1, ..., aK, bK, g1, g2
	double circleRadius = 0.0;
	double circleSlope = 0.0; // d radius / d offset of the circle
	double scatterMm = 0.0;
	std::vector<uint8_t> covered; // 72 angular bins (5 degrees) holding data
	size_t samplesUsed = 0;

	/* The radius at an angle, offset mm off the section plane (within the slab). */
	double radiusAt(double angleRad, double offsetMm = 0.0) const;
	/* The same at h.angles[k] (the fit's order at most h.order), without its sine and cosine. */
	double radiusAt(const AngleHarmonics &h, size_t k, double offsetMm = 0.0) const;
};

SectionFitResult fitSection(const std::vector<SectionSample> &samples, const SectionFitOptions &options = {});

} // namespace relicscan::unfold
