#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "ends.h"

using namespace relicscan::unfold;

namespace
{

/* Points in cylindrical coordinates with what they are: walls r = const over a range of heights
 * and flat discs at given heights out to given radii, at the density of the spacing (one point
 * per spacing^2), with Gaussian noise along each surface's normal. */
struct Scene {
	double spacing = 0.4, R = 43.0;
	std::vector<float> r, theta, z;
	std::vector<int> disc; // -1 a wall, else the disc's index
	std::mt19937 rng {7};

	void add(double rr, double zz, int d)
	{
		std::uniform_real_distribution<double> angle(-M_PI, M_PI);
		r.push_back(static_cast<float>(rr));
		theta.push_back(static_cast<float>(angle(rng)));
		z.push_back(static_cast<float>(zz));
		disc.push_back(d);
	}
	void wall(double radius, double z0, double z1, double noise = 0.0)
	{
		std::uniform_real_distribution<double> uni(0.0, 1.0);
		std::normal_distribution<double> g(0.0, noise > 0 ? noise : 1.0);
		const size_t count
		    = static_cast<size_t>(2.0 * M_PI * radius * (z1 - z0) / (spacing * spacing));
		for (size_t k = 0; k < count; k++)
			add(radius + (noise > 0 ? g(rng) : 0.0), z0 + (z1 - z0) * uni(rng), -1);
	}
	void discAt(double height, double radius, int index, double noise = 0.0)
	{
		std::uniform_real_distribution<double> uni(0.0, 1.0);
		std::normal_distribution<double> g(0.0, noise > 0 ? noise : 1.0);
		const size_t count
		    = static_cast<size_t>(M_PI * radius * radius / (spacing * spacing));
		for (size_t k = 0; k < count; k++)
			add(radius * std::sqrt(uni(rng)), height + (noise > 0 ? g(rng) : 0.0),
			    index);
	}
	EndsResult find(std::span<const uint8_t> skip = {}) const
	{
		EndsOptions o;
		o.spacingMm = spacing;
		return findInteriorEnds(r, theta, z, skip, o);
	}
};

} // namespace

TEST(InteriorEnds, ACansRecessedBaseAndLidAreTwoDiscsMeetingTheWall)
{
	/* A can 86 mm across and 33 mm tall, its base and lid 3 mm inside the wall's ends: both
	 * levels to 1e-4 mm, every disc point on its disc, and no wall point farther than a quarter
	 * spacing (the corner's margin) from a disc's height taken. */
	Scene s;
	s.wall(43.0, 0.0, 33.0);
	s.discAt(3.0, 43.0, 0);
	s.discAt(30.0, 43.0, 1);
	const EndsResult e = s.find();
	ASSERT_EQ(e.levels.size(), 2u);
	EXPECT_NEAR(e.levels[0].z, 3.0, 1e-4);
	EXPECT_NEAR(e.levels[1].z, 30.0, 1e-4);
	EXPECT_NEAR(e.levels[0].radiusMm, 43.0 - 2.0, 0.05)
	    << "its rim clearly inside: 2 mm inside the wall";
	EXPECT_TRUE(e.levels[0].reachesWall);
	EXPECT_TRUE(e.levels[1].reachesWall);
	size_t missed = 0, wrongDisc = 0, wallTaken = 0, wallFar = 0;
	for (size_t k = 0; k < s.r.size(); k++) {
		if (s.disc[k] >= 0) {
			missed += e.level[k] == 0;
			wrongDisc += e.level[k] != 0 && e.level[k] != s.disc[k] + 1;
		} else if (e.level[k] != 0) {
			wallTaken++;
			const double dz = std::min(std::abs(s.z[k] - 3.0), std::abs(s.z[k] - 30.0));
			wallFar += dz > 0.25 * s.spacing + 1e-6;
		}
	}
	EXPECT_EQ(missed, 0u);
	EXPECT_EQ(wrongDisc, 0u);
	EXPECT_EQ(wallFar, 0u) << "of " << wallTaken << " wall points taken";
	EXPECT_EQ(e.levels[0].points + e.levels[1].points,
	    static_cast<size_t>(
		std::count_if(e.level.begin(), e.level.end(), [](uint8_t l) { return l != 0; })));
}

TEST(InteriorEnds, NoisyDiscsKeepTheirPointsAndTheirHeight)
{
	/* The same can with 0.15 mm of noise on every surface: the levels within 0.01 mm, at least
	 * 99.9 % of each disc's points on it (3.5 robust sigmas) but for those within 0.6 mm (4
	 * sigmas) of the wall, where noise makes the corner ambiguous, and no wall point more than
	 * 0.6 mm from a disc's height taken. */
	Scene s;
	s.wall(43.0, 0.0, 33.0, 0.15);
	s.discAt(3.0, 43.0, 0, 0.15);
	s.discAt(30.0, 43.0, 1, 0.15);
	const EndsResult e = s.find();
	ASSERT_EQ(e.levels.size(), 2u);
	EXPECT_NEAR(e.levels[0].z, 3.0, 0.01);
	EXPECT_NEAR(e.levels[1].z, 30.0, 0.01);
	size_t disc = 0, missed = 0, wallFar = 0;
	for (size_t k = 0; k < s.r.size(); k++) {
		if (s.disc[k] >= 0) {
			if (s.r[k] > s.R - 0.6)
				continue;
			disc++;
			missed += e.level[k] != static_cast<uint8_t>(s.disc[k] + 1);
		} else if (e.level[k] != 0) {
			wallFar += std::min(std::abs(s.z[k] - 3.0), std::abs(s.z[k] - 30.0)) > 0.6;
		}
	}
	EXPECT_LT(static_cast<double>(missed), 1e-3 * disc) << missed << " of " << disc;
	EXPECT_EQ(wallFar, 0u);
}

TEST(InteriorEnds, AnInnerFloorInsideTheWallLeavesTheWallAtItsHeight)
{
	/* A floor of radius 25 mm at z = 5 seen over the rim of a wall of radius 43: found, all its
	 * points taken, and none of the wall's (its rim is 18 mm inside the wall). */
	Scene s;
	s.wall(43.0, 0.0, 40.0);
	s.discAt(5.0, 25.0, 0);
	const EndsResult e = s.find();
	ASSERT_EQ(e.levels.size(), 1u);
	EXPECT_NEAR(e.levels[0].z, 5.0, 1e-4);
	EXPECT_NEAR(e.levels[0].radiusMm, 25.0, 0.1);
	EXPECT_FALSE(e.levels[0].reachesWall);
	size_t missed = 0, wallTaken = 0;
	for (size_t k = 0; k < s.r.size(); k++) {
		if (s.disc[k] >= 0)
			missed += e.level[k] == 0;
		else
			wallTaken += e.level[k] != 0;
	}
	EXPECT_EQ(missed, 0u);
	EXPECT_EQ(wallTaken, 0u);
}

TEST(InteriorEnds, AnInnerWallIsNotAnEndButATenthOfALidIs)
{
	/* An inner wall 4 mm inside (a vessel scanned inside and out) spreads over every height: no
	 * level. Of a lid only one point in ten seen (a sector of it scanned, at the count's share
	 * of a tenth): still a level, with every one of its points. */
	Scene s;
	s.wall(43.0, 0.0, 60.0);
	s.wall(39.0, 2.0, 60.0);
	EXPECT_TRUE(s.find().levels.empty());
	Scene q;
	q.wall(43.0, 0.0, 33.0);
	q.discAt(30.0, 43.0, 0);
	std::vector<float> r, theta, z;
	std::vector<int> disc;
	for (size_t k = 0; k < q.r.size(); k++)
		if (q.disc[k] < 0 || (k % 10) == 0) {
			r.push_back(q.r[k]);
			theta.push_back(q.theta[k]);
			z.push_back(q.z[k]);
			disc.push_back(q.disc[k]);
		}
	EndsOptions o;
	o.spacingMm = q.spacing;
	const EndsResult e = findInteriorEnds(r, theta, z, {}, o);
	ASSERT_EQ(e.levels.size(), 1u);
	EXPECT_NEAR(e.levels[0].z, 30.0, 1e-4);
	size_t missed = 0;
	for (size_t k = 0; k < r.size(); k++)
		missed += disc[k] >= 0 && e.level[k] == 0;
	EXPECT_EQ(missed, 0u);
}

TEST(InteriorEnds, SkippedPointsAreNeitherFoundNorTaken)
{
	/* The lid's points skipped (an appendage, a base found on the profile): only the base is a
	 * level, and no skipped point is given one. */
	Scene s;
	s.wall(43.0, 0.0, 33.0);
	s.discAt(3.0, 43.0, 0);
	s.discAt(30.0, 43.0, 1);
	std::vector<uint8_t> skip(s.r.size());
	for (size_t k = 0; k < s.r.size(); k++)
		skip[k] = s.disc[k] == 1;
	const EndsResult e = s.find(skip);
	ASSERT_EQ(e.levels.size(), 1u);
	EXPECT_NEAR(e.levels[0].z, 3.0, 1e-4);
	size_t skippedTaken = 0;
	for (size_t k = 0; k < s.r.size(); k++)
		skippedTaken += skip[k] && e.level[k] != 0;
	EXPECT_EQ(skippedTaken, 0u);
}

TEST(InteriorEnds, ABaseUnderTheWallAStepAndAFlushLidAreTheProfilesOwn)
{
	/* Flat discs that are the outer profile, not inside the wall: a base at the wall's foot and
	 * a lid flush with its top (no wall beyond them), and a step of the profile at z = 20 from
	 * a body of radius 43 to a neck of 30 (outside the neck's wall): no level. */
	Scene s;
	s.wall(43.0, 0.0, 20.0);
	s.wall(30.0, 20.0, 40.0);
	s.discAt(0.0, 43.0, 0);
	s.discAt(40.0, 30.0, 1);
	for (size_t k = 0,
		    m
	     = static_cast<size_t>(M_PI * (43.0 * 43.0 - 30.0 * 30.0) / (s.spacing * s.spacing));
	     k < m; k++)
		s.add(
		    std::sqrt(30.0 * 30.0 + (43.0 * 43.0 - 30.0 * 30.0) * (k + 0.5) / m), 20.0, 2);
	EXPECT_TRUE(s.find().levels.empty());
}
