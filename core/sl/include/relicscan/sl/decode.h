#pragma once

#include <cstdint>
#include <vector>

#include "relicscan/common/status.h"
#include "relicscan/sl/image.h"
#include "relicscan/sl/pattern_set.h"

namespace relicscan::sl {

/* Why a camera pixel has no projector coordinate. */
enum class PixelState : uint8_t {
	Valid = 0,
	Shadow,      // white - black below minContrast: the projector does not reach it
	LowContrast, // phase modulation too weak, or white saturated
	Ambiguous,   // a Gray bit too close to its inverse, or Gray code and phase disagree
	OutOfRange,  // decoded a code beyond the projector's width or height
	Edge,        // next to a jump of the code: a depth edge, where pixels mix two surfaces
};

struct DecodeOptions {
	int minContrast = 12;        // DN, white - black
	int minBitDifference = 3;    // DN, |pattern - inverse| below this makes a bit ambiguous ...
	double minBitFraction = 0.05; // ... and so does below this fraction of (white - black) (Gray code alone)
	double minModulation = 0.25; // phase amplitude as a fraction of (white - black) / 2
	/* The camera's response: linear = 255 * (value / 255)^gamma; phase frames are linearised with
	 * it (Gray bits compare a frame with its inverse and do not need it). */
	double gamma = 1.0;
	bool rejectSaturated = true; // white == 255 is LowContrast (phase would be clipped)
	/* A valid pixel whose column (or row) differs from a valid 4-neighbour's by more than this is
	 * on a depth edge and is dropped; 0 keeps them. */
	double maxNeighbourJump = 3.0;
};

/* Per camera pixel, row-major like the frames. column/row are continuous projector pixel
 * coordinates (OpenCV convention, pixel centres at integers): integers with Gray code alone,
 * sub-pixel with phase shift. Invalid pixels hold NaN. */
struct DecodeResult {
	Status status;
	int width = 0;
	int height = 0;
	std::vector<float> column;
	std::vector<float> row;        // empty unless the pattern set codes rows
	std::vector<float> confidence; // 0..1: weakest bit contrast or phase modulation, relative
	std::vector<uint8_t> state;    // PixelState
	size_t validCount = 0;

	bool valid(size_t i) const { return state[i] == static_cast<uint8_t>(PixelState::Valid); }
};

/* Decodes one view: frames[i] is the camera image of pattern i of set (all grey, one size).
 * Whole-image and vectorised: rows in parallel, each row a sequence of loops over contiguous
 * arrays. */
DecodeResult decode(const PatternSet &set, const std::vector<const Image *> &frames,
		    const DecodeOptions &options = {});
DecodeResult decode(const PatternSet &set, const std::vector<Image> &frames, const DecodeOptions &options = {});
/* The same into an earlier result, reusing its memory (one view after another). */
void decodeInto(const PatternSet &set, const std::vector<const Image *> &frames, const DecodeOptions &options,
		DecodeResult &result);

} // namespace relicscan::sl
