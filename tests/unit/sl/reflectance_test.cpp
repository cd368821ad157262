/* The colour as the surface's reflectance (sl/reflectance.h), against geometry and albedos the
 * tests state: the projector's irradiance on a plane and a cylinder at known distances and angles,
 * the normals from the pixel grid, a known albedo recovered from a view of the virtual rig, the
 * weighted merge of the views' colours, the white balance of a tinted board and its round trip
 * through the calibration file. */
#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <cstdio>
#include <fstream>
#include <random>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "relicscan/sim/sim_calibration.h"
#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/decode.h"
#include "relicscan/sl/merge_views.h"
#include "relicscan/sl/reflectance.h"
#include "relicscan/sl/triangulate.h"
#include "test_data.h"

using namespace relicscan;

namespace
{

constexpr double kPi = 3.14159265358979323846;

/* A pinhole camera (no distortion) and a projector 120 mm to its right, turned 18 degrees
 * towards the camera's axis; the turntable axis 360 mm in front of the camera. */
sl::Calibration pinholeRig()
{
	sl::Calibration c;
	c.camera = {320, 240, 500.0, 500.0, 159.5, 119.5, {}};
	c.projector = {320, 180, 450.0, 450.0, 159.5, 89.5, {}};
	const Eigen::Vector3d centre(120.0, -10.0, 0.0);
	const Eigen::Matrix3d R
	    = Eigen::AngleAxisd(18.0 * kPi / 180.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
	c.projectorFromCamera = {R, -R * centre};
	c.hasAxis = true;
	c.axisPoint = Eigen::Vector3d(0.0, 40.0, 360.0);
	c.axisDirection = Eigen::Vector3d(0.0, -1.0, 0.0);
	return c;
}

/* Every camera pixel's ray meets a surface given as a ray caster: a triangulated view with exact
 * points, and the true normals. */
struct SyntheticView {
	sl::TriangulateResult view;
	std::vector<Eigen::Vector3d> normal;
};

template<typename Cast> SyntheticView castView(const sl::CameraModel &cam, Cast cast)
{
	SyntheticView s;
	for (int y = 0; y < cam.height; ++y)
		for (int x = 0; x < cam.width; ++x) {
			const Eigen::Vector3d d = cam.pixelRay({double(x), double(y)});
			Eigen::Vector3d p, n;
			if (!cast(d, p, n))
				continue;
			s.view.cloud.points.push_back(p.cast<float>());
			s.view.pixel.push_back(static_cast<uint32_t>(y * cam.width + x));
			s.normal.push_back(n.dot(p) > 0 ? -n : n);
		}
	return s;
}

/* A plane through q with unit normal n. */
auto planeCaster(const Eigen::Vector3d &q, const Eigen::Vector3d &n)
{
	return [q, n](const Eigen::Vector3d &d, Eigen::Vector3d &p, Eigen::Vector3d &normal) {
		const double den = n.dot(d);
		if (std::fabs(den) < 1e-9)
			return false;
		const double t = n.dot(q) / den;
		if (t <= 0)
			return false;
		p = t * d;
		normal = n;
		return true;
	};
}

/* A vertical cylinder (axis along the camera's -y through c) of radius r: the near side. */
auto cylinderCaster(const Eigen::Vector3d &c, double r)
{
	return [c, r](const Eigen::Vector3d &d, Eigen::Vector3d &p, Eigen::Vector3d &normal) {
		/* In the x-z plane: |(t d - c)_xz| = r. */
		const Eigen::Vector2d dd(d.x(), d.z()), cc(c.x(), c.z());
		const double a = dd.squaredNorm(), b = -2.0 * dd.dot(cc),
			     k = cc.squaredNorm() - r * r;
		const double disc = b * b - 4 * a * k;
		if (disc < 0)
			return false;
		const double t = (-b - std::sqrt(disc)) / (2 * a);
		p = t * d;
		normal = Eigen::Vector3d(p.x() - c.x(), 0.0, p.z() - c.z()).normalized();
		return std::fabs(p.y()) < 60.0;
	};
}

double angleDeg(const Eigen::Vector3d &a, const Eigen::Vector3d &b)
{
	return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180.0 / kPi;
}

/* The white and black frames of a Lambertian surface of albedo `albedo` lit by the projector
 * (signal = 255 k albedo cos(theta_i) (ref / d)^2 over an ambient black), grey or RGB. */
void renderLambertian(const SyntheticView &s, const sl::Calibration &c,
    const Eigen::Vector3d &albedo, double k, double ambient, sl::Image &white, sl::Image &black)
{
	white = sl::Image(c.camera.width, c.camera.height, 3, 0);
	black = white;
	const Eigen::Vector3d centre = sl::projectorCentre(c);
	const double ref = sl::referenceDistanceMm(c);
	for (size_t i = 0; i < s.view.cloud.size(); ++i) {
		const Eigen::Vector3d p = s.view.cloud.points[i].cast<double>();
		const Eigen::Vector3d l = centre - p;
		const double cosI = std::max(0.0, s.normal[i].dot(l.normalized()));
		const double e = cosI * std::pow(ref / l.norm(), 2);
		for (int ch = 0; ch < 3; ++ch) {
			white.data[s.view.pixel[i] * 3 + ch] = static_cast<uint8_t>(
			    std::lround(255.0 * albedo[ch] * (k * e + ambient)));
			black.data[s.view.pixel[i] * 3 + ch]
			    = static_cast<uint8_t>(std::lround(255.0 * albedo[ch] * ambient));
		}
	}
}

} // namespace

/* cos(theta_i) (ref / d)^2 at a point of known distance and angle. */
TEST(Reflectance, IrradianceIsCosineOverDistanceSquared)
{
	const Eigen::Vector3d centre(0.0, 0.0, 0.0);
	/* 400 mm away along z, the surface turned 60 degrees from facing the projector. */
	const Eigen::Vector3d p(0.0, 0.0, 400.0);
	const Eigen::Vector3d n(std::sin(60.0 * kPi / 180.0), 0.0, -std::cos(60.0 * kPi / 180.0));
	double cosI = 0.0;
	EXPECT_NEAR(sl::projectorIrradiance(p, n, centre, 400.0, &cosI), 0.5, 1e-12);
	EXPECT_NEAR(cosI, 0.5, 1e-12);
	EXPECT_NEAR(sl::projectorIrradiance(p, n, centre, 200.0), 0.5 * 0.25, 1e-12);
	/* Facing away: negative. */
	EXPECT_LT(sl::projectorIrradiance(p, -n, centre, 400.0), 0.0);
	/* The calibration's projector centre and reference distance. */
	const sl::Calibration c = pinholeRig();
	EXPECT_LT((sl::projectorCentre(c) - Eigen::Vector3d(120.0, -10.0, 0.0)).norm(), 1e-9);
	EXPECT_NEAR(sl::referenceDistanceMm(c),
	    (Eigen::Vector3d(0, 40, 360) - Eigen::Vector3d(120, -10, 0)).norm(), 1e-9);
}

/* The grid's normals on a tilted plane and on a cylinder, against the true ones. */
TEST(Reflectance, GridNormalsOfAPlaneAndACylinder)
{
	const sl::Calibration c = pinholeRig();
	const Eigen::Vector3d tilted = Eigen::Vector3d(0.5, -0.3, -1.0).normalized();
	for (int shape = 0; shape < 2; ++shape) {
		const SyntheticView s = shape == 0
		    ? castView(c.camera, planeCaster({0, 0, 380}, tilted))
		    : castView(c.camera, cylinderCaster({0, 0, 400}, 45.0));
		ASSERT_GT(s.view.cloud.size(), 10000u);
		for (int step : {1, 2}) {
			sl::TriangulateResult v;
			for (size_t i = 0; i < s.view.cloud.size(); ++i) {
				const uint32_t px = s.view.pixel[i];
				if ((px % c.camera.width) % step || (px / c.camera.width) % step)
					continue;
				v.cloud.points.push_back(s.view.cloud.points[i]);
				v.pixel.push_back(px);
			}
			const std::vector<Eigen::Vector3f> n = sl::gridNormals(v, c.camera, step);
			double worst = 0.0, sum = 0.0;
			size_t missing = 0, k = 0, seen = 0;
			for (size_t i = 0; i < s.view.cloud.size(); ++i) {
				const uint32_t px = s.view.pixel[i];
				if ((px % c.camera.width) % step || (px / c.camera.width) % step)
					continue;
				/* Seen within 60 degrees of frontal (towards the cylinder's limb
				 * the grid's chords are long and lopsided). */
				const Eigen::Vector3d p = s.view.cloud.points[i].cast<double>();
				if (n[k].isZero())
					++missing;
				else if (-s.normal[i].dot(p.normalized())
				    > std::cos(60.0 * kPi / 180.0)) {
					const double e = angleDeg(n[k].cast<double>(), s.normal[i]);
					worst = std::max(worst, e);
					sum += e;
					++seen;
				}
				++k;
			}
			std::printf("%s, step %d: normal error mean %.3f deg, worst %.3f deg, %zu "
				    "of %zu without\n",
			    shape ? "cylinder" : "plane", step, sum / seen, worst, missing,
			    v.cloud.size());
			EXPECT_EQ(missing, 0u);
			/* The plane exactly; the cylinder (45 mm, pixels of 0.8 mm) through chords
			 * of 2 x 2 steps, one-sided at its ends (a chord's half angle there, 1-2
			 * degrees a step). */
			EXPECT_LT(worst, shape == 0 ? 0.01 : 2.5 * step);
			EXPECT_LT(sum / seen, shape == 0 ? 0.01 : 0.2 * step);
		}
	}
}

/* A Lambertian plane tilted 50 degrees and a cylinder, white and black frames from the model:
 * the reflectance is 255 k albedo everywhere, whatever the angle and distance. */
TEST(Reflectance, RecoversAKnownAlbedoOnAPlaneAndACylinder)
{
	const sl::Calibration c = pinholeRig();
	const Eigen::Vector3d albedo(0.62, 0.45, 0.33);
	const double k = 0.8;
	const Eigen::Vector3d tilted(
	    std::sin(50.0 * kPi / 180.0), 0.0, -std::cos(50.0 * kPi / 180.0));
	for (int shape = 0; shape < 2; ++shape) {
		const SyntheticView s = shape == 0
		    ? castView(c.camera, planeCaster({0, 0, 380}, tilted))
		    : castView(c.camera, cylinderCaster({0, 0, 400}, 45.0));
		sl::Image white, black;
		renderLambertian(s, c, albedo, k, 0.04, white, black);
		const sl::ReflectanceResult r = sl::computeReflectance(s.view, white, black, c, 1);
		ASSERT_TRUE(r.status.ok()) << r.status.message();
		double worst = 0.0, spread = 0.0, sumError = 0.0;
		size_t n = 0;
		for (size_t i = 0; i < s.view.cloud.size(); ++i) {
			if (r.cosIncidence[i] < 0.3 || r.normal[i].isZero())
				continue; /* grazing light */
			const Eigen::Vector3d p = s.view.cloud.points[i].cast<double>();
			if (-s.normal[i].dot(p.normalized()) < std::cos(60.0 * kPi / 180.0))
				continue; /* the cylinder's limb: the grid's normals are chords
					     there */
			for (int ch = 0; ch < 3; ++ch) {
				/* The frames are 8-bit: their signal is off by up to 1 DN (white
				 * and black rounded), the colour by 0.5 DN more. */
				const double truth = 255.0 * k * albedo[ch];
				const double signal = white.data[s.view.pixel[i] * 3 + ch]
				    - black.data[s.view.pixel[i] * 3 + ch];
				const double bound = truth / signal + 0.5;
				worst = std::max(worst, std::fabs(r.colour[i][ch] - truth) / bound);
				sumError += (r.colour[i][ch] - truth) / truth / 3.0;
			}
			/* The white frame itself varies with the light. */
			spread = std::max(spread,
			    std::fabs(white.data[s.view.pixel[i] * 3 + 1]
				- 255.0 * albedo[1] * (k + 0.04))
				/ (255.0 * albedo[1] * (k + 0.04)));
			++n;
		}
		std::printf("%s: %zu points, reflectance bias %.3f %%, worst %.2f of the 8-bit "
			    "bound (white frame off by up "
			    "to %.1f %%)\n",
		    shape ? "cylinder" : "plane", n, 100 * sumError / n, worst, 100 * spread);
		EXPECT_GT(n, 10000u);
		/* The plane within the frames' rounding; the cylinder also through its normals'
		 * chords (above). */
		EXPECT_LE(worst, shape == 0 ? 1.0 : 3.0);
		EXPECT_LT(std::fabs(sumError / n), 0.003);
		EXPECT_GT(spread, 0.2);
	}
}

/* The weight favours frontal and well-lit observations and is 0 for a clipped white. */
TEST(Reflectance, WeightsFavourFrontalWellExposedObservations)
{
	EXPECT_FLOAT_EQ(sl::blendWeight(1.0, 1.0, 1.0), 1.0f);
	EXPECT_FLOAT_EQ(sl::blendWeight(0.5, 0.8, 1.0), 0.4f);
	EXPECT_FLOAT_EQ(sl::blendWeight(0.5, -0.1, 1.0), 0.0f);
	EXPECT_FLOAT_EQ(sl::blendWeight(0.9, 0.9, 0.0), 0.0f);
	/* A plane facing the camera, lit so bright that the red channel clips: weight 0. */
	const sl::Calibration c = pinholeRig();
	const SyntheticView s = castView(c.camera, planeCaster({0, 0, 380}, {0, 0, -1}));
	sl::Image white, black;
	renderLambertian(s, c, {1.3, 0.5, 0.4}, 0.8, 0.0, white, black);
	const sl::ReflectanceResult r = sl::computeReflectance(s.view, white, black, c, 1);
	ASSERT_TRUE(r.status.ok());
	size_t clipped = 0, weighted = 0;
	for (size_t i = 0; i < s.view.cloud.size(); ++i) {
		const bool clips = white.data[s.view.pixel[i] * 3] >= 250;
		clipped += clips;
		if (clips)
			EXPECT_EQ(r.weight[i], 0.0f);
		else if (r.weight[i] > 0.0f)
			++weighted;
	}
	EXPECT_GT(clipped, 100u);
	EXPECT_EQ(r.clipped, clipped);
	EXPECT_GT(weighted, 100u);
}

/* Two views' colours in one voxel: the merge averages them by their weights; without weights
 * exactly as before (every point alike); a voxel whose points all weigh 0 takes their mean. */
TEST(Reflectance, VoxelMergerBlendsTheViewsByTheirWeights)
{
	auto view = [](const Eigen::Vector3f &p, cloud::Rgb c, float w, int n) {
		cloud::PointCloud v;
		for (int i = 0; i < n; ++i) {
			v.points.push_back(p + Eigen::Vector3f::Constant(0.01f * i));
			v.colors.push_back(c);
			v.colorWeights.push_back(w);
		}
		return v;
	};
	const Eigen::Vector3f a(10.1f, 20.1f, 30.1f), b(50.1f, 20.1f, 30.1f);
	sl::VoxelMerger m(1.0);
	m.fold(view(a, {200, 100, 60}, 0.9f, 2)); // frontal
	m.fold(view(a, {100, 40, 20}, 0.1f, 6)); // grazing, more points
	m.fold(view(b, {90, 90, 90}, 0.0f, 3)); // clipped everywhere
	const cloud::PointCloud out = m.averages();
	ASSERT_EQ(out.size(), 2u);
	ASSERT_TRUE(out.hasColorWeights());
	/* (2 x 0.9 x 200 + 6 x 0.1 x 100) / (2 x 0.9 + 6 x 0.1) = 175. */
	EXPECT_EQ(out.colors[0], (cloud::Rgb {175, 85, 50}));
	EXPECT_NEAR(out.colorWeights[0], 2.4f, 1e-5f);
	EXPECT_EQ(out.colors[1], (cloud::Rgb {90, 90, 90}));
	/* A voxel's weight is its points' sum: folding averages again gives the same blend. */
	sl::VoxelMerger again(1.0);
	again.fold(m.averages());
	again.fold(view(a, {0, 0, 10}, 0.8f, 1));
	EXPECT_EQ(
	    again.averages().colors[0], (cloud::Rgb {131, 64, 40})); // (2.4 x 175 + 0.8 x 0) / 3.2
	/* Without weights: the plain mean of the eight points. */
	sl::VoxelMerger plain(1.0);
	cloud::PointCloud v1 = view(a, {200, 100, 60}, 0.9f, 2),
			  v2 = view(a, {100, 40, 20}, 0.1f, 6);
	v1.colorWeights.clear();
	v2.colorWeights.clear();
	plain.fold(v1);
	plain.fold(v2);
	EXPECT_EQ(plain.averages().colors[0], (cloud::Rgb {125, 55, 30}));
	EXPECT_FALSE(plain.averages().hasColorWeights());
	/* The merge's crop and outlier steps keep the weights beside their points. */
	const cloud::PointCloud cropped = sl::cropToRelic(view(a, {1, 2, 3}, 0.5f, 4), {});
	EXPECT_EQ(cropped.colorWeights.size(), cropped.size());
}

/* A view of the virtual rig (Lambertian, direct = exposure cos (d0 / d)^2): an amphora-like vessel
 * of uniform albedo whose wall leans in and out, decoded and triangulated with the rig's true
 * calibration. With the rig's d0 as the reference, the reflectance is 255 exposure albedo at every
 * slope, where the white frame differs by tens of per cent. */
TEST(Reflectance, RecoversTheRigsAlbedoOnALeaningWall)
{
	sim::SceneConfig scene = sim::defaultScene();
	scene.rig = sim::smallRig();
	scene.relic.profile
	    = {{0.0, 18.0}, {30.0, 42.0}, {60.0, 45.0}, {95.0, 22.0}, {105.0, 20.0}};
	scene.relic.relief = {};
	scene.relic.reliefLevels.clear();
	scene.relic.albedo = {};
	scene.relic.uniformAlbedo = {0.58, 0.47, 0.35};
	const sim::VirtualRig rig(scene);
	const sl::Calibration calib = rig.trueCalibration();
	auto ps = sl::makePatternSet(sim::rigPatternOptions(scene.rig, false));
	ASSERT_TRUE(ps.status.ok());
	const sim::ViewGeometry g = rig.computeView(0.3);
	const std::vector<sl::Image> frames = sim::captureSequence(rig, g, ps.set, 11);
	const sl::DecodeResult d = sl::decode(ps.set, frames);
	ASSERT_TRUE(d.status.ok());
	const sl::Image white
	    = rig.renderColor(g, ps.set.render(ps.set.indexOf(sl::FrameKind::White)), 5);
	const sl::Image black
	    = rig.renderColor(g, ps.set.render(ps.set.indexOf(sl::FrameKind::Black)), 6);
	const sl::Triangulator tri(calib);
	const sl::TriangulateResult v = tri.triangulate(d, &white);
	ASSERT_TRUE(v.status.ok());
	sl::ReflectanceOptions o;
	o.referenceDistanceMm = scene.rig.nominalDistanceMm;
	const auto t0 = std::chrono::steady_clock::now();
	const sl::ReflectanceResult r = sl::computeReflectance(v, white, black, calib, 1, o);
	std::printf("reflectance of %zu points: %.1f ms\n", v.cloud.size(),
		    std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
	ASSERT_TRUE(r.status.ok());
	/* Per 10 mm of height on the relic's side: the mean reflectance and white frame. */
	const Eigen::Vector3d truth = 255.0 * scene.rig.exposure * scene.relic.uniformAlbedo;
	double worst = 0.0, whiteLo = 1e9, whiteHi = 0.0;
	for (int band = 1; band < 10; ++band) {
		Eigen::Vector3d sum = Eigen::Vector3d::Zero();
		double whiteSum = 0.0, cosSum = 0.0, normalErr = 0.0;
		size_t n = 0;
		for (size_t i = 0; i < v.cloud.size(); ++i) {
			const uint32_t px = v.pixel[i];
			if (g.hit[px] != sim::HitKind::RelicSide || g.point[px].z() < band * 10.0
			    || g.point[px].z() >= band * 10.0 + 10.0 || r.weight[i] < 0.2f)
				continue;
			sum += Eigen::Vector3d(r.colour[i][0], r.colour[i][1], r.colour[i][2]);
			whiteSum += white.data[px * 3 + 1];
			cosSum += r.cosIncidence[i];
			/* The rig's own cos(theta_i): direct / exposure / (d0 / d)^2. */
			const Eigen::Vector3d pw
			    = calib.projectorFromCamera.apply(v.cloud.points[i].cast<double>());
			const double trueCos = g.direct[px] / scene.rig.exposure
			    * std::pow(pw.norm() / o.referenceDistanceMm, 2);
			normalErr += std::fabs(r.cosIncidence[i] - trueCos);
			++n;
		}
		ASSERT_GT(n, 200u) << band;
		const Eigen::Vector3d mean = sum / double(n);
		for (int ch = 0; ch < 3; ++ch)
			worst = std::max(worst, std::fabs(mean[ch] - truth[ch]) / truth[ch]);
		whiteLo = std::min(whiteLo, whiteSum / n);
		whiteHi = std::max(whiteHi, whiteSum / n);
		std::printf("z %d-%d mm: %zu points, reflectance %.1f %.1f %.1f (truth %.1f %.1f "
			    "%.1f), white G %.1f, cos %.3f, "
			    "|cos error| %.4f\n",
		    band * 10, band * 10 + 10, n, mean.x(), mean.y(), mean.z(), truth.x(),
		    truth.y(), truth.z(), whiteSum / n, cosSum / n, normalErr / n);
	}
	EXPECT_LT(worst, 0.015);
	EXPECT_GT((whiteHi - whiteLo) / whiteHi, 0.15);
}

/* The board of the virtual rig in colour: its white is grey, so the gains are 1; seen through a
 * camera whose channels respond 1.0, 0.8 and 0.6 (a colour cast), the gains undo the cast and keep
 * the luminance. */
TEST(Reflectance, WhiteBalanceUndoesACameraCastOnTheBoardsWhite)
{
	sim::SceneConfig scene = sim::defaultScene();
	scene.rig = sim::smallRig();
	const sim::VirtualRig rig(scene);
	auto ps = sl::makePatternSet(sim::rigPatternOptions(scene.rig, false));
	ASSERT_TRUE(ps.status.ok());
	const sim::Subject board{sim::Subject::Kind::Board, 10.0, {0.0, 0.0}, 0.0};
	const sim::ViewGeometry g = rig.computeView(0.2, board);
	const sl::Image white = rig.renderColor(g, ps.set.render(ps.set.indexOf(sl::FrameKind::White)), 3);
	const sl::Image black = rig.renderColor(g, ps.set.render(ps.set.indexOf(sl::FrameKind::Black)), 4);
	const sl::BoardSpec spec = sim::simBoardSpec(scene);
	sl::Image grey(white.width, white.height, 1);
	for (size_t i = 0; i < grey.pixels(); ++i)
		grey.data[i] = white.data[3 * i + 1];
	const std::vector<Eigen::Vector2f> corners = sl::findBoardCorners(grey, spec);
	ASSERT_EQ(corners.size(), static_cast<size_t>(spec.cols * spec.rows));
	const sl::WhiteBalanceResult neutral = sl::measureWhiteBalance(white, black, corners, spec);
	ASSERT_TRUE(neutral.status.ok()) << neutral.status.message();
	EXPECT_GT(neutral.samples, 500u);
	for (int c = 0; c < 3; ++c)
		EXPECT_NEAR(neutral.gain[c], 1.0, 0.01) << c;
	const double cast[3] = {1.0, 0.8, 0.6};
	sl::Image w2 = white, b2 = black;
	for (size_t i = 0; i < w2.data.size(); ++i) {
		w2.data[i] = static_cast<uint8_t>(std::lround(white.data[i] * cast[i % 3]));
		b2.data[i] = static_cast<uint8_t>(std::lround(black.data[i] * cast[i % 3]));
	}
	const sl::WhiteBalanceResult tinted = sl::measureWhiteBalance(w2, b2, corners, spec);
	ASSERT_TRUE(tinted.status.ok());
	const double lum = 0.299 * cast[0] + 0.587 * cast[1] + 0.114 * cast[2];
	for (int c = 0; c < 3; ++c)
		EXPECT_NEAR(tinted.gain[c], lum / cast[c], 0.01 * lum / cast[c]) << c;
	/* Several boards: their whites summed. */
	const sl::WhiteBalanceResult both = sl::combineWhiteBalance({tinted, tinted});
	ASSERT_TRUE(both.status.ok());
	EXPECT_NEAR(both.gain[2], tinted.gain[2], 1e-12);
	EXPECT_FALSE(sl::combineWhiteBalance({}).status.ok());
	/* The reflectance applies the calibration's gains: a grey of the tinted camera comes out grey. */
	sl::Calibration c = pinholeRig();
	c.whiteBalance = tinted.gain;
	const SyntheticView s = castView(c.camera, planeCaster({0, 0, 380}, {0, 0, -1}));
	sl::Image pw, pb;
	renderLambertian(s, c, {0.6 * cast[0], 0.6 * cast[1], 0.6 * cast[2]}, 0.8, 0.0, pw, pb);
	const sl::ReflectanceResult r = sl::computeReflectance(s.view, pw, pb, c, 1);
	ASSERT_TRUE(r.status.ok());
	const size_t mid = s.view.cloud.size() / 2 + c.camera.width / 2;
	EXPECT_NEAR(r.colour[mid][0], r.colour[mid][2], 2.0);
	EXPECT_NEAR(r.colour[mid][1], r.colour[mid][2], 2.0);
}


/* HDR: a pixel's white and black from a 4x longer exposure, with a signal scale of 1/4, give the
 * base exposure's reflectance (to the frames' 8-bit steps, a quarter of the base's there). */
TEST(Reflectance, ASignalScaleTakesABracketsFramesToTheBaseExposure)
{
	const sl::Calibration c = pinholeRig();
	const Eigen::Vector3d albedo(0.62, 0.45, 0.33);
	const double kBase = 0.2;
	const Eigen::Vector3d tilted(std::sin(30.0 * kPi / 180.0), 0.0, -std::cos(30.0 * kPi / 180.0));
	const SyntheticView s = castView(c.camera, planeCaster({0, 0, 380}, tilted));
	sl::Image white, black;
	renderLambertian(s, c, albedo, 4.0 * kBase, 0.04, white, black);
	const std::vector<float> quarter(white.pixels(), 0.25f);
	const sl::ReflectanceResult r = sl::computeReflectance(s.view, white, black, c, 1, {}, quarter);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const sl::ReflectanceResult unscaled = sl::computeReflectance(s.view, white, black, c, 1);
	size_t n = 0;
	for (size_t i = 0; i < s.view.cloud.size(); ++i) {
		if (r.cosIncidence[i] < 0.3 || r.normal[i].isZero())
			continue;
		for (int ch = 0; ch < 3; ++ch) {
			EXPECT_NEAR(r.colour[i][ch], 255.0 * kBase * albedo[ch], 1.5) << i << " " << ch;
			EXPECT_NEAR(unscaled.colour[i][ch], std::min(255.0, 255.0 * 4.0 * kBase * albedo[ch]), 3.0);
		}
		++n;
	}
	EXPECT_GT(n, 1000u);
	const sl::ReflectanceResult bad = sl::computeReflectance(s.view, white, black, c, 1, {}, {1.0f, 2.0f});
	EXPECT_FALSE(bad.status.ok());
}

/* A voxel whose points all weigh 0 (grazing light, clipped) takes the weighted colour of the voxels
 * within 2 of it that have one; farther from any, the plain average of its own. */
TEST(Reflectance, VoxelMergerFillsAnUnweightedVoxelFromItsWeightedNeighbours)
{
	auto point = [](const Eigen::Vector3f &p, cloud::Rgb c, float w) {
		cloud::PointCloud v;
		v.points.push_back(p);
		v.colors.push_back(c);
		v.colorWeights.push_back(w);
		return v;
	};
	sl::VoxelMerger m(1.0);
	m.fold(point({10.5f, 20.5f, 30.5f}, {200, 100, 60}, 1.0f));
	m.fold(point({12.5f, 20.5f, 30.5f}, {100, 50, 30}, 3.0f));
	m.fold(point({11.5f, 21.5f, 30.5f}, {20, 10, 5}, 0.0f)); // beside both: (200 + 3 x 100) / 4
	m.fold(point({14.5f, 20.5f, 30.5f}, {20, 10, 5}, 0.0f)); // 2 from the second only
	m.fold(point({15.5f, 20.5f, 30.5f}, {20, 10, 5}, 0.0f)); // 3 away: its own
	const cloud::PointCloud out = m.averages();
	ASSERT_EQ(out.size(), 5u);
	std::map<int, cloud::Rgb> byX;
	for (size_t i = 0; i < out.size(); ++i)
		byX[static_cast<int>(std::floor(out.points[i].x()))] = out.colors[i];
	EXPECT_EQ(byX[11], (cloud::Rgb {125, 63, 38}));
	EXPECT_EQ(byX[14], (cloud::Rgb {100, 50, 30}));
	EXPECT_EQ(byX[15], (cloud::Rgb {20, 10, 5}));
	EXPECT_EQ(byX[10], (cloud::Rgb {200, 100, 60}));
}
