#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "relicscan/common/status.h"
#include "relicscan/sl/camera_model.h"
#include "relicscan/sl/image.h"

namespace relicscan::sim {

/* The synthetic relic, in the turntable frame (mm, Z up, standing on the plate at z = 0). */
struct RelicConfig {
	std::vector<Eigen::Vector2d> profile; // (z, radius), z increasing, linear between
	sl::Image relief;                     // grey, 8 or 16 bit read as 0..1 in reliefLevels; empty = none
	std::vector<float> reliefLevels;      // relief.width * relief.height values in 0..1
	double reliefDepthMm = 0.5;
	sl::Image albedo;                     // RGB; empty = uniform
	Eigen::Vector3d uniformAlbedo{0.62, 0.45, 0.33};
	/* Dark ware: every albedo (image or uniform) times this (0.16: black burnished ware). */
	double albedoScale = 1.0;
	/* A glossy surface (burnish, slip, glaze): a white Blinn-Phong lobe lit by the projector,
	 * specular * (gloss + 8) / 8 * (n.h)^gloss times the diffuse irradiance; 0: matte. */
	double specular = 0.0;
	double gloss = 0.0;
};

/* A sherd (issue 19): a fragment of a vessel's wall, a closed solid (its outer face, its inner
 * face and four break faces), standing in a holder on the plate in place of the relic. In the
 * vessel's frame (its axis Z, the arc's middle at angle 0): the outer face is the profile's surface
 * of revolution over the arc and heights given, the inner face the profile offset inward by the
 * thickness along the profile's normal (a polyline offset), the breaks are the two meridian
 * half-planes at the arc's ends and the two horizontal planes at its heights. */
struct SherdConfig {
	bool enabled = false;
	std::vector<Eigen::Vector2d> profile; // (z, radius) of the outer face; z increasing
	double arcDeg = 80.0;
	double z0Mm = 0.0, z1Mm = 0.0;        // heights on the profile it spans
	double thicknessMm = 6.0;             // the wall, along the profile's normal
	/* The bottom and top breaks are planes through the arc's middle at z0 and z1 that slope
	 * across the arc by these angles (0: horizontal; a horizontal top at the profile's top is
	 * the rim, a sloping one a break that runs across the wall). */
	double breakLowDeg = 0.0, breakHighDeg = 0.0;
	/* How it stands: its centre (mid height, mid arc, mid wall) is put on the turntable's axis,
	 * its exterior facing +X (the camera at angle 0); then its axis is leant by tiltDeg about the
	 * horizontal tangent through the centre (positive: the exterior faces up), rolled by rollDeg
	 * about the radial line, turned by yawDeg about the vertical, moved by offsetMm on the plate
	 * and lifted so that its lowest point is liftMm above the plate. */
	double tiltDeg = 0.0, rollDeg = 0.0, yawDeg = 0.0;
	Eigen::Vector2d offsetMm = Eigen::Vector2d::Zero();
	double liftMm = 10.0;
	/* The holder: a block of black foam from the plate up to the sherd's lowest point, centred
	 * under it (footprint x by y in mm at yaw 0), so dark that the patterns do not decode on it. */
	Eigen::Vector2d holderSizeMm{30.0, 20.0};
	double holderAlbedo = 0.01;
	/* Linear RGB of the break faces and the inner face (the fabric and the inner surface); the
	 * outer face takes the relic's albedo (image or uniform). */
	Eigen::Vector3d innerAlbedo{0.55, 0.40, 0.30};
	Eigen::Vector3d breakAlbedo{0.50, 0.33, 0.24};
};

struct BoardConfig {
	int cols = 8;           // inner corners
	int rows = 6;
	double squareMm = 12.0;
	double marginMm = 10.0; // white border around the squares
	double liftMm = 15.0;   // height of the lowest row of inner corners above the plate
	double white = 0.80, black = 0.06;
};

struct RigConfig {
	sl::CameraModel camera;
	sl::CameraModel projector;
	sl::Pose cameraFromWorld;    // world = turntable frame at turntable angle 0
	sl::Pose projectorFromWorld;
	double ambient = 0.03;       // irradiance of room light relative to the projector's white
	double projectorGamma = 2.2; // display response (patterns are pre-compensated for it)
	double cameraGamma = 1.0;    // output = linear^cameraGamma (1: raw, as machine-vision cameras are run for SL)
	double exposure = 0.85;      // linear signal of a white Lambertian surface facing the projector
	double fullWellElectrons = 20000.0;
	double readNoiseElectrons = 6.0;
	double blurSigmaPx = 0.7;    // defocus (Gaussian) in camera pixels
	double nominalDistanceMm = 350.0; // projector irradiance falls off as (nominal / distance)^2
	double plateRadiusMm = 110.0;
	double plateAlbedo = 0.25;
	/* The sensor: `exposure` is the signal at this exposure time and unity gain; the signal scales
	 * with the time, the gain amplifies signal and noise after the well (which clips at full). */
	double nominalExposureUs = 10000.0;
	double maxExposureUs = 66000.0; // the frame period at 15 fps
	double maxGain = 16.0;
	/* The camera's own auto exposure (when no exposure is set): the next frame's exposure moves
	 * the frame's mean level toward this (0..1), by half the log ratio per frame. */
	double autoExposureTarget = 0.18;
	/* Blooming: this fraction of the charge over a full well spills into the neighbours, spread
	 * as a Gaussian of bloomPx (a saturated highlight lifts the pixels around it). */
	double bloom = 0.5;
	double bloomPx = 2.0;
};

struct SceneConfig {
	std::string name = "default-jar";
	RelicConfig relic;
	SherdConfig sherd; // enabled: the sherd stands on the plate instead of the relic
	BoardConfig board;
	RigConfig rig;
	int views = 24;
};

struct SceneResult {
	Status status;
	SceneConfig scene;
};

/* The rig geometry from a few numbers: camera and projector on a circle of distanceMm around the
 * axis, looking at targetZ, the projector azimuthDeg away from the camera. */
struct RigLayout {
	int cameraWidth = 1280, cameraHeight = 960;
	double cameraFocalPx = 2200.0;
	int projectorWidth = 1280, projectorHeight = 720;
	double projectorFocalPx = 1900.0;
	double distanceMm = 350.0;
	double projectorAzimuthDeg = 20.0;
	double cameraHeightMm = 95.0;
	double projectorHeightMm = 80.0;
	double targetZMm = 50.0;
};
RigConfig makeRig(const RigLayout &layout);

/* The built-in scene: a decorated jar (incised bands, cord-mark rows, painted stripes). */
SceneConfig defaultScene();

/* A scene file (TOML); relative paths are taken from the file's folder. Keys not given keep the
 * defaults of defaultScene(). Unknown keys are rejected, naming the key. */
SceneResult loadScene(const std::filesystem::path &path);

/* A smaller rig (640 x 480 camera, 640 x 360 projector, same field of view) for fast tests. */
RigConfig smallRig();

} // namespace relicscan::sim
