#include <cmath>

#include <gtest/gtest.h>

#include "meridian_polyline.h"
#include "parts.h"

using namespace relicscan::unfold;

namespace
{

/* Points in cylindrical coordinates (angle 0.3 rad each), with their flags. */
struct Cloud {
	CylindricalCloud c;
	void add(float r, float z, uint8_t flag)
	{
		const float th = 0.3f;
		c.x.push_back(r * std::cos(th));
		c.y.push_back(r * std::sin(th));
		c.r.push_back(r);
		c.theta.push_back(th);
		c.z.push_back(z);
		c.appendage.push_back(flag);
		c.zMin = std::min(c.zMin, static_cast<double>(z));
		c.zMax = std::max(c.zMax, static_cast<double>(z));
	}
};

} // namespace

TEST(Parts, AppendagesAndTheEndsInsideTheWallTheLowestTheBase)
{
	/* A can 0..33 mm with ends at 3 and 30 mm: the lower end in the lower half is the base
	 * (part 1, relief its height below it), the lid part 3 (relief its height above it), an
	 * appendage part 2, the wall 0 and its relief untouched; the base seen from below at the
	 * dial's 90 degrees: x = y, y = -x. */
	Cloud k;
	k.add(43.0f, 0.0f, 0);
	k.add(43.0f, 33.0f, 0);
	k.add(20.0f, 2.9f, 2);
	k.add(10.0f, 30.05f, 3);
	k.add(50.0f, 15.0f, 1);
	std::vector<EndLevel> ends(2);
	ends[0].z = 3.0;
	ends[1].z = 30.0;
	std::vector<float> relief = {0.01f, -0.02f, -23.0f, -33.0f, 7.0f};
	PartsOptions o;
	o.angleRad = M_PI / 2;
	const Parts p = assignParts(k.c, ends, relief, o);
	EXPECT_EQ(p.part, (std::vector<uint8_t> {0, 0, 1, 3, 2}));
	EXPECT_EQ(p.appendagePoints, 1u);
	EXPECT_EQ(p.basePoints, 1u);
	EXPECT_EQ(p.endPoints, 1u);
	ASSERT_EQ(p.endLevelsMm.size(), 1u);
	EXPECT_DOUBLE_EQ(p.endLevelsMm[0], 30.0);
	EXPECT_NEAR(relief[2], 0.1, 1e-5);
	EXPECT_NEAR(relief[3], 0.05, 1e-5);
	EXPECT_FLOAT_EQ(relief[0], 0.01f);
	ASSERT_EQ(p.baseIndex, (std::vector<uint32_t> {2}));
	EXPECT_NEAR(p.baseX[0], k.c.y[2], 1e-5);
	EXPECT_NEAR(p.baseY[0], -k.c.x[2], 1e-5);
}

TEST(Parts, ABaseOnTheProfileIsItsSideOfTheCornersBisector)
{
	/* The profile: a base from the axis to the corner (40, 0), then the wall up to (40, 60).
	 * Points on the base (z = -0.1, 0.1 below and above it) are the base, with relief their
	 * height below the profile; points on the wall from 0.5 mm up are not; a point at the
	 * corner within a quarter spacing (0.1 mm) of it is the base's. */
	MeridianPolyline m;
	for (int k = 0; k <= 400; k++)
		m.p.emplace_back(0.1 * k, 0.0, 0.0);
	for (int k = 1; k <= 600; k++)
		m.p.emplace_back(40.0, 0.0, 0.1 * k);
	m.arc.assign(m.p.size(), 0.0);
	for (size_t k = 1; k < m.p.size(); k++)
		m.arc[k] = m.arc[k - 1] + (m.p[k] - m.p[k - 1]).norm();
	ProfileLookup lookup;
	lookup.build(m.p, m.arc, 6.0);
	Cloud k;
	k.add(10.0f, -0.1f, 0);
	k.add(30.0f, 0.1f, 0);
	k.add(39.95f, 0.05f, 0);
	k.add(40.0f, 0.5f, 0);
	k.add(40.0f, 20.0f, 0);
	std::vector<float> relief(5, 0.0f);
	PartsOptions o;
	o.spacingMm = 0.4;
	o.baseOnProfile = true;
	o.lookup = &lookup;
	o.zTop = 3.0;
	o.wallStartArc = 40.0;
	o.haveCorner = true;
	o.cornerRZ = {40.0, 0.0};
	const Parts p = assignParts(k.c, {}, relief, o);
	EXPECT_EQ(p.part, (std::vector<uint8_t> {1, 1, 1, 0, 0}));
	EXPECT_NEAR(relief[0], 0.1, 1e-5);
	EXPECT_NEAR(relief[1], -0.1, 1e-5);
	EXPECT_EQ(p.basePoints, 3u);
	EXPECT_EQ(p.baseIndex.size(), 3u);
}
