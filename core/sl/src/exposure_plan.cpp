#include "relicscan/sl/exposure_plan.h"

#include <algorithm>
#include <array>
#include <cmath>

namespace relicscan::sl
{

namespace
{

/* The value below which a fraction q of a histogram's count lies. */
double percentile(const std::array<size_t, 512> &hist, size_t count, double q, int offset)
{
	if (count == 0)
		return 0.0;
	const size_t rank = static_cast<size_t>(std::floor(q * static_cast<double>(count - 1)));
	size_t seen = 0;
	for (size_t v = 0; v < hist.size(); ++v) {
		seen += hist[v];
		if (seen > rank)
			return static_cast<double>(static_cast<int>(v) - offset);
	}
	return static_cast<double>(static_cast<int>(hist.size()) - 1 - offset);
}

} // namespace

MaskLevels measureMask(const Image &white, const Image &black, const std::vector<uint8_t> &mask,
    int saturatedLevel, int minModulation)
{
	MaskLevels m;
	if (white.channels != 1 || black.channels != 1 || white.width != black.width
	    || white.height != black.height)
		return m;
	const size_t n = white.pixels();
	const bool all = mask.size() != n;
	std::array<size_t, 512> whiteHist {}, modHist {};
	size_t saturated = 0, low = 0;
	for (size_t i = 0; i < n; ++i) {
		if (!all && !mask[i])
			continue;
		const int w = white.data[i], b = black.data[i];
		++m.pixels;
		++whiteHist[static_cast<size_t>(w)];
		++modHist[static_cast<size_t>(w - b + 255)];
		if (w >= saturatedLevel)
			++saturated;
		else if (w - b < minModulation)
			++low;
	}
	if (m.pixels == 0)
		return m;
	m.whiteP99 = percentile(whiteHist, m.pixels, 0.99, 0);
	m.modulationP05 = percentile(modHist, m.pixels, 0.05, 255);
	m.saturatedFraction = static_cast<double>(saturated) / static_cast<double>(m.pixels);
	m.lowModulationFraction = static_cast<double>(low) / static_cast<double>(m.pixels);
	return m;
}

ExposureSetting settingForScale(double scale, const ExposureLimits &limits)
{
	ExposureSetting s;
	s.exposureUs = std::clamp(scale, limits.minUs, limits.maxUs);
	s.gain = std::clamp(scale / s.exposureUs, 1.0, limits.maxGain);
	return s;
}

MeterStep meterStep(
    const ExposureSetting &current, const MaskLevels &levels, const ExposureLimits &limits)
{
	MeterStep r;
	const double sc = current.scale();
	if (levels.pixels == 0 || levels.whiteP99 >= limits.saturatedLevel) {
		r.next = settingForScale(sc / 4.0, limits);
		r.done = r.next.scale() >= sc; // at the shortest already
		return r;
	}
	const double want = sc * limits.targetLevel / std::max(levels.whiteP99, 1.0);
	r.next = settingForScale(want, limits);
	const bool there = levels.whiteP99 >= 0.92 * limits.targetLevel;
	const bool stuck = std::fabs(r.next.scale() - sc) <= 1e-6 * sc; // the limits allow no more
	r.done = there || stuck;
	if (r.done)
		r.next = current;
	return r;
}

const char *hdrModeName(HdrMode mode)
{
	switch (mode) {
	case HdrMode::Auto:
		return "auto";
	case HdrMode::Off:
		return "off";
	case HdrMode::Two:
		return "2";
	case HdrMode::Three:
		return "3";
	}
	return "?";
}

BracketPlan planBrackets(const ExposureSetting &base, const MaskLevels &levels,
    const HdrOptions &options, const ExposureLimits &limits)
{
	BracketPlan p;
	p.exposures = {base};
	p.base = 0;
	if (options.mode == HdrMode::Off) {
		p.reason = "off";
		return p;
	}
	const bool dark = levels.lowModulationFraction > options.maxLowFraction;
	const bool bright = levels.saturatedFraction > options.maxSaturatedFraction;
	if (options.mode == HdrMode::Auto && !dark && !bright) {
		p.reason = "not needed";
		return p;
	}
	/* The ratio that lifts the 5th percentile of modulation to twice the minimum. */
	const double lift
	    = std::clamp(2.0 * options.minModulation / std::max(levels.modulationP05, 1.0), 4.0,
		options.maxRatio);
	const ExposureSetting longer = settingForScale(base.scale() * lift, limits);
	const ExposureSetting shorter = settingForScale(base.scale() / lift, limits);
	const bool canLonger = longer.scale() > base.scale() * 1.5;
	const bool canShorter = shorter.scale() < base.scale() / 1.5;
	bool addLonger = false, addShorter = false;
	if (options.mode == HdrMode::Three) {
		addLonger = canLonger;
		addShorter = canShorter;
	} else if (dark && (!bright || levels.lowModulationFraction >= levels.saturatedFraction)) {
		addLonger = canLonger;
	} else if (bright) {
		addShorter = canShorter;
	} else {
		addLonger = canLonger; // 2 asked, nothing wrong: the dark end gains most
	}
	if (addLonger) {
		p.exposures.insert(p.exposures.begin(), longer);
		p.base = 1;
	}
	if (addShorter)
		p.exposures.push_back(shorter);
	p.reason = p.exposures.size() == 1
	    ? "no room in the exposure limits"
	    : std::string(dark ? "dark" : "") + (dark && bright ? " and " : "")
		+ (bright ? "saturated" : "") + (!dark && !bright ? "asked" : "");
	return p;
}

std::vector<int> bracketFrames(const PatternSet &set)
{
	std::vector<int> out;
	for (int i = 0; i < set.frameCount(); ++i) {
		const FrameKind k = set.frame(i).kind;
		if (k == FrameKind::White || k == FrameKind::Black || k == FrameKind::ColumnPhase
		    || k == FrameKind::RowPhase)
			out.push_back(i);
	}
	return out;
}

void fuseBrackets(const std::vector<std::vector<Image>> &brackets, size_t base, int whiteIndex,
    int saturatedLevel, std::vector<Image> &fused, std::vector<uint8_t> &choice, int guardPx)
{
	fuseBrackets(brackets, base, whiteIndex, saturatedLevel, {}, fused, choice, guardPx);
}

void fuseBrackets(const std::vector<std::vector<Image>> &brackets, size_t base, int whiteIndex,
    int saturatedLevel, const std::vector<const Image *> &saturationWhite, std::vector<Image> &fused,
    std::vector<uint8_t> &choice, int guardPx)
{
	fused.clear();
	choice.clear();
	if (brackets.empty() || base >= brackets.size() || whiteIndex < 0
	    || static_cast<size_t>(whiteIndex) >= brackets[base].size())
		return;
	const size_t nb = brackets.size(), nf = brackets[base].size();
	const size_t n = brackets[base][static_cast<size_t>(whiteIndex)].pixels();
	for (const auto &b : brackets)
		if (b.size() != nf || b[static_cast<size_t>(whiteIndex)].pixels() != n)
			return;
	if (!saturationWhite.empty()) {
		if (saturationWhite.size() != nb)
			return;
		for (const Image *im : saturationWhite)
			if (!im || im->channels != 1 || im->pixels() != n)
				return;
	}
	/* Per exposure, the pixels near a saturated one (a square of guardPx, rows then columns).
	 */
	const int w = brackets[base][static_cast<size_t>(whiteIndex)].width,
		  h = static_cast<int>(n) / std::max(w, 1);
	std::vector<std::vector<uint8_t>> clipped(nb);
	for (size_t b = 0; b < nb; ++b) {
		const uint8_t *white = saturationWhite.empty()
		    ? brackets[b][static_cast<size_t>(whiteIndex)].data.data()
		    : saturationWhite[b]->data.data();
		std::vector<uint8_t> rowPass(n, 0), &out = clipped[b];
		out.assign(n, 0);
		for (int y = 0; y < h; ++y)
			for (int x = 0; x < w; ++x)
				if (white[static_cast<size_t>(y) * w + x] >= saturatedLevel)
					for (int dx = std::max(0, x - guardPx);
					     dx <= std::min(w - 1, x + guardPx); ++dx)
						rowPass[static_cast<size_t>(y) * w + dx] = 1;
		for (int y = 0; y < h; ++y)
			for (int x = 0; x < w; ++x)
				if (rowPass[static_cast<size_t>(y) * w + x])
					for (int dy = std::max(0, y - guardPx);
					     dy <= std::min(h - 1, y + guardPx); ++dy)
						out[static_cast<size_t>(dy) * w + x] = 1;
	}
	choice.assign(n, static_cast<uint8_t>(nb - 1));
	for (size_t i = 0; i < n; ++i)
		for (size_t b = 0; b < nb; ++b)
			if (!clipped[b][i]) {
				choice[i] = static_cast<uint8_t>(b);
				break;
			}
	fused.resize(nf);
	for (size_t f = 0; f < nf; ++f) {
		fused[f] = brackets[base][f];
		uint8_t *out = fused[f].data.data();
		for (size_t b = 0; b < nb; ++b) {
			if (b == base || brackets[b][f].pixels() != n)
				continue;
			const uint8_t *src = brackets[b][f].data.data();
			for (size_t i = 0; i < n; ++i)
				if (choice[i] == b)
					out[i] = src[i];
		}
	}
}

Image fuseColour(const std::vector<const Image *> &images, const std::vector<uint8_t> &choice,
    const std::vector<double> &scale)
{
	if (images.empty() || images.size() != scale.size())
		return {};
	const Image &first = *images[0];
	Image out(first.width, first.height, first.channels);
	const size_t n = first.pixels(), c = static_cast<size_t>(first.channels);
	for (size_t i = 0; i < n; ++i) {
		const size_t b
		    = i < choice.size() ? std::min<size_t>(choice[i], images.size() - 1) : 0;
		const uint8_t *src = images[b]->data.data() + i * c;
		for (size_t k = 0; k < c; ++k)
			out.data[i * c + k]
			    = static_cast<uint8_t>(std::min(255.0, std::round(src[k] * scale[b])));
	}
	return out;
}

} // namespace relicscan::sl
