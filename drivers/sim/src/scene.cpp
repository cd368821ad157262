#include "relicscan/sim/scene.h"

#include <algorithm>
#include <cmath>
#include <set>

#include <Eigen/Geometry>
#include <toml++/toml.h>

#include "relicscan/sim/sherd_surface.h"
#include "relicscan/sl/image_io.h"

namespace relicscan::sim {

namespace fs = std::filesystem;

namespace {

sl::Pose lookAt(const Eigen::Vector3d &eye, const Eigen::Vector3d &target)
{
	const Eigen::Vector3d z = (target - eye).normalized();
	const Eigen::Vector3d x = Eigen::Vector3d(0, 0, -1).cross(z).normalized();
	const Eigen::Vector3d y = z.cross(x);
	sl::Pose p;
	p.R.row(0) = x.transpose();
	p.R.row(1) = y.transpose();
	p.R.row(2) = z.transpose();
	p.t = -p.R * eye;
	return p;
}

double smoothstep(double e0, double e1, double x)
{
	const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
	return t * t * (3 - 2 * t);
}

/* Relief levels of the default jar, in 0..1: an incised double groove, a zigzag band, a band of
 * oblique cord marks and a raised rib, on a base level of 0.4. */
void makeJarRelief(RelicConfig &relic, double zMax)
{
	const int w = 1440, h = 400;
	relic.relief = sl::Image(w, h, 1, 0);
	relic.reliefLevels.assign(static_cast<size_t>(w) * h, 0.4f);
	for (int r = 0; r < h; ++r) {
		const double z = zMax * (1.0 - double(r) / (h - 1));
		for (int c = 0; c < w; ++c) {
			const double theta = 2.0 * M_PI * c / w;
			const double arc = theta * 40.0; // mm along a 40 mm radius
			double v = 0.4;
			/* Two incised grooves (1.2 mm wide) at z = 78 and 82. */
			for (double zg : {78.0, 82.0})
				v -= 0.4 * (1.0 - smoothstep(0.3, 0.6, std::fabs(z - zg)));
			/* Zigzag band between z = 52 and 64: a 1 mm wide ridge on a triangle wave. */
			if (z > 51 && z < 65) {
				const double period = 12.0;
				const double ph = std::fmod(arc, period) / period;
				const double zz = 52.0 + 12.0 * (ph < 0.5 ? 2 * ph : 2 - 2 * ph);
				v += 0.6 * (1.0 - smoothstep(0.3, 0.7, std::fabs(z - zz)));
			}
			/* Oblique cord marks between z = 18 and 34. */
			if (z > 18 && z < 34) {
				const double s = std::sin(2.0 * M_PI * (arc + 0.8 * z) / 3.0);
				v -= 0.3 * smoothstep(0.2, 0.9, s) * smoothstep(18, 20, z) * (1 - smoothstep(32, 34, z));
			}
			/* A raised rib at z = 44 (the shoulder). */
			v += 0.6 * (1.0 - smoothstep(0.6, 1.2, std::fabs(z - 44.0)));
			v = std::clamp(v, 0.0, 1.0);
			relic.reliefLevels[static_cast<size_t>(r) * w + c] = static_cast<float>(v);
			relic.relief.row(r)[c] = static_cast<uint8_t>(std::lround(v * 255));
		}
	}
}

void makeJarAlbedo(RelicConfig &relic, double zMax)
{
	const int w = 720, h = 200;
	relic.albedo = sl::Image(w, h, 3, 0);
	for (int r = 0; r < h; ++r) {
		const double z = zMax * (1.0 - double(r) / (h - 1));
		for (int c = 0; c < w; ++c) {
			const double theta = 360.0 * c / w;
			Eigen::Vector3d a(0.66, 0.44, 0.31);
			if (z > 86 && z < 91)
				a = {0.22, 0.13, 0.10}; // a dark painted band
			if (z > 8 && z < 12)
				a = {0.85, 0.80, 0.70}; // a white slip band
			if (z > 66 && z < 74 && std::fmod(theta, 30.0) < 6.0)
				a = {0.45, 0.16, 0.10}; // red painted metopes
			uint8_t *p = relic.albedo.row(r) + 3 * c;
			for (int k = 0; k < 3; ++k)
				p[k] = static_cast<uint8_t>(std::lround(255 * a[k]));
		}
	}
}

Status loadGrey(const fs::path &path, RelicConfig &relic)
{
	sl::PngReadResult r = sl::readPng(path, 1);
	if (!r.status.ok())
		return {r.status.code(), "relief image: " + r.status.message()};
	relic.relief = std::move(r.image);
	const size_t n = relic.relief.pixels();
	relic.reliefLevels.resize(n);
	for (size_t i = 0; i < n; ++i)
		relic.reliefLevels[i] = r.levels16.empty() ? relic.relief.data[i] / 255.0f : r.levels16[i] / 65535.0f;
	return {};
}

Status loadColour(const fs::path &path, RelicConfig &relic)
{
	sl::PngReadResult r = sl::readPng(path, 3);
	if (!r.status.ok())
		return {r.status.code(), "albedo image: " + r.status.message()};
	relic.albedo = std::move(r.image);
	return {};
}

Status checkKeys(const toml::table &t, const std::string &section, const std::set<std::string> &known)
{
	for (const auto &[k, v] : t) {
		(void)v;
		if (!known.count(std::string(k.str())))
			return {StatusCode::BadInput, "scene: unknown key '" + section + std::string(k.str()) + "'"};
	}
	return {};
}

Status readDist(const toml::table &t, const char *key, std::array<double, 5> &out)
{
	const toml::node *n = t.get(key);
	if (!n)
		return {};
	const toml::array *a = n->as_array();
	if (!a || a->size() != 5)
		return {StatusCode::BadInput, std::string("scene: rig.") + key + " must be 5 numbers (k1 k2 p1 p2 k3)"};
	for (size_t i = 0; i < 5; ++i) {
		auto v = (*a)[i].value<double>();
		if (!v)
			return {StatusCode::BadInput, std::string("scene: rig.") + key + " must be numbers"};
		out[i] = *v;
	}
	return {};
}

/* [relic] uniform_albedo, albedo_scale, specular, gloss. */
Status readReflectance(const toml::table &relic, RelicConfig &out)
{
	auto fail = [](const std::string &m) { return Status{StatusCode::BadInput, "scene: " + m}; };
	if (const toml::node *n = relic.get("uniform_albedo")) {
		const toml::array *a = n->as_array();
		if (!a || a->size() != 3)
			return fail("relic.uniform_albedo must be 3 numbers (linear r g b in 0..1)");
		for (size_t i = 0; i < 3; ++i) {
			const auto v = (*a)[i].value<double>();
			if (!v || *v < 0 || *v > 1)
				return fail("relic.uniform_albedo must be 3 numbers (linear r g b in 0..1)");
			out.uniformAlbedo[static_cast<Eigen::Index>(i)] = *v;
		}
	}
	out.albedoScale = relic["albedo_scale"].value_or(out.albedoScale);
	out.specular = relic["specular"].value_or(out.specular);
	out.gloss = relic["gloss"].value_or(out.gloss);
	if (!(out.albedoScale >= 0.01 && out.albedoScale <= 1.5))
		return fail("relic.albedo_scale must be in 0.01..1.5");
	if (!(out.specular >= 0 && out.specular <= 1))
		return fail("relic.specular must be in 0..1");
	if (!(out.gloss == 0 || (out.gloss >= 1 && out.gloss <= 10000)))
		return fail("relic.gloss must be 0 (matte) or a Blinn-Phong exponent in 1..10000");
	return {};
}

/* A list of [z_mm, radius_mm], z increasing, radii > 0. */
Status readProfile(const toml::array &prof, const std::string &key, std::vector<Eigen::Vector2d> &out)
{
	auto fail = [&](const std::string &m) { return Status{StatusCode::BadInput, "scene: " + key + m}; };
	out.clear();
	for (const toml::node &n : prof) {
		const toml::array *pt = n.as_array();
		if (!pt || pt->size() != 2 || !(*pt)[0].value<double>() || !(*pt)[1].value<double>())
			return fail(" must be a list of [z_mm, radius_mm]");
		out.emplace_back(*(*pt)[0].value<double>(), *(*pt)[1].value<double>());
	}
	if (out.size() < 2)
		return fail(" needs at least 2 points");
	for (size_t i = 0; i < out.size(); ++i) {
		if (out[i].y() <= 0)
			return fail(" radii must be > 0");
		if (i > 0 && out[i].x() <= out[i - 1].x())
			return fail(" z must increase");
	}
	return {};
}

Status readPair(const toml::table &t, const char *key, Eigen::Vector2d &out)
{
	const toml::node *n = t.get(key);
	if (!n)
		return {};
	const toml::array *a = n->as_array();
	if (!a || a->size() != 2 || !(*a)[0].value<double>() || !(*a)[1].value<double>())
		return {StatusCode::BadInput, std::string("scene: sherd.") + key + " must be 2 numbers"};
	out = {*(*a)[0].value<double>(), *(*a)[1].value<double>()};
	return {};
}

Status readColour(const toml::table &t, const char *key, Eigen::Vector3d &out)
{
	const toml::node *n = t.get(key);
	if (!n)
		return {};
	const toml::array *a = n->as_array();
	const std::string m = std::string("scene: sherd.") + key + " must be 3 numbers (linear r g b in 0..1)";
	if (!a || a->size() != 3)
		return {StatusCode::BadInput, m};
	for (size_t i = 0; i < 3; ++i) {
		const auto v = (*a)[i].value<double>();
		if (!v || *v < 0 || *v > 1)
			return {StatusCode::BadInput, m};
		out[static_cast<Eigen::Index>(i)] = *v;
	}
	return {};
}

/* [sherd]: a fragment of a profile standing in a holder (SherdConfig). */
Status readSherd(const toml::table &t, const RelicConfig &relic, SherdConfig &out)
{
	if (Status st = checkKeys(t, "sherd.", {"profile", "arc_deg", "z_mm", "thickness_mm", "break_low_deg",
						"break_high_deg", "tilt_deg", "roll_deg",
						"yaw_deg", "offset_mm", "lift_mm", "holder_size_mm", "holder_albedo",
						"inner_albedo", "break_albedo"});
	    !st.ok())
		return st;
	auto fail = [](const std::string &m) { return Status{StatusCode::BadInput, "scene: sherd." + m}; };
	out.enabled = true;
	if (const toml::array *prof = t["profile"].as_array()) {
		if (Status st = readProfile(*prof, "sherd.profile", out.profile); !st.ok())
			return st;
	} else if (t.contains("profile")) {
		return fail("profile must be a list of [z_mm, radius_mm]");
	} else {
		out.profile = relic.profile;
	}
	Eigen::Vector2d z(out.profile.front().x(), out.profile.back().x());
	if (Status st = readPair(t, "z_mm", z); !st.ok())
		return st;
	out.z0Mm = z.x();
	out.z1Mm = z.y();
	if (!(out.z0Mm >= out.profile.front().x() && out.z1Mm <= out.profile.back().x() && out.z1Mm - out.z0Mm >= 2))
		return fail("z_mm must be [z0, z1] within the profile's heights, at least 2 mm apart");
	out.arcDeg = t["arc_deg"].value_or(out.arcDeg);
	if (!(out.arcDeg >= 5 && out.arcDeg <= 300))
		return fail("arc_deg must be in 5..300");
	out.thicknessMm = t["thickness_mm"].value_or(out.thicknessMm);
	double rMin = HUGE_VAL;
	for (const auto &p : out.profile)
		rMin = std::min(rMin, p.y());
	if (!(out.thicknessMm >= 0.5 && out.thicknessMm < rMin))
		return fail("thickness_mm must be at least 0.5 and less than the profile's smallest radius");
	/* The inner face's profile must still rise (a thickness larger than the profile's curvature
	 * radius folds it). */
	const std::vector<Eigen::Vector2d> in = sherdInnerProfile(out.profile, out.thicknessMm);
	for (size_t i = 0; i < in.size(); ++i)
		if (in[i].y() <= 0 || (i > 0 && in[i].x() <= in[i - 1].x()))
			return fail("thickness_mm folds the inner face (the profile bends more sharply than the wall is thick)");
	out.breakLowDeg = t["break_low_deg"].value_or(out.breakLowDeg);
	out.breakHighDeg = t["break_high_deg"].value_or(out.breakHighDeg);
	if (std::fabs(out.breakLowDeg) > 60 || std::fabs(out.breakHighDeg) > 60)
		return fail("break_low_deg and break_high_deg must be in -60..60");
	out.tiltDeg = t["tilt_deg"].value_or(out.tiltDeg);
	out.rollDeg = t["roll_deg"].value_or(out.rollDeg);
	out.yawDeg = t["yaw_deg"].value_or(out.yawDeg);
	if (std::fabs(out.tiltDeg) > 80 || std::fabs(out.rollDeg) > 80)
		return fail("tilt_deg and roll_deg must be in -80..80");
	if (Status st = readPair(t, "offset_mm", out.offsetMm); !st.ok())
		return st;
	out.liftMm = t["lift_mm"].value_or(out.liftMm);
	if (!(out.liftMm >= 0 && out.liftMm <= 200))
		return fail("lift_mm must be in 0..200");
	if (Status st = readPair(t, "holder_size_mm", out.holderSizeMm); !st.ok())
		return st;
	if (!(out.holderSizeMm.minCoeff() > 0))
		return fail("holder_size_mm must be 2 sizes > 0");
	out.holderAlbedo = t["holder_albedo"].value_or(out.holderAlbedo);
	if (!(out.holderAlbedo >= 0 && out.holderAlbedo <= 1))
		return fail("holder_albedo must be in 0..1");
	if (Status st = readColour(t, "inner_albedo", out.innerAlbedo); !st.ok())
		return st;
	return readColour(t, "break_albedo", out.breakAlbedo);
}

} // namespace

RigConfig makeRig(const RigLayout &l)
{
	RigConfig rig;
	const double sc = l.cameraWidth / 1280.0, sp = l.projectorWidth / 1280.0;
	rig.camera = {l.cameraWidth, l.cameraHeight, l.cameraFocalPx, l.cameraFocalPx * 1.0015,
		      l.cameraWidth / 2.0 - 0.5 + 4.2 * sc, l.cameraHeight / 2.0 - 0.5 - 3.1 * sc,
		      {-0.06, 0.09, 0.0004, -0.0003, 0.0}};
	rig.projector = {l.projectorWidth, l.projectorHeight, l.projectorFocalPx, l.projectorFocalPx,
			 l.projectorWidth / 2.0 - 0.5 - 2.0 * sp, l.projectorHeight / 2.0 - 0.5 + 10.0 * sp,
			 {0.015, -0.02, 0.0, 0.0, 0.0}};
	const double az = l.projectorAzimuthDeg * M_PI / 180.0;
	const Eigen::Vector3d target(0, 0, l.targetZMm);
	rig.cameraFromWorld = lookAt({l.distanceMm, 0, l.cameraHeightMm}, target);
	rig.projectorFromWorld =
		lookAt({l.distanceMm * std::cos(az), l.distanceMm * std::sin(az), l.projectorHeightMm}, target);
	rig.nominalDistanceMm = l.distanceMm;
	return rig;
}

RigConfig smallRig()
{
	RigLayout l;
	l.cameraWidth = 640;
	l.cameraHeight = 480;
	l.cameraFocalPx = 1100.0;
	l.projectorWidth = 640;
	l.projectorHeight = 360;
	l.projectorFocalPx = 950.0;
	return makeRig(l);
}

SceneConfig defaultScene()
{
	SceneConfig s;
	s.relic.profile = {{0.0, 30.0}, {12.0, 38.0}, {44.0, 46.0}, {80.0, 34.0}, {92.0, 30.0}, {100.0, 32.0}};
	s.relic.reliefDepthMm = 0.5;
	makeJarRelief(s.relic, 100.0);
	makeJarAlbedo(s.relic, 100.0);
	s.rig = makeRig({});
	return s;
}

SceneResult loadScene(const fs::path &path)
{
	SceneResult r;
	r.scene = defaultScene();
	SceneConfig &s = r.scene;
	s.name = path.stem().string();
	toml::table root;
	try {
		root = toml::parse_file(path.string());
	} catch (const toml::parse_error &e) {
		r.status = {StatusCode::BadInput, "scene " + path.string() + ": " + std::string(e.description())};
		return r;
	}
	if (Status st = checkKeys(root, "", {"relic", "scan", "rig", "board", "sherd"}); !st.ok())
		return {st, {}};
	const fs::path dir = path.parent_path();
	auto fail = [&](const std::string &m) { return SceneResult{{StatusCode::BadInput, "scene: " + m}, {}}; };

	if (const toml::table *relic = root["relic"].as_table()) {
		if (Status st = checkKeys(*relic, "relic.", {"profile", "relief", "relief_depth_mm", "albedo", "albedo_scale",
							  "uniform_albedo", "specular", "gloss"}); !st.ok())
			return {st, {}};
		if (const toml::array *prof = (*relic)["profile"].as_array()) {
			s.relic.profile.clear();
			for (const toml::node &n : *prof) {
				const toml::array *pt = n.as_array();
				if (!pt || pt->size() != 2 || !(*pt)[0].value<double>() || !(*pt)[1].value<double>())
					return fail("relic.profile must be a list of [z_mm, radius_mm]");
				s.relic.profile.emplace_back(*(*pt)[0].value<double>(), *(*pt)[1].value<double>());
			}
			if (s.relic.profile.size() < 2)
				return fail("relic.profile needs at least 2 points");
			for (size_t i = 0; i < s.relic.profile.size(); ++i) {
				if (s.relic.profile[i].y() <= 0)
					return fail("relic.profile radii must be > 0");
				if (i > 0 && s.relic.profile[i].x() <= s.relic.profile[i - 1].x())
					return fail("relic.profile z must increase");
			}
			if (s.relic.profile.front().x() != 0.0)
				return fail("relic.profile must start at z = 0 (the relic stands on the plate)");
			/* A user profile replaces the default jar's decoration unless images are given. */
			s.relic.relief = {};
			s.relic.reliefLevels.clear();
			s.relic.albedo = {};
		}
		s.relic.reliefDepthMm = (*relic)["relief_depth_mm"].value_or(s.relic.reliefDepthMm);
		if (!(s.relic.reliefDepthMm >= 0 && s.relic.reliefDepthMm <= 20))
			return fail("relic.relief_depth_mm must be in 0..20");
		if (auto f = (*relic)["relief"].value<std::string>()) {
			if (Status st = loadGrey(dir / *f, s.relic); !st.ok())
				return {st, {}};
		}
		if (auto f = (*relic)["albedo"].value<std::string>()) {
			if (Status st = loadColour(dir / *f, s.relic); !st.ok())
				return {st, {}};
		}
		if (Status st = readReflectance(*relic, s.relic); !st.ok())
			return {st, {}};
	}
	if (const toml::table *sherd = root["sherd"].as_table()) {
		if (Status st = readSherd(*sherd, s.relic, s.sherd); !st.ok())
			return {st, {}};
	}
	if (const toml::table *scan = root["scan"].as_table()) {
		if (Status st = checkKeys(*scan, "scan.", {"views"}); !st.ok())
			return {st, {}};
		s.views = (*scan)["views"].value_or(s.views);
		if (s.views < 1 || s.views > 360)
			return fail("scan.views must be in 1..360");
	}
	if (const toml::table *board = root["board"].as_table()) {
		if (Status st = checkKeys(*board, "board.", {"cols", "rows", "square_mm"}); !st.ok())
			return {st, {}};
		s.board.cols = (*board)["cols"].value_or(s.board.cols);
		s.board.rows = (*board)["rows"].value_or(s.board.rows);
		s.board.squareMm = (*board)["square_mm"].value_or(s.board.squareMm);
		if (s.board.cols < 3 || s.board.rows < 3 || s.board.squareMm <= 0)
			return fail("board needs cols, rows >= 3 and square_mm > 0");
	}
	if (const toml::table *rig = root["rig"].as_table()) {
		if (Status st = checkKeys(*rig, "rig.",
					  {"preset", "camera_width", "camera_height", "camera_focal_px", "projector_width",
					   "projector_height", "projector_focal_px", "distance_mm", "projector_azimuth_deg",
					   "camera_height_mm", "projector_height_mm", "target_z_mm", "camera_distortion",
					   "projector_distortion", "ambient", "exposure", "blur_px", "read_noise_e",
					   "full_well_e", "camera_gamma", "projector_gamma", "plate_radius_mm",
					   "nominal_exposure_us", "max_exposure_us", "max_gain", "auto_exposure_target", "bloom",
					   "bloom_px"});
		    !st.ok())
			return {st, {}};
		RigLayout l;
		if (auto p = (*rig)["preset"].value<std::string>()) {
			if (*p == "small") {
				l.cameraWidth = 640;
				l.cameraHeight = 480;
				l.cameraFocalPx = 1100;
				l.projectorWidth = 640;
				l.projectorHeight = 360;
				l.projectorFocalPx = 950;
			} else if (*p != "default") {
				return fail("rig.preset must be \"default\" or \"small\"");
			}
		}
		l.cameraWidth = (*rig)["camera_width"].value_or(l.cameraWidth);
		l.cameraHeight = (*rig)["camera_height"].value_or(l.cameraHeight);
		l.cameraFocalPx = (*rig)["camera_focal_px"].value_or(l.cameraFocalPx);
		l.projectorWidth = (*rig)["projector_width"].value_or(l.projectorWidth);
		l.projectorHeight = (*rig)["projector_height"].value_or(l.projectorHeight);
		l.projectorFocalPx = (*rig)["projector_focal_px"].value_or(l.projectorFocalPx);
		l.distanceMm = (*rig)["distance_mm"].value_or(l.distanceMm);
		l.projectorAzimuthDeg = (*rig)["projector_azimuth_deg"].value_or(l.projectorAzimuthDeg);
		l.cameraHeightMm = (*rig)["camera_height_mm"].value_or(l.cameraHeightMm);
		l.projectorHeightMm = (*rig)["projector_height_mm"].value_or(l.projectorHeightMm);
		l.targetZMm = (*rig)["target_z_mm"].value_or(l.targetZMm);
		if (l.cameraWidth < 64 || l.cameraHeight < 64 || l.projectorWidth < 64 || l.projectorHeight < 64 ||
		    l.cameraWidth > 8192 || l.cameraHeight > 8192 || l.projectorWidth > 8192 || l.projectorHeight > 8192)
			return fail("rig sizes must be in 64..8192");
		if (l.cameraFocalPx <= 0 || l.projectorFocalPx <= 0 || l.distanceMm <= 50)
			return fail("rig focal lengths must be > 0 and distance_mm > 50");
		RigConfig cfg = makeRig(l);
		if (Status st = readDist(*rig, "camera_distortion", cfg.camera.dist); !st.ok())
			return {st, {}};
		if (Status st = readDist(*rig, "projector_distortion", cfg.projector.dist); !st.ok())
			return {st, {}};
		cfg.ambient = (*rig)["ambient"].value_or(cfg.ambient);
		cfg.exposure = (*rig)["exposure"].value_or(cfg.exposure);
		cfg.blurSigmaPx = (*rig)["blur_px"].value_or(cfg.blurSigmaPx);
		cfg.readNoiseElectrons = (*rig)["read_noise_e"].value_or(cfg.readNoiseElectrons);
		cfg.fullWellElectrons = (*rig)["full_well_e"].value_or(cfg.fullWellElectrons);
		cfg.cameraGamma = (*rig)["camera_gamma"].value_or(cfg.cameraGamma);
		cfg.projectorGamma = (*rig)["projector_gamma"].value_or(cfg.projectorGamma);
		cfg.plateRadiusMm = (*rig)["plate_radius_mm"].value_or(cfg.plateRadiusMm);
		cfg.nominalExposureUs = (*rig)["nominal_exposure_us"].value_or(cfg.nominalExposureUs);
		cfg.maxExposureUs = (*rig)["max_exposure_us"].value_or(cfg.maxExposureUs);
		cfg.maxGain = (*rig)["max_gain"].value_or(cfg.maxGain);
		cfg.autoExposureTarget = (*rig)["auto_exposure_target"].value_or(cfg.autoExposureTarget);
		cfg.bloom = (*rig)["bloom"].value_or(cfg.bloom);
		cfg.bloomPx = (*rig)["bloom_px"].value_or(cfg.bloomPx);
		if (!(cfg.bloom >= 0 && cfg.bloom <= 1 && cfg.bloomPx >= 0 && cfg.bloomPx <= 50))
			return fail("rig.bloom must be in 0..1 and rig.bloom_px in 0..50");
		if (!(cfg.nominalExposureUs >= 10 && cfg.maxExposureUs >= cfg.nominalExposureUs && cfg.maxGain >= 1 &&
		      cfg.autoExposureTarget > 0 && cfg.autoExposureTarget < 1))
			return fail("rig exposure values out of range (nominal_exposure_us >= 10, max_exposure_us >= it, "
				    "max_gain >= 1, auto_exposure_target in 0..1)");
		if (cfg.ambient < 0 || cfg.exposure <= 0 || cfg.blurSigmaPx < 0 || cfg.readNoiseElectrons < 0 ||
		    cfg.fullWellElectrons < 100 || cfg.cameraGamma <= 0.1 || cfg.projectorGamma <= 0.1)
			return fail("rig noise/light values out of range");
		s.rig = cfg;
	}
	return r;
}

} // namespace relicscan::sim
