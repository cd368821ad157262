/* libFuzzer target: bytes as one client connection's input through the daemon's HTTP front
 * (station/src/http_connection.cpp: the head and body bounds, chunked decoding, the framing
 * rules) and cpp-httplib's parsing and routing of what the front lets through, on routes with the
 * API's patterns; the file route checks ranges (checkRanges) and asserts what a range must be.
 * Built with clang only (tests/fuzz/CMakeLists.txt); a crash, a sanitizer report or an assertion
 * is a failure. */
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <regex>
#include <string>

#include <nlohmann/json.hpp>

#include "http_connection.h"
#include "relicscan/common/log.h"

#include <httplib.h>

using namespace relicscan;
using namespace relicscan::station;

namespace
{

constexpr uint64_t kFileSize = 1000;

[[noreturn]] void fail(const char *what, const std::string &detail)
{
	std::fprintf(stderr, "http_fuzz: %s: %s\n", what, detail.c_str());
	std::abort();
}

httplib::Server &server()
{
	static httplib::Server *s = [] {
		log::category("http")->set_level(spdlog::level::off);
		ConnectionLimits l;
		l.headTimeoutMs = 200;
		l.bodyTimeoutMs = 200;
		l.keepAliveTimeoutS = 1;
		l.bodyAllowed = [](const std::string &method, const std::string &path) {
			static const std::regex kPost(
			    R"(/api/v1/(scans|scans/current/cancel|scans/\d{8}-\d{6}-\d{2}/unfold|calibration|calibration/continue))");
			return method == "POST" && std::regex_match(path, kPost);
		};
		std::string error;
		auto p = makeLimitedServer(l, "", "", error);
		if (!p)
			fail("makeLimitedServer", error);
		httplib::Server &sv = *p;
		sv.set_payload_max_length(l.maxBody);
		const std::string id = R"((\d{8}-\d{6}-\d{2}))";
		const std::string name = R"(([a-z0-9_]{1,48}(?:\.[a-z0-9]{1,8}){1,3}))";
		sv.Get("/api/v1/status", [](const httplib::Request &, httplib::Response &res) {
			res.set_content("{}", "application/json");
		});
		sv.Get("/api/v1/scans/" + id + "/files/" + name,
		    [](const httplib::Request &req, httplib::Response &res) {
			    if (!req.ranges.empty())
				    fail("ranges", "cpp-httplib's own ranges were not cleared");
			    uint64_t first = 0, last = 0;
			    const std::string range = req.get_header_value("Range");
			    const int r = checkRanges(range, kFileSize, 8, first, last);
			    if (r == 1 && !(first <= last && last < kFileSize))
				    fail("checkRanges",
					range + " -> " + std::to_string(first) + "-"
					    + std::to_string(last));
			    if (r < -1 || r > 2)
				    fail("checkRanges", range);
			    res.set_content(std::string(r == 1 ? last - first + 1 : kFileSize, 'x'),
				"application/octet-stream");
		    });
		for (const char *post : {"/api/v1/scans", "/api/v1/calibration"})
			sv.Post(post, [](const httplib::Request &req, httplib::Response &res) {
				if (req.body.size() > 64 * 1024)
					fail("body",
					    "a body of " + std::to_string(req.body.size())
						+ " bytes reached a handler");
				const auto j = nlohmann::json::parse(req.body, nullptr, false);
				res.set_content(
				    j.is_discarded() ? "bad" : j.dump(), "application/json");
			});
		return p.release();
	}();
	return *s;
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	if (size > 256 * 1024)
		return -1;
	serveBytes(server(), std::string(reinterpret_cast<const char *>(data), size));
	/* checkRanges on its own, with the input as a header value. */
	uint64_t first = 0, last = 0;
	const std::string header(reinterpret_cast<const char *>(data), std::min<size_t>(size, 512));
	for (uint64_t n : {uint64_t(0), uint64_t(1), kFileSize})
		if (checkRanges(header, n, 8, first, last) == 1 && !(first <= last && last < n))
			fail("checkRanges", header);
	return 0;
}
