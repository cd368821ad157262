/* The merged colour of a station scan on the virtual rig is the surface's reflectance, not each
 * view's lighting (issue 23, item 2): a held-out scene, a plain-albedo amphora with two painted
 * bands, measured by the luminance of its plain zones in 2-degree sectors. */
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/sim/relic_surface.h"
#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/calibration.h"
#include "relicscan/unfold/png_writer.h"
#include "scan_job.h"
#include "test_data.h"

using namespace relicscan;

namespace
{

/* The amphora: foot, egg-shaped body, shoulder, neck and lip (z, radius in mm), its albedo a
 * uniform terracotta outside a red band on the body and a black one on the shoulder. */
constexpr double kZMax = 112.0;
const char *kProfile
    = "[[0.0, 16.0], [5.0, 21.0], [34.0, 43.0], [58.0, 46.0], [80.0, 37.0], [96.0, 23.0], "
      "[104.0, 18.0], [112.0, 20.0]]";
const double kTerracotta[3] = {0.70, 0.50, 0.36};

/* Plain zones: the body below the red band and between the bands, 3 mm clear of each band and
 * clear of the foot. */
bool inPlainZone(double z)
{
	return (z > 10.0 && z < 44.0) || (z > 57.0 && z < 81.0);
}

std::filesystem::path writeAmphora(const std::filesystem::path &dir, int views)
{
	const int w = 8, h = 448; // rows from the top (z = kZMax) to the foot
	unfold::Image albedo = unfold::makeImage(w, h, 3, 8);
	for (int r = 0; r < h; ++r) {
		const double z = kZMax * (1.0 - double(r) / (h - 1));
		double a[3] = {kTerracotta[0], kTerracotta[1], kTerracotta[2]};
		if (z > 47.0 && z < 54.0)
			a[0] = 0.55, a[1] = 0.18, a[2] = 0.12;
		if (z > 84.0 && z < 89.0)
			a[0] = a[1] = a[2] = 0.08;
		for (int c = 0; c < w; ++c)
			for (int k = 0; k < 3; ++k)
				albedo.data[(static_cast<size_t>(r) * w + c) * 3 + k]
				    = static_cast<uint8_t>(std::lround(255 * a[k]));
	}
	EXPECT_TRUE(unfold::writePng(dir / "amphora_albedo.png", albedo, 72.0).ok());
	const auto p = dir / "amphora.toml";
	std::ofstream(p) << "[relic]\nprofile = " << kProfile
			 << "\nrelief_depth_mm = 0.0\nalbedo = \"amphora_albedo.png\"\n"
			 << "[rig]\npreset = \"small\"\n[scan]\nviews = " << views << "\n";
	return p;
}

struct SectorVariation {
	double peakToPeak = 0.0; // (max - min) / mean of the sector means
	double sd = 0.0; // their standard deviation / mean
	int sectors = 0;
	size_t points = 0;
};

/* The luminance of the plain zones' points on the side wall, averaged in 2-degree sectors. */
SectorVariation sectorVariation(const cloud::PointCloud &c, const sim::RelicSurface &relic)
{
	constexpr int kSectors = 180;
	std::vector<double> sum(kSectors, 0.0);
	std::vector<size_t> n(kSectors, 0);
	SectorVariation v;
	for (size_t i = 0; i < c.size(); ++i) {
		const Eigen::Vector3f &p = c.points[i];
		if (!inPlainZone(p.z()) || std::fabs(relic.sideDistance(p.cast<double>())) > 0.5)
			continue;
		double th = std::atan2(p.y(), p.x());
		if (th < 0)
			th += 2 * M_PI;
		const int s = std::min(kSectors - 1, static_cast<int>(th / (2 * M_PI) * kSectors));
		const cloud::Rgb &rgb = c.colors[i];
		sum[s] += 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2];
		++n[s];
		++v.points;
	}
	std::vector<double> means;
	for (int s = 0; s < kSectors; ++s)
		if (n[s] >= 20)
			means.push_back(sum[s] / n[s]);
	v.sectors = static_cast<int>(means.size());
	if (means.empty())
		return v;
	double m = 0.0, ss = 0.0;
	for (double x : means)
		m += x;
	m /= means.size();
	for (double x : means)
		ss += (x - m) * (x - m);
	const auto [lo, hi] = std::minmax_element(means.begin(), means.end());
	v.peakToPeak = (*hi - *lo) / m;
	v.sd = std::sqrt(ss / means.size()) / m;
	return v;
}

} // namespace

TEST(Colour, TheAmphorasPlainZonesShowNoViewSeams)
{
	constexpr int kViews
	    = 12; // 8 leaves 2-degree sectors noisy at 0.5 % (0.61 % p-p, 0.08 % sd)
	test::TempDir tmp;
	const auto scene = writeAmphora(tmp.path(), kViews);
	const sim::SceneResult loaded = sim::loadScene(scene);
	ASSERT_TRUE(loaded.status.ok()) << loaded.status.message();
	const sim::VirtualRig rig(loaded.scene);
	const auto calibPath = tmp.path() / "true.yml";
	ASSERT_TRUE(sl::writeCalibration(calibPath, rig.trueCalibration()).ok());
	SectorVariation v[2];
	for (int reflectance = 0; reflectance < 2; ++reflectance) {
		station::SimScanOptions o;
		o.scene = scene;
		o.calibration = calibPath;
		o.outDir = tmp.path() / "scans";
		o.scanId = reflectance ? "reflectance" : "white";
		o.unfold = false;
		o.views = kViews;
		o.reflectance = reflectance;
		const auto r = station::runSimScan(o);
		ASSERT_TRUE(r.status.ok()) << r.status.message();
		const auto cloud = cloud::readCloud(r.scanDir / "cloud.ply");
		ASSERT_TRUE(cloud.status.ok());
		ASSERT_TRUE(cloud.cloud.hasColors());
		v[reflectance] = sectorVariation(cloud.cloud, rig.relic());
		std::printf("%s: triangulate (with the reflectance) %.0f ms over %d views\n", o.scanId.c_str(),
			    r.manifest["timings_ms"]["triangulate"].get<double>(), kViews);
		std::printf(
		    "%s: %d sectors of 2 deg, %zu points: luminance p-p %.2f %%, sd %.2f %%\n",
		    reflectance ? "reflectance" : "white frame", v[reflectance].sectors,
		    v[reflectance].points, 100 * v[reflectance].peakToPeak,
		    100 * v[reflectance].sd);
	}
	ASSERT_GE(v[1].sectors, 170);
	/* The white frame's colour is each view's lighting: 7.2 % here (2.65 % with 24 views). */
	EXPECT_GT(v[0].peakToPeak, 0.02);
	/* The reflectance: the target, with the default capture (exposure metered, HDR auto:
	 * 0.29 % here; 1.33 % when the metering read the grey and the fusion took clipped red). */
	EXPECT_LE(v[1].peakToPeak, 0.005);
	EXPECT_LE(v[1].sd, 0.002);
}
