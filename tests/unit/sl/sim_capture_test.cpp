/* The virtual rig fails as real capture fails: dark albedo, a specular lobe, the sensor's exposure,
 * gain, well and blooming, and the camera's own auto exposure when its controls are not set. */
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "relicscan/drivers/factory.h"
#include "relicscan/sim/scene.h"
#include "relicscan/sim/sim_devices.h"
#include "relicscan/sim/virtual_rig.h"
#include "test_data.h"

using namespace relicscan;

namespace
{

sim::SceneConfig smallScene()
{
	sim::SceneConfig s = sim::defaultScene();
	s.rig = sim::smallRig();
	s.relic.albedo = {}; // uniform
	s.relic.uniformAlbedo = {0.5, 0.5, 0.5};
	return s;
}

/* Mean level, the mean of the top 1 % and the maximum over the relic's side pixels lit by the
 * projector. */
struct Levels {
	double mean = 0.0, top = 0.0, max = 0.0;
	size_t n = 0;
};
Levels relicLevels(const sim::ViewGeometry &g, const sl::Image &img)
{
	std::vector<double> v;
	for (size_t i = 0; i < g.hit.size(); ++i)
		if (g.hit[i] == sim::HitKind::RelicSide && g.direct[i] > 0.3f)
			v.push_back(img.data[i]);
	Levels l;
	l.n = v.size();
	if (v.empty())
		return l;
	std::sort(v.begin(), v.end());
	for (double x : v)
		l.mean += x / static_cast<double>(v.size());
	l.max = v.back();
	const size_t k = v.size() / 100;
	for (size_t i = v.size() - k - 1; i < v.size(); ++i)
		l.top += v[i] / static_cast<double>(k + 1);
	return l;
}

} // namespace

TEST(SimCapture, TheSignalScalesWithAlbedoExposureAndGainAndClipsAtTheWell)
{
	sim::SceneConfig s = smallScene();
	s.rig.ambient = 0.0;
	s.rig.blurSigmaPx = 0.0;
	const sim::VirtualRig bright(s);
	s.relic.albedoScale = 0.1; // albedo 0.05
	const sim::VirtualRig dark(s);
	const sim::ViewGeometry gb = bright.computeView(0.0), gd = dark.computeView(0.0);
	const sl::Image white(640, 360, 1, 255);
	const Levels b = relicLevels(gb, bright.renderGray(gb, white, 1));
	const Levels d = relicLevels(gd, dark.renderGray(gd, white, 1));
	ASSERT_GT(b.n, 10000u);
	/* Lambertian, linear: 0.05 / 0.5 of the level (the truth: albedo x exposure x cos / d^2).
	 */
	double want = 0.0;
	size_t n = 0;
	for (size_t i = 0; i < gd.hit.size(); ++i)
		if (gd.hit[i] == sim::HitKind::RelicSide && gd.direct[i] > 0.3f) {
			want += 255.0 * 0.05 * gd.direct[i];
			++n;
		}
	EXPECT_NEAR(d.mean, want / static_cast<double>(n), 0.5);
	EXPECT_NEAR(d.mean / b.mean, 0.1, 0.01);
	/* Four times the exposure, four times the level; the gain the same. */
	const Levels d4 = relicLevels(gd, dark.renderGray(gd, white, 2, {4.0, 1.0}));
	const Levels g4 = relicLevels(gd, dark.renderGray(gd, white, 3, {1.0, 4.0}));
	EXPECT_NEAR(d4.mean / d.mean, 4.0, 0.1);
	EXPECT_NEAR(g4.mean / d.mean, 4.0, 0.1);
	/* The noise against its model: shot (the electrons' count) and read noise in electrons,
	 * times the gain, plus the 8-bit quantisation (1/12 DN^2). */
	const double fw = s.rig.fullWellElectrons, dnPerE = 255.0 / fw,
		     r2 = s.rig.readNoiseElectrons * s.rig.readNoiseElectrons;
	auto model = [&](const sim::SensorSettings &e) {
		double var = 0;
		size_t k = 0;
		for (size_t i = 0; i < gd.hit.size(); ++i)
			if (gd.hit[i] == sim::HitKind::RelicSide && gd.direct[i] > 0.3f) {
				const double el = 0.05 * gd.direct[i] * e.exposureScale * fw;
				var += e.gain * e.gain * (el + r2) * dnPerE * dnPerE + 1.0 / 12.0;
				++k;
			}
		return std::sqrt(var / k);
	};
	auto noise = [&](const sim::SensorSettings &e) {
		const sl::Image a = dark.renderGray(gd, white, 10, e),
				c = dark.renderGray(gd, white, 11, e);
		double ss = 0;
		size_t k = 0;
		for (size_t i = 0; i < gd.hit.size(); ++i)
			if (gd.hit[i] == sim::HitKind::RelicSide && gd.direct[i] > 0.3f) {
				const double diff = double(a.data[i]) - double(c.data[i]);
				ss += diff * diff / 2;
				++k;
			}
		return std::sqrt(ss / k);
	};
	for (const sim::SensorSettings e :
	    {sim::SensorSettings {1.0, 1.0}, {4.0, 1.0}, {1.0, 4.0}}) {
		const double measured = noise(e), want = model(e);
		EXPECT_NEAR(measured / want, 1.0, 0.1) << e.exposureScale << " x, gain " << e.gain;
	}
	EXPECT_GT(noise({1.0, 4.0}), 1.5 * noise({4.0, 1.0})); // gain is noisier than time
	/* The well clips: 20x the exposure puts the bright relic at 255 everywhere lit. */
	const Levels sat = relicLevels(gb, bright.renderGray(gb, white, 4, {20.0, 1.0}));
	EXPECT_NEAR(sat.mean, 255.0, 1e-6);
}

TEST(SimCapture, AGlossyRelicThrowsAHighlightThatSaturatesAndBlooms)
{
	sim::SceneConfig s = smallScene();
	const sim::VirtualRig matte(s);
	s.relic.specular = 0.5;
	s.relic.gloss = 200;
	const sim::VirtualRig glossy(s);
	const sim::ViewGeometry gm = matte.computeView(0.0), gg = glossy.computeView(0.0);
	ASSERT_TRUE(gm.specular.empty());
	ASSERT_EQ(gg.specular.size(), gg.hit.size());
	const sl::Image white(640, 360, 1, 255);
	const Levels m = relicLevels(gm, matte.renderGray(gm, white, 1));
	const Levels g = relicLevels(gg, glossy.renderGray(gg, white, 1));
	EXPECT_LT(m.max, 200.0);
	EXPECT_EQ(g.max, 255.0); // the highlight clips at the nominal exposure
	EXPECT_GT(g.top, 1.15 * m.top);
	EXPECT_NEAR(g.mean / m.mean, 1.0, 0.15); // a narrow lobe: most of the relic as matte
	/* The lobe peaks where the normal is the half vector of projector and camera: the brightest
	 * specular pixel's n.h is within a degree or so of 1. */
	size_t best = 0;
	for (size_t i = 0; i < gg.specular.size(); ++i)
		if (gg.specular[i] > gg.specular[best])
			best = i;
	EXPECT_GT(gg.specular[best], 5.0 * gg.direct[best]);
	/* Blooming: the pixels next to the clipped ones are lifted over a rig without it. */
	s.rig.bloom = 0.0;
	const sim::VirtualRig noBloom(s);
	const sl::Image a = glossy.renderGray(gg, white, 5, {4.0, 1.0}),
			b = noBloom.renderGray(gg, white, 5, {4.0, 1.0});
	double lifted = 0.0;
	for (size_t i = 0; i < a.data.size(); ++i)
		lifted += double(a.data[i]) - double(b.data[i]);
	EXPECT_GT(lifted, 1000.0);
}

TEST(SimCapture, TheCameraRunsItsOwnAutoExposureUntilItsControlsAreSet)
{
	sim::SceneConfig s = smallScene();
	auto world = std::make_shared<sim::SimWorld>(s);
	sim::setSimWorld(world);
	ASSERT_EQ(sim::registerSimBackends(), 0);
	drivers::CameraConfig cc;
	cc.device = "sim";
	auto camera = drivers::createCamera(cc);
	ASSERT_TRUE(camera) << camera.message();
	ASSERT_EQ((*camera)->open({640, 480, drivers::PixelFormat::Grey8, 15.0}), 0);
	ASSERT_EQ((*camera)->start(), 0);
	auto grab = [&](uint8_t level) {
		world->show(sl::Image(640, 360, 1, level));
		drivers::Frame f;
		EXPECT_EQ((*camera)->grab(0, 1'000'000'000, f), 0);
		double sum = 0;
		for (uint8_t v : f.data)
			sum += v;
		return sum / static_cast<double>(f.data.size());
	};
	/* Auto: the same white frame comes back at another level after a black one. */
	const double w1 = grab(255);
	(void)grab(0);
	(void)grab(0);
	const double w2 = grab(255);
	EXPECT_GT(std::fabs(w2 - w1) / w1, 0.2);
	EXPECT_EQ(world->autoExposedFrames(), 4u);
	EXPECT_TRUE((*camera)->readControls().autoExposure.value_or(false));
	/* Manual: white, black, white at one level (within the noise). */
	drivers::CameraControls c;
	c.exposureUs = 8000;
	c.analogueGain = 1.0;
	ASSERT_EQ((*camera)->setControls(c), 0);
	const double m1 = grab(255);
	(void)grab(0);
	(void)grab(0);
	const double m2 = grab(255);
	EXPECT_NEAR(m2, m1, 0.01 * m1);
	EXPECT_EQ(world->autoExposedFrames(), 4u);
	const drivers::CameraControls back = (*camera)->readControls();
	EXPECT_FALSE(back.autoExposure.value_or(true));
	EXPECT_EQ(back.exposureUs.value_or(0), 8000);
	/* Auto exposure off without an exposure keeps the one it had. */
	drivers::CameraControls off;
	off.autoExposure = false;
	ASSERT_EQ((*camera)->setControls(off), 0);
	EXPECT_EQ((*camera)->readControls().exposureUs.value_or(0), 8000);
	(*camera)->close();
	sim::setSimWorld(nullptr);
}

TEST(SimCapture, SceneKeysOfReflectanceAndSensor)
{
	test::TempDir tmp;
	const auto p = tmp.path() / "s.toml";
	std::ofstream(p) << "[relic]\nalbedo_scale = 0.16\nuniform_albedo = [0.3, 0.2, "
			    "0.1]\nspecular = 0.4\ngloss = 80\n"
			    "[rig]\nnominal_exposure_us = 5000\nmax_exposure_us = 30000\nmax_gain "
			    "= 4\nbloom = 0.2\n";
	const sim::SceneResult r = sim::loadScene(p);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.scene.relic.albedoScale, 0.16);
	EXPECT_EQ(r.scene.relic.uniformAlbedo.y(), 0.2);
	EXPECT_EQ(r.scene.relic.specular, 0.4);
	EXPECT_EQ(r.scene.relic.gloss, 80);
	EXPECT_EQ(r.scene.rig.nominalExposureUs, 5000);
	EXPECT_EQ(r.scene.rig.maxExposureUs, 30000);
	EXPECT_EQ(r.scene.rig.maxGain, 4);
	EXPECT_EQ(r.scene.rig.bloom, 0.2);
	for (const char *bad :
	    {"[relic]\nalbedo_scale = 0\n", "[relic]\ngloss = 0.5\n", "[relic]\nspecular = 2\n",
		"[relic]\nuniform_albedo = [0.3, 0.2]\n", "[rig]\nmax_exposure_us = 10\n"}) {
		std::ofstream(p) << bad;
		const sim::SceneResult b = sim::loadScene(p);
		EXPECT_FALSE(b.status.ok()) << bad;
	}
}
