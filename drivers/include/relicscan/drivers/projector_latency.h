#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "relicscan/drivers/camera.h"
#include "relicscan/drivers/projector.h"

namespace relicscan::drivers {

/*
 * How long after the time Projector::show() gives (the flip's vblank) the light reaches what the
 * camera sees: a frame takes a refresh to scan out, and projectors add an input lag of their own
 * (one to several frames). A frame whose exposure began between the vblank and the light is
 * partly exposed under the previous pattern. The station measures this once per rig and stores
 * it with its calibration, then calls projector.setLatencyNs(result.latencyNs) before scanning.
 *
 * Each trial shows black until the camera's level has settled, then white, and grabs every frame
 * after it: the first frame that is fully lit (every row of a rolling shutter started exposing
 * after the light came) began at most latencyNs after the flip; the one before it, which was
 * not, began before the light. Trials start at different phases of the camera's frames.
 *
 * A projector's latency jitters (its input lag is not always the same number of its own frames,
 * its scaler's buffering varies), often by less than a camera period, so the trials' bounds need
 * not agree on one value. latencyNs is a bound that holds for every trial: the largest per-trial
 * upper bound, plus marginNs (for the jitter the trials did not catch and the litFraction of an
 * exposure). lowerNs is the smallest per-trial lower bound (the light came no earlier than this
 * in any trial); jitterNs how much the latency varied at least (the largest lower bound less the
 * smallest upper bound, when positive: no single latency fits every trial). The station stores
 * the three with its calibration.
 *
 * The camera must be open and streaming with a manual exposure (auto exposure would chase the
 * white); the projector open. Aim the camera at something the projector lights (the plate).
 */
struct ProjectorLatencyOptions {
	int trials = 5;
	int64_t settleNs = 300'000'000;   // black shown this long before white
	int64_t maxLatencyNs = 500'000'000; // no fully lit frame within this after white: failure
	int64_t grabTimeoutNs = 2'000'000'000;
	/* "Fully lit": the darkest row at least this far from black towards white; the light may
	 * then have come (1 - litFraction) of an exposure after the frame began. */
	double litFraction = 0.98;
	double minContrast = 20.0; // white - black in grey levels, else the camera does not see it
	int64_t marginNs = 1'000'000; // added to the largest upper bound
};

struct ProjectorLatencyResult {
	int status = 0;        // 0, or a negative errno (-ETIMEDOUT: no lit frame; -EIO: no contrast)
	std::string message;   // why not, in one line
	int64_t latencyNs = 0; // add to show()'s time: frames exposed from then on see the new image
			       // in every trial (the largest upper bound + marginNs)
	int64_t lowerNs = 0;   // the light came no earlier than this after the flip, in any trial
	int64_t jitterNs = 0;  // the latency varied by at least this across the trials
	bool consistent = true; // one latency fits every trial's bounds (jitterNs == 0)
	double blackLevel = 0.0;
	double whiteLevel = 0.0;
	std::vector<int64_t> upperNs; // per trial: the first fully lit frame began this long after the flip
	std::vector<int64_t> trialLowerNs; // per trial: the frame before it, which was not lit, began this long after
};

ProjectorLatencyResult measureProjectorLatency(Projector &projector, Camera &camera,
					       const ProjectorLatencyOptions &options = {});

} // namespace relicscan::drivers
