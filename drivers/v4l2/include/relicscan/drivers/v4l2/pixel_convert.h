#pragma once

#include <cstddef>
#include <cstdint>

#include "relicscan/drivers/image.h"

namespace relicscan::drivers {

/*
 * Converts one captured V4L2 image (GREY, Y16, YUYV, UYVY, NV12, RGB24, BGR24, MJPEG/JPEG) into
 * frame, whose width, height and format are already set (Frame::allocate). YUV is BT.601
 * limited range; grey from colour is the luma. 0, -EINVAL (buffer shorter than the image),
 * -EBADMSG (corrupt JPEG), -ENOTSUP (no such conversion).
 */
int convertV4l2Image(uint32_t fourcc, const uint8_t *data, size_t bytes, uint32_t bytesPerLine,
		     Frame &frame);

} // namespace relicscan::drivers
