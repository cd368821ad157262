#include <cmath>
#include <functional>

#include <gtest/gtest.h>

#include "grid.h"
#include "sections.h"

using namespace relicscan::unfold;

namespace {

/* The control grid of a surface of revolution r(z) about Z with the straight axis: rows + 1
 * sections z_i = z0 + i h, the meridian at angle rho, each section fitted to samples of the
 * surface itself in a slab of half-width 3 mm about it (every 2 degrees, 13 offsets). */
struct Revolution {
	int rows, cols;
	double z0, h, rho;
	std::function<double(double)> radius;
	Sections sec;
	std::vector<Eigen::Vector3d> meridianPoints, meridian;

	ControlGrid build(bool meridianFromFit)
	{
		for (int i = 0; i <= rows; i++) {
			const double z = z0 + i * h;
			sec.origin.emplace_back(0.0, 0.0, z);
			sec.tangent.push_back(Eigen::Vector3d::UnitZ());
			sec.e1.push_back(Eigen::Vector3d::UnitX());
			sec.e2.push_back(Eigen::Vector3d::UnitY());
			sec.meridianAngle.push_back(rho);
			meridianPoints.emplace_back(radius(z) * std::cos(rho), radius(z) * std::sin(rho), z);
		}
		for (int k = 0; k <= 400; k++) {
			const double z = z0 - h + (rows + 2) * h * k / 400.0;
			meridian.emplace_back(radius(z) * std::cos(rho), radius(z) * std::sin(rho), z);
		}
		ControlGridInput in;
		in.sections = &sec;
		in.meridianPoints = meridianPoints;
		in.meridian = meridian;
		in.fitSection = [this](int i, double &offset) {
			std::vector<SectionSample> samples;
			for (int a = 0; a < 180; a++)
				for (int s = -6; s <= 6; s++) {
					const double off = 0.5 * s;
					samples.push_back({static_cast<float>(-M_PI + 2.0 * M_PI * a / 180.0), static_cast<float>(off),
							   static_cast<float>(radius(sec.origin[i].z() + off))});
				}
			offset = 0.0;
			return fitSection(samples);
		};
		ControlGridOptions o;
		o.rows = rows;
		o.cols = cols;
		o.meridianFromFit = meridianFromFit;
		return buildControlGrid(in, o);
	}
};

} // namespace

TEST(Grid, CylinderControlPointsLieOnTheCylinderAtEqualAngles)
{
	/* R = 50 mm, z 10..90 in 8 rows, 24 columns, the meridian at 30 degrees: P_ij is at
	 * (R cos a_j, R sin a_j, z_i), a_j = 30 deg + 2 pi j / 24, column 24 repeats column 0; the
	 * relief's table holds R at every angle; rows are 10 mm apart along the guide. */
	Revolution cyl{8, 24, 10.0, 10.0, M_PI / 6, [](double) { return 50.0; }, {}, {}, {}};
	const ControlGrid g = cyl.build(true);
	ASSERT_EQ(g.P.size(), 9u * 25u);
	for (int i = 0; i <= 8; i++)
		for (int j = 0; j <= 24; j++) {
			const double a = M_PI / 6 + 2.0 * M_PI * (j % 24) / 24;
			const Eigen::Vector3d truth(50.0 * std::cos(a), 50.0 * std::sin(a), 10.0 + 10.0 * i);
			EXPECT_LT((g.P[i * 25 + j] - truth).norm(), 1e-4) << i << " " << j; // mm (float samples)
		}
	for (int i = 0; i <= 8; i++) {
		EXPECT_DOUBLE_EQ(g.flatness[i], 0.0);
		EXPECT_NEAR(g.rowPos[i], 10.0 * i, 1e-12);
		for (int k = 0; k <= kReliefAngles; k += 97)
			EXPECT_NEAR(g.reliefTable[i * (kReliefAngles + 1) + k], 50.0, 1e-4);
	}
}

TEST(Grid, ConeControlPointsLieOnTheConeAtTheirSectionsHeight)
{
	/* r = 55 - 0.25 z, z 0..120 in 6 rows, 16 columns: P_ij at radius r(z_i), even with P_i0
	 * taken from the meridian point (not the fit) and the fit's own slope across the slab. */
	auto r = [](double z) { return 55.0 - 0.25 * z; };
	for (bool fromFit : {true, false}) {
		Revolution cone{6, 16, 0.0, 20.0, 0.0, r, {}, {}, {}};
		const ControlGrid g = cone.build(fromFit);
		for (int i = 0; i <= 6; i++)
			for (int j = 0; j <= 16; j++) {
				const double a = 2.0 * M_PI * (j % 16) / 16, z = 20.0 * i;
				const Eigen::Vector3d truth(r(z) * std::cos(a), r(z) * std::sin(a), z);
				EXPECT_LT((g.P[i * 17 + j] - truth).norm(), 1e-4) << fromFit << " " << i << " " << j;
			}
		for (int i = 0; i <= 6; i++)
			EXPECT_NEAR(g.reliefTable[i * (kReliefAngles + 1) + 300], r(20.0 * i), 1e-4);
	}
}

TEST(Grid, FlatRowsAcrossABaseTakeTheirMeridianPointsRadius)
{
	/* Rows across a flat base (split along the meridian): every section is the plane z = 0, the
	 * meridian runs out along +X, row i's meridian point at r_i = 10 i mm. The slab's fit is the
	 * wall's circle (R = 50 mm, the base's points inside it), which says nothing of r_i: a flat
	 * row's control points lie on the circle through its meridian point (flatness 1). */
	const int rows = 4, cols = 12;
	Sections sec;
	std::vector<Eigen::Vector3d> meridianPoints, meridian;
	for (int i = 0; i <= rows; i++) {
		sec.origin.emplace_back(0.0, 0.0, 0.0);
		sec.tangent.push_back(Eigen::Vector3d::UnitZ());
		sec.e1.push_back(Eigen::Vector3d::UnitX());
		sec.e2.push_back(Eigen::Vector3d::UnitY());
		sec.meridianAngle.push_back(0.0);
		meridianPoints.emplace_back(10.0 * i, 0.0, 0.0);
	}
	for (int k = 0; k <= 400; k++)
		meridian.emplace_back(50.0 * k / 400.0, 0.0, 0.0);
	ControlGridInput in;
	in.sections = &sec;
	in.meridianPoints = meridianPoints;
	in.meridian = meridian;
	in.fitSection = [](int, double &offset) {
		std::vector<SectionSample> samples;
		for (int a = 0; a < 180; a++) {
			const float angle = static_cast<float>(-M_PI + 2.0 * M_PI * a / 180.0);
			for (int s = -6; s <= 6; s++)
				samples.push_back({angle, static_cast<float>(0.5 * s), 50.0f}); // the wall
			for (int r = 5; r < 48; r += 3)
				samples.push_back({angle, 0.0f, static_cast<float>(r)}); // the base
		}
		offset = 0.0;
		return fitSection(samples);
	};
	ControlGridOptions o;
	o.rows = rows;
	o.cols = cols;
	o.flatRows = !sectionsRiseSteadily(sec, rows); // all at z = 0: the plan decides flat rows
	ASSERT_TRUE(o.flatRows);
	const ControlGrid g = buildControlGrid(in, o);
	for (int i = 0; i <= rows; i++) {
		EXPECT_NEAR(g.flatness[i], 1.0, 1e-12);
		ASSERT_TRUE(g.fits[i].ok); // the fit's circle, rescaled to r_i (not the fallback circle)
		EXPECT_NEAR(g.fits[i].radiusAt(0.0), 50.0, 0.5);
		for (int j = 0; j <= cols; j++) {
			const double a = 2.0 * M_PI * (j % cols) / cols;
			const Eigen::Vector3d truth(10.0 * i * std::cos(a), 10.0 * i * std::sin(a), 0.0);
			EXPECT_LT((g.P[i * (cols + 1) + j] - truth).norm(), 1e-4) << i << " " << j;
		}
	}
}
