#pragma once

#include <atomic>
#include <chrono>
#include <cstddef>
#include <functional>
#include <vector>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/status.h"
#include "relicscan/drivers/camera.h"
#include "relicscan/drivers/projector.h"
#include "relicscan/drivers/turntable.h"
#include "relicscan/sl/calibration.h"
#include "relicscan/sl/decode.h"
#include "relicscan/sl/exposure_plan.h"
#include "relicscan/sl/merge_views.h"
#include "relicscan/sl/pattern_set.h"
#include "relicscan/sl/reflectance.h"

namespace relicscan::station {

/* The devices a scan drives (not owned; not yet opened or enabled: the session does that and puts
 * them back at the end, also on failure). Real, sim or mock: the same loop. */
struct ScanDevices {
	drivers::Turntable &turntable;
	drivers::Projector &projector;
	drivers::Camera &camera;
};

struct ScanSessionOptions {
	int views = 24;              // view k at 2 pi k / views from home
	bool home = true;            // seek the home switch first
	/* What the camera is asked for; its size must be the calibration's. Rgb8 gives coloured
	 * points (patterns are decoded on the luminance), Grey8 grey ones. */
	drivers::CameraFormat cameraFormat{1280, 960, drivers::PixelFormat::Rgb8, 15.0};
	int64_t grabTimeoutNs = 5'000'000'000;
	bool overlap = true;         // reconstruct view k on a worker thread while view k+1 is captured
	sl::DecodeOptions decode;
	sl::MergeOptions crop;       // per view: plate and background crop, voxel size
	/* The points' colour as the surface's reflectance (white - black with the projector's
	 * irradiance divided out, the calibration's white balance) and a blending weight per point
	 * (frontal, well exposed) that the merge's voxels average with; false: the white frame as
	 * captured, every view alike. reflectanceOptions.gamma is taken from decode.gamma. */
	bool reflectance = true;
	sl::ReflectanceOptions reflectanceOptions;
	/* Called after each view is reconstructed (from the worker thread when overlapping). */
	std::function<void(int done, int total)> progress;
	/* Called from the calling thread as the capture goes: "homing", "capturing" (view = the view
	 * about to be captured, 0-based), "reconstructing" (the last views' reconstruction after the
	 * last frame). */
	std::function<void(const char *stage, int view, int views)> stage;
	/* Set from any thread to stop the scan: checked before every move and every pattern (the
	 * caller also stops the turntable, which ends a running move); the scan then returns
	 * cancelledStatus("scan") with the devices put back (projector blanked, motor off). */
	const std::atomic<bool> *cancel = nullptr;
	/* When set, each view's outliers are removed (crop's outlier options) and the view is folded
	 * into it as soon as it is reconstructed (on the worker, while the next view is captured), and
	 * the view's own cloud is let go: after the last frame only the merge's averages are left. */
	sl::VoxelMerger *merger = nullptr;
	/* Exposure per relic: at the scan's start, at view 0, with the camera in manual, the white and
	 * black frames are measured inside the relic's mask and the exposure (then the gain) that puts
	 * the white frame's 99th percentile just under saturation is locked for the scan. Off: the
	 * camera keeps the controls it was opened with. */
	bool meterExposure = false;
	double startExposureUs = 10000.0; // metering's first setting
	sl::ExposureLimits exposureLimits;
	/* HDR by exposure bracketing over the metered exposure (Off unless asked). */
	sl::HdrOptions hdr;
};

/* What the metering chose (ScanSessionResult::exposure). */
struct ExposureReport {
	bool metered = false;              // false: nothing decoded on the relic, the first setting kept
	sl::ExposureSetting base;          // locked for the scan
	sl::MaskLevels levels;             // at the base, inside the mask
	sl::BracketPlan brackets;          // the exposures of each view, longest first
	int meteringFrames = 0;            // frames the metering grabbed
	double meteringMs = 0.0;
	drivers::CameraControls readBack;  // as the camera reports them after the lock
};

/* One view, reconstructed: turntable frame, cropped and voxel-averaged. */
struct ScanView {
	int index = 0;
	double turntableRad = 0.0; // where the table actually stood (its microstep position)
	size_t validPixels = 0;
	size_t points = 0;         // triangulated, before cropping
	size_t keptPoints = 0;     // after cropping and voxels
	cloud::PointCloud cloud;   // empty when folded into options.merger
};

/* One view's reconstruction stage by stage (the worker's clock). */
struct ViewStageTimings {
	double decodeMs = 0.0;
	double triangulateMs = 0.0;
	double cropVoxelsMs = 0.0; // turntable frame, crop, voxels
	double outliersMs = 0.0;
	double foldMs = 0.0;       // into the merge's voxel grid
};

struct ScanSessionTimings {
	double captureMs = 0.0;     // turning, showing and grabbing (calling thread)
	double bracketsMs = 0.0;    // of which the other exposures of HDR, and their fusion
	double waitMs = 0.0;        // capture waiting for the worker to take a view
	double decodeMs = 0.0;      // worker
	double triangulateMs = 0.0; // worker: triangulation, turntable frame, crop, voxels
	double loopMs = 0.0;        // first move to last view reconstructed
	/* Capture and reconstruction running at the same time: capture + decode + triangulate - loop. */
	double overlapMs = 0.0;
	double lastViewMs = 0.0;    // from the last frame until its view was reconstructed (the worker's tail)
	ViewStageTimings lastView;  // the last view reconstructed, stage by stage
};

struct ScanSessionResult {
	Status status;
	std::vector<ScanView> views; // in capture order
	ScanSessionTimings timings;
	int framesPerView = 0;       // the pattern set's
	int framesGrabbedPerView = 0; // with HDR's other exposures
	int peakViewsHeld = 0;       // views whose frames were in memory at once (at most 2)
	drivers::CameraFormat cameraFormat; // as granted
	std::chrono::steady_clock::time_point lastFrame; // when the last pattern's frame came
	ExposureReport exposure;
};

/* A camera frame as the decoder's grey image (luminance of RGB, rounded: (299 R + 587 G + 114 B)
 * / 1000) and, when asked, as the colour image kept for the points (RGB as captured, or the grey).
 * Other pixel formats: InvalidArgument naming the format; data shorter than stride x height:
 * Internal. */
Status frameToImages(const drivers::Frame &f, sl::Image &grey, sl::Image *colour);

/* A job stopped on request. Status has no code of its own for it (core's codes say what is wrong
 * with data); isCancelled() tells it from a failure. */
Status cancelledStatus(const std::string &what);
bool isCancelled(const Status &status);

/* For each view: turn the table there (and wait), for each pattern show it and grab the first frame
 * exposed after it reached the screen, then decode, triangulate by column planes, move the points
 * into the turntable frame, crop and voxelise. A device failure ends the scan with a Status naming
 * the device, the call and the driver's reason. */
ScanSessionResult runScanSession(const ScanDevices &devices, const sl::PatternSet &patterns,
				 const sl::Calibration &calibration, const ScanSessionOptions &options);

} // namespace relicscan::station
