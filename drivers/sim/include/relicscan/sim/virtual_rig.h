#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "relicscan/sim/scene.h"
#include "relicscan/sl/calibration.h"
#include "relicscan/sl/camera_model.h"
#include "relicscan/sl/image.h"
#include "relicscan/sl/pattern_set.h"

namespace relicscan::sim {

class RelicSurface;
class SherdSurface;

/* What stands on the plate for a view: the relic, or the calibration board in its holder, tilted
 * back by boardTiltDeg, its centre at boardOffsetMm on the plate (turntable frame at angle 0) and
 * turned by boardYawDeg about the vertical through that centre; its lowest row of inner corners is
 * always BoardConfig::liftMm above the plate (board frame: origin at the first inner corner, x along
 * a row of corners, y down the board). */
struct Subject {
	enum class Kind { Relic, Board, Label } kind = Kind::Relic;
	double boardTiltDeg = 0.0;
	Eigen::Vector2d boardOffsetMm = Eigen::Vector2d::Zero();
	double boardYawDeg = 0.0;
	/* Kind::Label: the relic on the plate and, held up before it, a card with a printed picture
	 * (a find's label: grey, row 0 at the top) labelWidthMm wide, its centre on the camera's
	 * optical axis labelDistanceMm from the camera, facing it, tilted back by labelTiltDeg about
	 * its horizontal centre line (the card's white and black as the board's). */
	std::shared_ptr<const sl::Image> label;
	double labelWidthMm = 60.0;
	double labelDistanceMm = 250.0;
	double labelTiltDeg = 0.0;
};

/* Sherd: any face of the scene's sherd (SherdConfig); Holder: the block it stands in. */
enum class HitKind : uint8_t { None = 0, RelicSide, RelicLid, Plate, Board, Label, Sherd, Holder };

/* Everything about one view that does not depend on the projected pattern, computed once: per
 * camera pixel the projector coordinates of the surface point it sees, the shading terms, and the
 * truth (the point in the turntable frame). Each pattern frame is then a lookup. */
struct ViewGeometry {
	int width = 0, height = 0;
	double turntableRad = 0.0;
	std::vector<float> u, v;             // projector pixel (NaN where nothing is hit)
	std::vector<float> direct;           // irradiance per unit projector emission x exposure (0 in shadow)
	std::vector<float> grey;             // luminance of the albedo (0 where nothing is hit)
	std::vector<float> specular;         // the relic's specular lobe per unit emission (white; empty: matte)
	std::vector<Eigen::Vector3f> albedo; // linear RGB reflectance
	std::vector<Eigen::Vector3f> point;  // turntable (object) frame, mm
	std::vector<HitKind> hit;
};

/* What the camera is set to for a frame: the exposure time relative to the rig's nominal one
 * (RigConfig::nominalExposureUs) and the analogue gain. */
struct SensorSettings {
	double exposureScale = 1.0;
	double gain = 1.0;
};

class VirtualRig
{
public:
	explicit VirtualRig(const SceneConfig &scene);
	~VirtualRig();

	const SceneConfig &scene() const { return scene_; }
	const RelicSurface &relic() const { return *relic_; }
	/* The scene's sherd (null unless SherdConfig::enabled): it stands on the plate instead of the relic. */
	const SherdSurface *sherd() const { return sherd_.get(); }

	/* Ray casts every camera pixel (parallel over rows). */
	ViewGeometry computeView(double turntableRad, const Subject &subject = {}) const;

	/* A grey camera frame of the projector showing `pattern` (8-bit, projector size): bilinear
	 * lookup, display gamma, Lambertian shading and ambient, defocus blur, shot and read noise,
	 * camera gamma, 8-bit quantisation. seed makes the noise reproducible. */
	sl::Image renderGray(const ViewGeometry &view, const sl::Image &pattern, uint64_t seed) const;
	/* The same in colour (RGB): each channel through the albedo's, with its own noise. */
	sl::Image renderColor(const ViewGeometry &view, const sl::Image &pattern, uint64_t seed) const;
	/* The same at a sensor setting: the signal (electrons) scales with the exposure, the well
	 * clips at full, the gain amplifies signal and noise, the output clips at 255. */
	sl::Image renderGray(const ViewGeometry &view, const sl::Image &pattern, uint64_t seed,
			     const SensorSettings &sensor) const;
	sl::Image renderColor(const ViewGeometry &view, const sl::Image &pattern, uint64_t seed,
			      const SensorSettings &sensor) const;

	/* The board's inner corners in the board frame and, for a view, in the turntable frame. */
	std::vector<Eigen::Vector3d> boardCorners() const;
	sl::Pose turntableFromBoard(const Subject &board) const;
	/* The label card's frame (origin at its centre, x to the right and y down as the camera sees
	 * it, z away from the camera) in the turntable frame at turntable angle 0. */
	sl::Pose worldFromLabel(const Subject &label) const;

	/* Truth: the turntable axis in the camera frame (point at the plate's surface, direction up). */
	Eigen::Vector3d axisPointCamera() const;
	Eigen::Vector3d axisDirectionCamera() const;
	/* Truth: projector from camera. */
	sl::Pose projectorFromCamera() const;
	/* Truth: the whole calibration (for tests that separate reconstruction from calibration). */
	sl::Calibration trueCalibration() const;

private:
	bool castRay(const Eigen::Vector3d &o, const Eigen::Vector3d &d, double tMax, const Subject &subject,
		     const sl::Pose &boardPose, double &t, Eigen::Vector3d &normal, Eigen::Vector3f &albedo,
		     HitKind &kind) const;
	double boardAlbedo(const Eigen::Vector3d &pBoard, double footprint) const;
	bool labelHit(const Eigen::Vector3d &o, const Eigen::Vector3d &d, const Subject &subject, const sl::Pose &labelPose,
		      double &t, Eigen::Vector3d &normal, Eigen::Vector3f &albedo) const;

	SceneConfig scene_;
	std::unique_ptr<RelicSurface> relic_;
	std::unique_ptr<SherdSurface> sherd_;
	std::vector<Eigen::Vector2d> cameraRays_; // undistorted normalised coordinates per pixel
};

/* Renders every frame of a pattern set for one view (frame i with noise seed seed + i). */
std::vector<sl::Image> captureSequence(const VirtualRig &rig, const ViewGeometry &view, const sl::PatternSet &set,
				       uint64_t seed);

/* Pattern options matching the rig's projector (size, display gamma). */
sl::PatternSetOptions rigPatternOptions(const RigConfig &rig, bool rows, int phaseSteps = 4);

} // namespace relicscan::sim
