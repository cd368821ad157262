#include "relicscan/drivers/v4l2/mjpeg_decoder.h"

#include <cerrno>
#include <csetjmp>
#include <cstdio>
#include <vector>

#include <jpeglib.h>
// after jpeglib.h: the message codes
#include <jerror.h>

namespace relicscan::drivers {

namespace {

struct ErrorManager {
	jpeg_error_mgr pub;
	std::jmp_buf jump;
	char message[JMSG_LENGTH_MAX];        // the error, or the first data-losing warning
	char harmlessMessage[JMSG_LENGTH_MAX]; // the first warning that leaves the pixels whole
	long lossy;
	long harmless;
};

extern "C" void onJpegError(j_common_ptr cinfo)
{
	auto *err = reinterpret_cast<ErrorManager *>(cinfo->err);
	(*cinfo->err->format_message)(cinfo, err->message);
	std::longjmp(err->jump, 1);
}

/* Warnings (level -1) are how libjpeg reports a stream that it decodes anyway. Those that mean
 * data is missing or wrong (a truncated transfer: "Premature end of JPEG file" and a grey fill;
 * a bad entropy code; a lost restart marker) make the frame unusable; the others do not touch
 * the pixels: "extraneous bytes before marker", which some UVC cameras (the Logitech C270) raise
 * on every frame, an unknown JFIF revision or Adobe transform code, a bad ICC profile. The first
 * warning of each kind is kept for the message. */
bool losesData(int code)
{
	switch (code) {
	case JWRN_JPEG_EOF:
	case JWRN_HIT_MARKER:
	case JWRN_HUFF_BAD_CODE:
	case JWRN_ARITH_BAD_CODE:
	case JWRN_MUST_RESYNC:
	case JWRN_BOGUS_PROGRESSION:
	case JWRN_NOT_SEQUENTIAL:
		return true;
	default:
		return false;
	}
}

extern "C" void onJpegMessage(j_common_ptr cinfo, int level)
{
	if (level >= 0)
		return;
	auto *err = reinterpret_cast<ErrorManager *>(cinfo->err);
	err->pub.num_warnings++;
	if (losesData(err->pub.msg_code)) {
		if (err->lossy++ == 0)
			(*cinfo->err->format_message)(cinfo, err->message);
	} else if (err->harmless++ == 0) {
		(*cinfo->err->format_message)(cinfo, err->harmlessMessage);
	}
}

/* Plain C-style body: nothing with a destructor lives across the setjmp. */
int decodeInto(const uint8_t *data, size_t size, uint8_t *out, uint32_t stride, uint32_t width,
	       uint32_t height, bool grey, char *why, size_t whyLen)
{
	jpeg_decompress_struct cinfo;
	ErrorManager err;
	cinfo.err = jpeg_std_error(&err.pub);
	err.pub.error_exit = onJpegError;
	err.pub.emit_message = onJpegMessage;
	err.message[0] = 0;
	err.harmlessMessage[0] = 0;
	err.lossy = err.harmless = 0;
	if (setjmp(err.jump)) {
		std::snprintf(why, whyLen, "%s", err.message);
		jpeg_destroy_decompress(&cinfo);
		return -EBADMSG;
	}
	jpeg_create_decompress(&cinfo);
	jpeg_mem_src(&cinfo, data, (unsigned long)size);
	jpeg_read_header(&cinfo, TRUE);
	cinfo.out_color_space = grey ? JCS_GRAYSCALE : JCS_RGB;
	cinfo.dct_method = JDCT_ISLOW;
	jpeg_start_decompress(&cinfo);
	if (cinfo.output_width != width || cinfo.output_height != height ||
	    cinfo.output_components != (grey ? 1 : 3)) {
		std::snprintf(why, whyLen, "JPEG is %ux%u, the frame %ux%u", cinfo.output_width,
			      cinfo.output_height, width, height);
		jpeg_destroy_decompress(&cinfo);
		return -EBADMSG;
	}
	while (cinfo.output_scanline < cinfo.output_height) {
		JSAMPROW row = out + size_t(cinfo.output_scanline) * stride;
		jpeg_read_scanlines(&cinfo, &row, 1);
	}
	jpeg_finish_decompress(&cinfo);
	const long lossy = err.lossy;
	const long harmless = err.harmless;
	jpeg_destroy_decompress(&cinfo);
	if (lossy > 0) {
		std::snprintf(why, whyLen, "corrupt JPEG (%ld data-losing warnings, the first: %s)", lossy,
			      err.message);
		return -EBADMSG;
	}
	if (harmless > 0)
		std::snprintf(why, whyLen, "%ld harmless warnings, the first: %s", harmless, err.harmlessMessage);
	return 0;
}

} // namespace

int decodeJpeg(const uint8_t *data, size_t size, Frame &frame, std::string *why)
{
	char message[JMSG_LENGTH_MAX + 64] = {0};
	if (!data || size < 4 || data[0] != 0xff || data[1] != 0xd8) {
		if (why)
			*why = "not a JPEG (no SOI marker)";
		return -EBADMSG;
	}
	int ret;
	if (frame.format == PixelFormat::Grey16) {
		std::vector<uint8_t> grey(size_t(frame.width) * frame.height);
		ret = decodeInto(data, size, grey.data(), frame.width, frame.width, frame.height, true,
				 message, sizeof(message));
		if (ret == 0)
			for (uint32_t y = 0; y < frame.height; ++y) {
				auto *dst = reinterpret_cast<uint16_t *>(frame.row(y));
				for (uint32_t x = 0; x < frame.width; ++x)
					dst[x] = uint16_t(grey[size_t(y) * frame.width + x] * 257);
			}
	} else {
		ret = decodeInto(data, size, frame.data.data(), frame.stride, frame.width, frame.height,
				 frame.format == PixelFormat::Grey8, message, sizeof(message));
	}
	if (why)
		*why = message; // on success: the harmless warnings, if any
	return ret;
}

} // namespace relicscan::drivers
