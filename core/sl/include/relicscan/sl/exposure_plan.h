#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "relicscan/sl/image.h"
#include "relicscan/sl/pattern_set.h"

namespace relicscan::sl
{

/* A camera setting: exposure time and analogue gain. The signal is taken as proportional to
 * exposureUs * gain (a linear sensor, as structured light runs it). */
struct ExposureSetting {
	double exposureUs = 0.0;
	double gain = 1.0;
	double scale() const { return exposureUs * gain; }
};

struct ExposureLimits {
	double minUs = 50.0;
	double maxUs = 66000.0; // the frame period: a longer exposure lowers the frame rate
	double maxGain = 16.0;
	int saturatedLevel = 250; // DN: a white frame at or above this is clipped
	double targetLevel = 235.0; // DN: where the white frame's 99th percentile is put
};

/* The white and black frames inside the relic's mask. */
struct MaskLevels {
	size_t pixels = 0;
	double whiteP99 = 0.0; // DN
	double saturatedFraction = 0.0; // white >= saturatedLevel
	double lowModulationFraction = 0.0; // white - black < minModulation (and not saturated)
	double modulationP05 = 0.0; // 5th percentile of white - black, DN
};

/* mask: one byte per pixel, non-zero inside (empty: the whole frame). Grey 8-bit frames, one size.
 */
MaskLevels measureMask(const Image &white, const Image &black, const std::vector<uint8_t> &mask,
    int saturatedLevel, int minModulation);

/* The setting for a relative signal scale (exposureUs * gain): the exposure first, then the gain,
 * within the limits. */
ExposureSetting settingForScale(double scale, const ExposureLimits &limits);

/* One metering step: from the levels measured at `current`, the setting that puts the white
 * frame's 99th percentile at the target. done when it is there already (within 8 % below,
 * nothing saturated at p99) or the limits allow no better. A saturated p99 says nothing of how
 * far over it is: the step then divides the signal by 4. */
struct MeterStep {
	ExposureSetting next;
	bool done = false;
};
MeterStep meterStep(
    const ExposureSetting &current, const MaskLevels &levels, const ExposureLimits &limits);

/* HDR by exposure bracketing. */
enum class HdrMode { Auto, Off, Two, Three };
const char *hdrModeName(HdrMode mode);

struct HdrOptions {
	HdrMode mode = HdrMode::Off;
	int minModulation
	    = 40; // DN of white - black below which a pixel is too dark to decode well
	double maxLowFraction
	    = 0.03; // auto: bracket when more of the mask than this is too dark ...
	double maxSaturatedFraction
	    = 0.003; // ... or more than this is saturated at the base exposure
	double maxRatio = 16.0; // between neighbouring brackets
};

/* The exposures to capture each view's patterns at, longest first, and why. One entry: no HDR.
 * The base (metered) exposure is always among them; a longer one lifts the dark part of the mask
 * (its 5th percentile of modulation to minModulation x 2), a shorter one brings the saturated
 * highlights down (by the ratio the longer one used, at least 4). With Two, the one of them the
 * levels need more (dark against saturated fraction); with Three, both. */
struct BracketPlan {
	std::vector<ExposureSetting> exposures;
	size_t base = 0; // index of the metered exposure
	std::string reason;
};
BracketPlan planBrackets(const ExposureSetting &base, const MaskLevels &levels,
    const HdrOptions &options, const ExposureLimits &limits);

/* The frames an exposure other than the base one captures: white, black and the phase frames.
 * The Gray code bits are taken from the base exposure for every pixel: a bit compares a frame
 * with its inverse, which holds where the lit frame is clipped (the unlit one is not) and down to
 * a few DN; the phase needs the levels unclipped and well above the noise. So a second exposure
 * costs 6 of the 28 frames of the 4-step set, not 28. */
std::vector<int> bracketFrames(const PatternSet &set);

/* Per pixel, the longest exposure whose white frame is below saturatedLevel (the shortest where
 * all are). brackets[b][i]: frame i of the pattern set at exposure b, longest first, all grey and
 * one size; a frame left empty in a bracket is the base bracket's. The fused frames carry the
 * chosen exposure's values unscaled: decoding is per pixel and scale-free (the Gray bits compare
 * a frame with its inverse, the phase is a ratio), and its DN thresholds are the noise of the
 * frame that was captured. choice gets the exposure index per pixel. */
void fuseBrackets(const std::vector<std::vector<Image>> &brackets, size_t base, int whiteIndex,
    int saturatedLevel, std::vector<Image> &fused, std::vector<uint8_t> &choice, int guardPx = 4);
/* The same with the saturation tested on saturationWhite[b] (grey, one per bracket, the frames'
 * size; empty: the grey white frames): an RGB camera's white frame as its brightest channel per
 * pixel, since a clipped channel bends the grey (a weighted sum of the channels) before the grey
 * itself reaches saturation, and the colour with it. */
void fuseBrackets(const std::vector<std::vector<Image>> &brackets, size_t base, int whiteIndex,
    int saturatedLevel, const std::vector<const Image *> &saturationWhite, std::vector<Image> &fused,
    std::vector<uint8_t> &choice, int guardPx = 4);

/* A colour (or grey) image per exposure fused by choice, each pixel scaled to the base exposure
 * (scale[b] = base signal / bracket b's signal), so that the colours are those of one exposure. */
Image fuseColour(const std::vector<const Image *> &images, const std::vector<uint8_t> &choice,
    const std::vector<double> &scale);

} // namespace relicscan::sl
