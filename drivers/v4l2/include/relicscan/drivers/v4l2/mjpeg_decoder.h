#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "relicscan/drivers/image.h"

namespace relicscan::drivers {

/*
 * Decodes a JPEG (an MJPEG frame; tables missing from UVC frames are libjpeg-turbo's defaults)
 * into frame (Grey8 or Rgb8, its size already set: the JPEG must match it). 0 or -EBADMSG, with
 * libjpeg's message in *why when given.
 */
int decodeJpeg(const uint8_t *data, size_t size, Frame &frame, std::string *why = nullptr);

} // namespace relicscan::drivers
