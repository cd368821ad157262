/* relicscan_write_cases DIR: writes the synthetic relics that the unfolding's output checks use
 * (byte-for-byte comparisons of `relicscan unfold` between two builds, and the figures of
 * docs/performance.md's evidence section) as PLY files into DIR: a plain based jar, a plain
 * cylinder on a base, a plate, a cup with a base and two handles, a vase with an applied boss. */
#include <cmath>
#include <cstdio>
#include <string>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/cloud/synthetic_relic.h"

using namespace relicscan;

namespace {

double vaseRadius(double z)
{
	return 45.0 + 12.0 * std::sin(z / 120.0 * M_PI) - 6.0 * std::exp(-std::pow((z - 95.0) / 12.0, 2));
}

bool write(const std::string &dir, const char *name, const cloud::SyntheticRelic &relic)
{
	const std::string path = dir + "/" + name;
	if (Status s = cloud::writePly(path, relic.cloud); !s.ok()) {
		std::fprintf(stderr, "relicscan_write_cases: %s: %s\n", path.c_str(), s.message().c_str());
		return false;
	}
	std::printf("%s (%zu points)\n", path.c_str(), relic.cloud.size());
	return true;
}

} // namespace

int main(int argc, char **argv)
{
	if (argc != 2) {
		std::fprintf(stderr, "usage: relicscan_write_cases DIR\n");
		return 2;
	}
	const std::string dir = argv[1];
	bool ok = true;
	ok &= write(dir, "based_jar.ply",
		    cloud::makeRelic({.radius = [](double z) { return 50.0 + 8.0 * std::sin(z / 140.0 * M_PI); },
				      .heightMm = 140.0,
				      .points = 300000,
				      .noiseMm = 0.02,
				      .seed = 7,
				      .baseRadiusMm = 50.0}));
	ok &= write(dir, "based_cylinder.ply",
		    cloud::makeRelic({.radius = [](double) { return 40.0; },
				      .heightMm = 90.0,
				      .points = 200000,
				      .noiseMm = 0.02,
				      .seed = 3,
				      .baseRadiusMm = 40.0}));
	const double slope = 80.0 / 15.0;
	ok &= write(dir, "plate.ply",
		    cloud::makeRelic({.radius = [slope](double z) { return 40.0 + slope * z; },
				      .heightMm = 15.0,
				      .points = 200000,
				      .baseRadiusMm = 40.0}));
	ok &= write(dir, "cup_handles.ply",
		    cloud::makeRelic({.radius = [](double) { return 40.0; },
				      .heightMm = 60.0,
				      .points = 150000,
				      .colour = true,
				      .baseRadiusMm = 40.0,
				      .handleAnglesDeg = {90.0, 270.0},
				      .handleSpanMm = 35.0,
				      .handleThicknessMm = 8.0}));
	/* A boss 6 mm high, 10 mm across, at 40 degrees, half-way up the vase. */
	auto boss = [](double theta, double z) {
		const double r = vaseRadius(60.0);
		const double dx = r * std::remainder(theta - 40.0 * M_PI / 180.0, 2.0 * M_PI), dz = z - 60.0;
		const double q = (dx * dx + dz * dz) / 25.0;
		return q < 1.0 ? 6.0 * std::sqrt(1.0 - q) : 0.0;
	};
	ok &= write(dir, "vase_boss.ply",
		    cloud::makeRelic({.radius = vaseRadius, .heightMm = 120.0, .points = 300000, .relief = boss,
				      .noiseMm = 0.02}));
	return ok ? 0 : 1;
}
