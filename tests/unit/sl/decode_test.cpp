#include <cmath>

#include <gtest/gtest.h>

#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/decode.h"

using namespace relicscan;

namespace {

struct Rendered {
	sim::ViewGeometry view;
	std::vector<sl::Image> frames;
	sl::PatternSet set;
};

const sim::VirtualRig &smallJarRig()
{
	static const sim::VirtualRig rig([] {
		sim::SceneConfig s = sim::defaultScene();
		s.rig = sim::smallRig();
		return s;
	}());
	return rig;
}

Rendered render(int phaseSteps, bool rows)
{
	const sim::VirtualRig &rig = smallJarRig();
	Rendered r;
	r.view = rig.computeView(0.3);
	auto ps = sl::makePatternSet(sim::rigPatternOptions(rig.scene().rig, rows, phaseSteps));
	EXPECT_TRUE(ps.status.ok());
	r.set = ps.set;
	r.frames = sim::captureSequence(rig, r.view, r.set, 100);
	return r;
}

sl::DecodeOptions rigDecodeOptions()
{
	sl::DecodeOptions o;
	o.gamma = 1.0 / smallJarRig().scene().rig.cameraGamma;
	return o;
}

/* A pixel whose 3 x 3 neighbourhood sees a jump of the true projector coordinate (a depth edge),
 * another surface, or a shadow mixes surfaces through the blur: its "truth" at the pixel centre is
 * not what it integrates, so accuracy is stated on the other pixels (and the mixed ones counted). */
bool mixedPixel(const sim::ViewGeometry &v, int x, int y)
{
	if (x < 1 || y < 1 || x >= v.width - 1 || y >= v.height - 1)
		return true;
	const size_t i = static_cast<size_t>(y) * v.width + x;
	for (int dy = -1; dy <= 1; ++dy)
		for (int dx = -1; dx <= 1; ++dx) {
			const size_t j = static_cast<size_t>(y + dy) * v.width + x + dx;
			if (std::isnan(v.u[j]) || v.hit[j] != v.hit[i] || v.direct[j] == 0.0f ||
			    std::fabs(v.u[j] - v.u[i]) > 2.5f || std::fabs(v.v[j] - v.v[i]) > 2.5f)
				return true;
		}
	return false;
}

struct Accuracy {
	size_t mixed = 0;
	size_t valid = 0, lit = 0, within = 0;
	double sumSq = 0.0, sumSqRow = 0.0;
};

Accuracy compare(const Rendered &r, const sl::DecodeResult &d, double tolerance)
{
	Accuracy a;
	for (size_t i = 0; i < r.view.u.size(); ++i) {
		/* Lit: the white - black contrast the camera gets is at least twice the decoder's minimum. */
		const bool lit = r.view.grey[i] * r.view.direct[i] * 255.0f >= 2.0f * sl::DecodeOptions{}.minContrast;
		a.lit += lit;
		if (!d.valid(i) || std::isnan(r.view.u[i]))
			continue;
		if (mixedPixel(r.view, static_cast<int>(i % r.view.width), static_cast<int>(i / r.view.width))) {
			++a.mixed;
			continue;
		}
		++a.valid;
		const double e = d.column[i] - r.view.u[i];
		a.within += std::fabs(e) <= tolerance;
		a.sumSq += e * e;
		if (!d.row.empty())
			a.sumSqRow += std::pow(d.row[i] - r.view.v[i], 2);
	}
	return a;
}

} // namespace

TEST(Decode, GrayCodeAloneWithinHalfAColumn)
{
	const Rendered r = render(0, false);
	const sl::DecodeResult d = sl::decode(r.set, r.frames, rigDecodeOptions());
	ASSERT_TRUE(d.status.ok()) << d.status.message();
	const Accuracy a = compare(r, d, 0.5);
	ASSERT_GT(a.valid, 20000u);
	const double fraction = double(a.within) / a.valid;
	std::printf("gray only: %zu valid (+%zu on depth edges) of %zu lit, %.3f %% within 0.5 column, rms %.3f\n",
		    a.valid, a.mixed, a.lit, 100.0 * fraction, std::sqrt(a.sumSq / a.valid));
	EXPECT_GE(fraction, 0.995);
	EXPECT_GT(double(a.valid + a.mixed) / a.lit, 0.80);
}

TEST(Decode, PhaseShiftRmsBelowATenthOfAColumn)
{
	const Rendered r = render(4, true);
	const sl::DecodeResult d = sl::decode(r.set, r.frames, rigDecodeOptions());
	ASSERT_TRUE(d.status.ok()) << d.status.message();
	const Accuracy a = compare(r, d, 0.5);
	ASSERT_GT(a.valid, 20000u);
	const double rms = std::sqrt(a.sumSq / a.valid), rmsRow = std::sqrt(a.sumSqRow / a.valid);
	std::printf("phase: %zu valid (+%zu on depth edges) of %zu lit, column rms %.4f, row rms %.4f, %.3f %% within 0.5\n",
		    a.valid, a.mixed, a.lit, rms, rmsRow, 100.0 * a.within / a.valid);
	EXPECT_LE(rms, 0.1);
	EXPECT_LE(rmsRow, 0.1);
	EXPECT_GT(double(a.valid + a.mixed) / a.lit, 0.95);
}

TEST(Decode, ShadowsAreInvalid)
{
	const Rendered r = render(4, false);
	const sl::DecodeResult d = sl::decode(r.set, r.frames, rigDecodeOptions());
	ASSERT_TRUE(d.status.ok());
	/* Pixels in shadow with their whole 5 x 5 neighbourhood (the blur reaches 2 pixels). */
	size_t shadowValid = 0, shadow = 0;
	const int w = r.view.width, h = r.view.height;
	for (int y = 2; y < h - 2; ++y)
		for (int x = 2; x < w - 2; ++x) {
			bool dark = true;
			for (int dy = -2; dy <= 2 && dark; ++dy)
				for (int dx = -2; dx <= 2; ++dx) {
					const size_t j = static_cast<size_t>(y + dy) * w + x + dx;
					dark = dark && r.view.hit[j] != sim::HitKind::None && r.view.direct[j] == 0.0f;
				}
			if (!dark)
				continue;
			++shadow;
			shadowValid += d.valid(static_cast<size_t>(y) * w + x);
		}
	ASSERT_GT(shadow, 1000u);
	EXPECT_LT(double(shadowValid) / shadow, 0.01);
}

TEST(Decode, RejectsWrongFrameCount)
{
	auto ps = sl::makePatternSet({.projectorWidth = 64, .projectorHeight = 64, .phaseSteps = 0});
	std::vector<sl::Image> frames(3, sl::Image(8, 8));
	EXPECT_EQ(sl::decode(ps.set, frames).status.code(), StatusCode::InvalidArgument);
}
