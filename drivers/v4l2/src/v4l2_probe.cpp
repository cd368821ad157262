#include "relicscan/drivers/v4l2/v4l2_probe.h"

#include <algorithm>
#include <cerrno>
#include <cstring>

#include <linux/videodev2.h>

namespace relicscan::drivers {

int enumerateV4l2Formats(V4l2Io &io, int fd, const CameraFormat &hint,
			 std::vector<V4l2SizeOption> &options)
{
	for (uint32_t fi = 0;; ++fi) {
		v4l2_fmtdesc desc{};
		desc.index = fi;
		desc.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
		int ret = io.ioctl(fd, VIDIOC_ENUM_FMT, &desc);
		if (ret == -EINVAL)
			break;
		if (ret < 0)
			return ret;
		std::vector<std::pair<uint32_t, uint32_t>> sizes;
		for (uint32_t si = 0;; ++si) {
			v4l2_frmsizeenum fs{};
			fs.index = si;
			fs.pixel_format = desc.pixelformat;
			if (io.ioctl(fd, VIDIOC_ENUM_FRAMESIZES, &fs) < 0)
				break;
			if (fs.type == V4L2_FRMSIZE_TYPE_DISCRETE) {
				sizes.push_back({fs.discrete.width, fs.discrete.height});
				continue;
			}
			/* Stepwise / continuous: the largest, and the request snapped into range. */
			const auto &sw = fs.stepwise;
			auto snap = [](uint32_t v, uint32_t lo, uint32_t hi, uint32_t step) {
				v = std::clamp(v, lo, hi);
				if (step > 1)
					v = lo + (v - lo) / step * step;
				return v;
			};
			sizes.push_back({sw.max_width, sw.max_height});
			sizes.push_back({snap(hint.width, sw.min_width, sw.max_width, sw.step_width),
					 snap(hint.height, sw.min_height, sw.max_height,
					      sw.step_height)});
			break;
		}
		if (sizes.empty()) {
			/* No ENUM_FRAMESIZES (some drivers, e.g. older bridges and loopback devices): ask what
			 * the driver would make of the request (TRY_FMT), and what it has set now (G_FMT). */
			v4l2_format tf{};
			tf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
			tf.fmt.pix.pixelformat = desc.pixelformat;
			tf.fmt.pix.width = hint.width;
			tf.fmt.pix.height = hint.height;
			tf.fmt.pix.field = V4L2_FIELD_NONE;
			if (io.ioctl(fd, VIDIOC_TRY_FMT, &tf) == 0 && tf.fmt.pix.pixelformat == desc.pixelformat &&
			    tf.fmt.pix.width && tf.fmt.pix.height)
				sizes.push_back({tf.fmt.pix.width, tf.fmt.pix.height});
			v4l2_format gf{};
			gf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
			if (io.ioctl(fd, VIDIOC_G_FMT, &gf) == 0 && gf.fmt.pix.pixelformat == desc.pixelformat &&
			    gf.fmt.pix.width && gf.fmt.pix.height &&
			    std::find(sizes.begin(), sizes.end(), std::make_pair(gf.fmt.pix.width, gf.fmt.pix.height)) ==
				    sizes.end())
				sizes.push_back({gf.fmt.pix.width, gf.fmt.pix.height});
		}
		for (const auto &[w, h] : sizes) {
			V4l2SizeOption o;
			o.fourcc = desc.pixelformat;
			o.width = w;
			o.height = h;
			for (uint32_t ii = 0;; ++ii) {
				v4l2_frmivalenum iv{};
				iv.index = ii;
				iv.pixel_format = desc.pixelformat;
				iv.width = w;
				iv.height = h;
				if (io.ioctl(fd, VIDIOC_ENUM_FRAMEINTERVALS, &iv) < 0)
					break;
				if (iv.type == V4L2_FRMIVAL_TYPE_DISCRETE) {
					if (iv.discrete.numerator)
						o.fps.push_back(double(iv.discrete.denominator) /
								iv.discrete.numerator);
					continue;
				}
				const auto &s = iv.stepwise;
				if (s.min.numerator && s.max.numerator) {
					const double fast = double(s.min.denominator) / s.min.numerator;
					const double slow = double(s.max.denominator) / s.max.numerator;
					o.fps.push_back(fast);
					o.fps.push_back(slow);
					if (hint.fps < fast && hint.fps > slow)
						o.fps.push_back(hint.fps);
				}
				break;
			}
			options.push_back(std::move(o));
		}
	}
	return 0;
}

std::vector<V4l2DeviceInfo> probeV4l2Devices(V4l2Io &io)
{
	std::vector<V4l2DeviceInfo> out;
	for (const auto &path : io.listDevices()) {
		V4l2DeviceInfo info;
		info.path = path;
		int fd = io.open(path);
		if (fd < 0) {
			info.error = errorName(fd);
			out.push_back(std::move(info));
			continue;
		}
		v4l2_capability cap{};
		if (int ret = io.ioctl(fd, VIDIOC_QUERYCAP, &cap); ret < 0) {
			info.error = "VIDIOC_QUERYCAP: " + errorName(ret);
			io.close(fd);
			out.push_back(std::move(info));
			continue;
		}
		auto str = [](const uint8_t *s, size_t n) {
			return std::string(reinterpret_cast<const char *>(s),
					   strnlen(reinterpret_cast<const char *>(s), n));
		};
		info.driver = str(cap.driver, sizeof(cap.driver));
		info.card = str(cap.card, sizeof(cap.card));
		info.bus = str(cap.bus_info, sizeof(cap.bus_info));
		const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps
										   : cap.capabilities;
		info.capture = (caps & V4L2_CAP_VIDEO_CAPTURE) && (caps & V4L2_CAP_STREAMING);
		if (info.capture) {
			if (int ret = enumerateV4l2Formats(io, fd, CameraFormat{}, info.formats); ret < 0)
				info.error = "enumerating formats: " + errorName(ret);
			v4l2_queryctrl q{};
			q.id = V4L2_CTRL_FLAG_NEXT_CTRL;
			while (io.ioctl(fd, VIDIOC_QUERYCTRL, &q) == 0) {
				if (!(q.flags & V4L2_CTRL_FLAG_DISABLED) && q.type != V4L2_CTRL_TYPE_CTRL_CLASS) {
					V4l2ControlInfo c;
					c.id = q.id;
					c.name = str(q.name, sizeof(q.name));
					c.minimum = q.minimum;
					c.maximum = q.maximum;
					c.step = q.step;
					c.defaultValue = q.default_value;
					v4l2_control v{};
					v.id = q.id;
					c.readable = io.ioctl(fd, VIDIOC_G_CTRL, &v) == 0;
					c.value = v.value;
					info.controls.push_back(std::move(c));
				}
				q.id |= V4L2_CTRL_FLAG_NEXT_CTRL;
			}
		}
		io.close(fd);
		out.push_back(std::move(info));
	}
	return out;
}

} // namespace relicscan::drivers
