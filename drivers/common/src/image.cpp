#include "relicscan/drivers/image.h"

namespace relicscan::drivers {

const char *pixelFormatName(PixelFormat format)
{
	switch (format) {
	case PixelFormat::Grey8:
		return "grey8";
	case PixelFormat::Grey16:
		return "grey16";
	case PixelFormat::Rgb8:
		return "rgb8";
	}
	return "?";
}

size_t bytesPerPixel(PixelFormat format)
{
	switch (format) {
	case PixelFormat::Grey8:
		return 1;
	case PixelFormat::Grey16:
		return 2;
	case PixelFormat::Rgb8:
		return 3;
	}
	return 1;
}

void Frame::allocate(uint32_t w, uint32_t h, PixelFormat f)
{
	width = w;
	height = h;
	format = f;
	stride = uint32_t(w * bytesPerPixel(f));
	data.resize(size_t(stride) * h);
}

} // namespace relicscan::drivers
