/* Issue 20: the daemon against clients with no token on the site's network, on loopback, each
 * attack scaled down to stay bounded in bytes (at most 16 MiB a connection) and time:
 * - bodies bounded whatever their framing (chunked, no Content-Length, a Content-Length, a route
 *   that takes none): refused while they are still being sent (rows 1, 2);
 * - heads bounded in bytes, lines and time: 431, 414 before the line ends, 408 for a slow head,
 *   and another client answered within 1 s while slow heads come from three addresses (rows 3, 4);
 * - the daemon's peak RSS (VmHWM) under all of it at most 300 MB;
 * - ranges checked and served from the file (rows 5, 6), a hard-linked file not served (row 13),
 *   errors that do not name the state dir (row 12), the security headers on every answer. */
#include <gtest/gtest.h>

#include <csignal>

#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include "daemon_harness.h"
#include "test_data.h"

namespace relicscan::test
{
namespace
{

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

constexpr long kMaxHwmKb = 300 * 1024;

class DaemonHardening : public ::testing::Test
{
    protected:
	void SetUp() override
	{
		std::string error;
		ASSERT_FALSE(rigCalibrationCache(error).empty()) << error;
	}

	std::unique_ptr<Daemon> startDaemon(DaemonOptions o = {})
	{
		o.stateDir = tmp_.path() / "state";
		return startCalibratedDaemon(o);
	}

	TempDir tmp_;
};

struct Flood {
	bool early = false; // the answer came while the body (or head) was still being sent
	size_t sent = 0; // bytes sent by then
	std::chrono::milliseconds after {0}; // from the first byte sent to the answer's
	std::string got; // what the server sent until it closed (or 5 s passed)
	int status() const
	{
		return got.rfind("HTTP/1.1 ", 0) == 0 ? std::atoi(got.c_str() + 9) : 0;
	}
};

/* Sends `head`, then `piece` again and again up to `total` bytes, then `tail`, watching for an
 * answer after every piece; a server that neither reads nor answers for 5 s ends the sending. */
Flood flood(int fd, const std::string &head, const std::string &piece, size_t total,
    const std::string &tail)
{
	Flood f;
	int small = 64 * 1024;
	::setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &small, sizeof small);
	std::string out = head;
	size_t at = 0;
	const auto t0 = Clock::now();
	while (f.sent < head.size() + total) {
		if (at == out.size()) {
			out = piece;
			at = 0;
		}
		pollfd p {fd, POLLIN | POLLOUT, 0};
		if (::poll(&p, 1, 5000) <= 0)
			break;
		if (p.revents & (POLLIN | POLLHUP | POLLERR)) {
			f.early = true;
			break;
		}
		f.after = std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - t0);
		const ssize_t n
		    = ::send(fd, out.data() + at, out.size() - at, MSG_NOSIGNAL | MSG_DONTWAIT);
		if (n < 0 && errno == EAGAIN)
			continue;
		if (n <= 0)
			break;
		at += size_t(n);
		f.sent += size_t(n);
	}
	if (!f.early)
		(void)::send(fd, tail.data(), tail.size(), MSG_NOSIGNAL);
	f.after = std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - t0);
	/* Answered at once, the connection may be kept alive (a request without a body). */
	bool closed = false;
	f.got = readUntilClosed(fd, f.early ? 1s : 5s, closed);
	return f;
}

std::string chunk(size_t n)
{
	char size[32];
	std::snprintf(size, sizeof size, "%zx\r\n", n);
	return size + std::string(n, 'a') + "\r\n";
}

constexpr size_t kFlood = 16u << 20;

TEST_F(DaemonHardening, BodiesAreRefusedWhileBeingSentWhateverTheirFraming)
{
	auto d = startDaemon();
	const long idle = d->vmHwmKb();
	struct Case {
		const char *what;
		std::string head, piece, tail;
		int status;
	};
	const std::vector<Case> cases = {
	    {"chunked to no route (row 1)",
		"POST /nope HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n",
		chunk(16384), "0\r\n\r\n", 404},
	    {"chunked to a route (row 1)",
		"POST /api/v1/scans HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n",
		chunk(16384), "0\r\n\r\n", 413},
	    {"no Content-Length (row 2)", "POST /nope HTTP/1.1\r\nHost: x\r\n\r\n",
		std::string(16384, 'a'), "", 404},
	    {"no Content-Length to a route (row 2)",
		"POST /api/v1/scans HTTP/1.1\r\nHost: x\r\n\r\n", std::string(16384, 'a'), "", 401},
	    {"a large Content-Length",
		"POST /api/v1/scans HTTP/1.1\r\nHost: x\r\nContent-Length: 209715200\r\n\r\n",
		std::string(16384, 'a'), "", 413},
	    {"a body to a GET",
		"GET /api/v1/health HTTP/1.1\r\nHost: x\r\nContent-Length: 209715200\r\n\r\n",
		std::string(16384, 'a'), "", 404},
	};
	for (const Case &c : cases) {
		const int fd = connectFrom("127.0.0.1", d->port());
		ASSERT_GE(fd, 0);
		const Flood f = flood(fd, c.head, c.piece, kFlood, c.tail);
		::close(fd);
		EXPECT_TRUE(f.early) << c.what << ": no answer until the body's end (" << f.sent
				     << " bytes sent): " << f.got.substr(0, 200);
		EXPECT_EQ(f.status(), c.status) << c.what << ": " << f.got.substr(0, 300);
		std::printf("%s: %d after %zu bytes sent, %lld ms\n", c.what, f.status(), f.sent,
		    static_cast<long long>(f.after.count()));
		EXPECT_LT(f.after, 3s) << c.what;
	}
	/* A chunked body within the limit reaches its handler whole (it names the unknown field).
	 */
	{
		const int fd = connectFrom("127.0.0.1", d->port());
		ASSERT_GE(fd, 0);
		const std::string body = "{\"bogus_field\": 1}";
		char hex[16];
		std::snprintf(hex, sizeof hex, "%zx", body.size() - 5);
		const std::string req
		    = "POST /api/v1/scans HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer "
		    + d->token()
		    + "\r\nTransfer-Encoding: chunked\r\nConnection: close\r\n\r\n5\r\n"
		    + body.substr(0, 5) + "\r\n" + hex + "\r\n" + body.substr(5) + "\r\n0\r\n\r\n";
		ASSERT_EQ(::send(fd, req.data(), req.size(), MSG_NOSIGNAL), ssize_t(req.size()));
		bool closed = false;
		const std::string got = readUntilClosed(fd, 5s, closed);
		::close(fd);
		EXPECT_EQ(got.rfind("HTTP/1.1 400", 0), 0u) << got;
		EXPECT_NE(got.find("bogus_field"), std::string::npos) << got;
	}

	/* Row 1 scaled: 8 chunked floods at once; row 2: 8 without a length. */
	std::vector<std::thread> threads;
	std::atomic<int> early {0};
	for (int i = 0; i < 16; ++i)
		threads.emplace_back([&, i] {
			const int fd = connectFrom("127.0.0.1", d->port());
			if (fd < 0)
				return;
			const Flood f = i % 2 ? flood(fd, "POST /nope HTTP/1.1\r\nHost: x\r\n\r\n",
					    std::string(16384, 'a'), kFlood, "")
					      : flood(fd,
						  "POST /nope HTTP/1.1\r\nHost: "
						  "x\r\nTransfer-Encoding: chunked\r\n\r\n",
						  chunk(16384), kFlood, "0\r\n\r\n");
			::close(fd);
			early += f.early;
		});
	for (auto &t : threads)
		t.join();
	EXPECT_EQ(early, 16);
	const long hwm = d->vmHwmKb();
	std::printf("VmHWM idle %ld KiB, after the body floods %ld KiB\n", idle, hwm);
	EXPECT_GT(hwm, 0);
	EXPECT_LE(hwm, kMaxHwmKb);
	auto c = d->client();
	auto r = c->Get("/api/v1/status");
	ASSERT_TRUE(r);
	EXPECT_EQ(r->status, 200);
}

TEST_F(DaemonHardening, HeadsAreBoundedInBytesLinesAndTime)
{
	auto d = startDaemon();
	const long idle = d->vmHwmKb();
	/* Row 3 scaled: 4 connections each sending 4 MiB of header lines, one a 4 MiB request line.
	 */
	std::vector<std::thread> threads;
	std::vector<Flood> floods(5);
	for (int i = 0; i < 5; ++i)
		threads.emplace_back([&, i] {
			const int fd = connectFrom("127.0.0.1", d->port());
			if (fd < 0)
				return;
			floods[size_t(i)] = i < 4
			    ? flood(fd, "GET /api/v1/health HTTP/1.1\r\nHost: x\r\n", "X-A: b\r\n",
				4u << 20, "\r\n")
			    : flood(
				fd, "GET /", std::string(4096, 'a'), 4u << 20, " HTTP/1.1\r\n\r\n");
			::close(fd);
		});
	for (auto &t : threads)
		t.join();
	for (int i = 0; i < 5; ++i) {
		const Flood &f = floods[size_t(i)];
		EXPECT_TRUE(f.early)
		    << i << ": no answer until the head's end (" << f.sent << " bytes sent)";
		EXPECT_EQ(f.status(), i < 4 ? 431 : 414) << f.got.substr(0, 300);
	}
	/* At most 64 header lines, each within 8 KiB. */
	for (const auto &[headers, longest] :
	    {std::pair {64, 100}, std::pair {65, 100}, std::pair {3, 8100}, std::pair {3, 8200}}) {
		const int fd = connectFrom("127.0.0.1", d->port());
		ASSERT_GE(fd, 0);
		std::string req
		    = "GET /api/v1/health HTTP/1.1\r\nHost: x\r\nConnection: close\r\nX-Long: "
		    + std::string(size_t(longest) - 8, 'b') + "\r\n";
		for (int i = 3; i < headers; ++i)
			req += "X-" + std::to_string(i) + ": b\r\n";
		req += "\r\n";
		ASSERT_EQ(::send(fd, req.data(), req.size(), MSG_NOSIGNAL), ssize_t(req.size()));
		bool closed = false;
		const std::string got = readUntilClosed(fd, 5s, closed);
		::close(fd);
		const bool ok = headers <= 64 && longest <= 8190;
		EXPECT_EQ(got.rfind(ok ? "HTTP/1.1 200" : "HTTP/1.1 431", 0), 0u)
		    << headers << " x " << longest << ": " << got;
	}

	/* Row 4 scaled: 8 connections from each of three addresses, a header byte a second each. */
	std::vector<int> slow;
	for (const char *from : {"127.0.0.2", "127.0.0.3", "127.0.0.4"})
		for (int i = 0; i < 8; ++i) {
			const int fd = connectFrom(from, d->port());
			ASSERT_GE(fd, 0) << std::strerror(errno);
			const std::string line = "GET /api/v1/health HTTP/1.1\r\n";
			ASSERT_EQ(::send(fd, line.data(), line.size(), MSG_NOSIGNAL),
			    ssize_t(line.size()));
			slow.push_back(fd);
		}
	const auto start = Clock::now();
	std::atomic<bool> stop {false};
	std::thread dripper([&] {
		const std::string header = "X-Slow: aaaaaaaaaaaaaaaa";
		for (size_t i = 0; !stop && Clock::now() - start < 9s; ++i) {
			for (int fd : slow)
				(void)::send(
				    fd, &header[i % header.size()], 1, MSG_NOSIGNAL | MSG_DONTWAIT);
			for (int k = 0; k < 10 && !stop; ++k)
				std::this_thread::sleep_for(100ms);
		}
	});
	struct Join {
		std::atomic<bool> &stop;
		std::thread &t;
		~Join()
		{
			stop = true;
			t.join();
		}
	} join {stop, dripper};
	std::this_thread::sleep_for(500ms);
	for (int i = 0; i < 6; ++i) {
		auto c = d->client();
		c->set_connection_timeout(3, 0);
		c->set_read_timeout(3, 0);
		const auto t0 = Clock::now();
		auto r = c->Get("/api/v1/status");
		const auto took = Clock::now() - t0;
		ASSERT_TRUE(r) << "request " << i
			       << " during the slow heads: " << httplib::to_string(r.error());
		EXPECT_EQ(r->status, 200);
		EXPECT_LT(took, 1s)
		    << "request " << i << " took "
		    << std::chrono::duration_cast<std::chrono::milliseconds>(took).count() << " ms";
		std::this_thread::sleep_for(500ms);
	}
	/* The slow heads are answered 408 and closed at the head's deadline (5 s), not kept. */
	for (int fd : slow) {
		bool closed = false;
		const std::string got = readUntilClosed(fd, 8s, closed);
		EXPECT_TRUE(closed);
		EXPECT_EQ(got.rfind("HTTP/1.1 408", 0), 0u) << got;
		::close(fd);
	}
	EXPECT_LT(Clock::now() - start, 8s);
	const long hwm = d->vmHwmKb();
	std::printf(
	    "VmHWM idle %ld KiB, after the head floods and slow heads %ld KiB\n", idle, hwm);
	EXPECT_GT(hwm, 0);
	EXPECT_LE(hwm, kMaxHwmKb);
	/* One line for the first refusal, the others summed up (not a line each). */
	const std::string log = d->log();
	size_t lines = 0;
	for (size_t p = log.find(", refused"); p != std::string::npos;
	     p = log.find(", refused", p + 1))
		++lines;
	EXPECT_EQ(lines, 1u) << log;
}

TEST_F(DaemonHardening, EveryAnswerCarriesTheSecurityHeaders)
{
	auto d = startDaemon();
	httplib::Client anon(d->baseUrl());
	auto c = d->client();
	for (auto *r :
	    {new httplib::Result(anon.Get("/")), new httplib::Result(anon.Get("/app.js")),
		new httplib::Result(anon.Get("/api/v1/status")),
		new httplib::Result(c->Get("/api/v1/status")),
		new httplib::Result(c->Get("/api/v1/scans"))}) {
		std::unique_ptr<httplib::Result> owned(r);
		ASSERT_TRUE(*r);
		const httplib::Response &res = r->value();
		const std::string csp = res.get_header_value("Content-Security-Policy");
		EXPECT_NE(csp.find("frame-ancestors 'none'"), std::string::npos) << csp;
		EXPECT_NE(csp.find("default-src 'none'"), std::string::npos) << csp;
		EXPECT_EQ(res.get_header_value("X-Content-Type-Options"), "nosniff");
		EXPECT_EQ(res.get_header_value("X-Frame-Options"), "DENY");
		EXPECT_EQ(res.get_header_value("Referrer-Policy"), "no-referrer");
		if (res.get_header_value("Content-Type").rfind("application/json", 0) == 0) {
			EXPECT_EQ(res.get_header_value("Cache-Control"), "no-store");
		}
	}
	/* The front's own refusals too. */
	const int fd = connectFrom("127.0.0.1", d->port());
	ASSERT_GE(fd, 0);
	const std::string req
	    = "POST /api/v1/scans HTTP/1.1\r\nHost: x\r\nContent-Length: 99999999\r\n\r\n";
	ASSERT_EQ(::send(fd, req.data(), req.size(), MSG_NOSIGNAL), ssize_t(req.size()));
	bool closed = false;
	const std::string got = readUntilClosed(fd, 5s, closed);
	::close(fd);
	EXPECT_EQ(got.rfind("HTTP/1.1 413", 0), 0u) << got;
	EXPECT_NE(got.find("frame-ancestors 'none'"), std::string::npos) << got;
	EXPECT_NE(got.find("X-Frame-Options: DENY"), std::string::npos) << got;
}

/* The status line and headers of a raw GET, and the body's first `keep` bytes. */
std::string rawGet(int port, const std::string &path, const std::string &headers, size_t keep = 0)
{
	const int fd = connectFrom("127.0.0.1", port);
	if (fd < 0)
		return {};
	const std::string req
	    = "GET " + path + " HTTP/1.1\r\nHost: x\r\nConnection: close\r\n" + headers + "\r\n";
	(void)::send(fd, req.data(), req.size(), MSG_NOSIGNAL);
	std::string got;
	const auto until = Clock::now() + 5s;
	while (Clock::now() < until) {
		pollfd p {fd, POLLIN, 0};
		if (::poll(&p, 1, 1000) <= 0)
			continue;
		char buf[16384];
		const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
		if (n <= 0)
			break;
		got.append(buf, size_t(n));
		const size_t end = got.find("\r\n\r\n");
		if (end != std::string::npos && got.size() >= end + 4 + keep)
			break;
		if (got.size() > (1u << 20))
			break;
	}
	::close(fd);
	return got;
}

std::string headerOf(const std::string &raw, const std::string &name)
{
	const std::string key = "\r\n" + name + ": ";
	const size_t p = raw.find(key);
	if (p == std::string::npos || p > raw.find("\r\n\r\n"))
		return {};
	return raw.substr(p + key.size(), raw.find("\r\n", p + key.size()) - p - key.size());
}

TEST_F(DaemonHardening, RangesAreCheckedClampedAndServedFromTheFile)
{
	auto d = startDaemon();
	/* Row 5: thousands of ranges (in a header line within 8 KiB) on a page file: the whole file
	 * (ranges on the page are not served). */
	std::string many = "Range: bytes=";
	for (int i = 0; i < 2600; ++i)
		many += i ? ",0-" : "0-";
	httplib::Client anon("127.0.0.1", d->port());
	auto plain = anon.Get("/app.js");
	ASSERT_TRUE(plain);
	ASSERT_EQ(plain->status, 200);
	const std::string appJs = plain->body;
	const std::string a = rawGet(d->port(), "/app.js", many + "\r\n");
	EXPECT_EQ(a.rfind("HTTP/1.1 200", 0), 0u) << a.substr(0, 300);
	EXPECT_EQ(headerOf(a, "Content-Length"), std::to_string(appJs.size())) << a.substr(0, 300);

	/* Row 6: ranges on a stored file. */
	auto c = d->client();
	auto r = c->Post("/api/v1/scans", json {{"views", 2}}.dump(), "application/json");
	ASSERT_TRUE(r);
	ASSERT_EQ(r->status, 202) << r->body;
	const std::string id = json::parse(r->body)["id"];
	ASSERT_TRUE(d->waitStatus([](const json &s) { return s["job"].is_null(); }, 600s))
	    << d->log();
	ASSERT_EQ(d->status()["state"], "done");
	const fs::path file = tmp_.path() / "state" / "scans" / id / "unfolded.png";
	const std::string bytes = readFile(file);
	ASSERT_GT(bytes.size(), 100u);
	const std::string n = std::to_string(bytes.size());
	const std::string path = "/api/v1/scans/" + id + "/files/unfolded.png";
	const std::string auth = "Authorization: Bearer " + d->token() + "\r\n";
	auto ranged = [&](const std::string &range) {
		return rawGet(d->port(), path, auth + "Range: " + range + "\r\n", bytes.size());
	};
	auto bodyOf = [](const std::string &raw) { return raw.substr(raw.find("\r\n\r\n") + 4); };

	std::string g = ranged("bytes=" + n + "-");
	EXPECT_EQ(g.rfind("HTTP/1.1 416", 0), 0u) << g.substr(0, 300);
	EXPECT_EQ(headerOf(g, "Content-Range"), "bytes */" + n);
	g = ranged("bytes=0-99999999999");
	EXPECT_EQ(g.rfind("HTTP/1.1 206", 0), 0u) << g.substr(0, 300);
	EXPECT_EQ(headerOf(g, "Content-Length"), n);
	EXPECT_EQ(
	    headerOf(g, "Content-Range"), "bytes 0-" + std::to_string(bytes.size() - 1) + "/" + n);
	EXPECT_TRUE(bodyOf(g) == bytes);
	g = ranged("bytes=10-19");
	EXPECT_EQ(g.rfind("HTTP/1.1 206", 0), 0u) << g.substr(0, 300);
	EXPECT_EQ(headerOf(g, "Content-Length"), "10");
	EXPECT_EQ(bodyOf(g), bytes.substr(10, 10));
	g = ranged("bytes=-7");
	EXPECT_EQ(headerOf(g, "Content-Range"),
	    "bytes " + std::to_string(bytes.size() - 7) + "-" + std::to_string(bytes.size() - 1)
		+ "/" + n);
	EXPECT_EQ(bodyOf(g), bytes.substr(bytes.size() - 7));
	for (const std::string &bad : {std::string("bytes=0-,0-"), std::string("bytes=0-9,5-14"),
		 std::string("bytes=0-0,2-2,4-4,6-6,8-8,10-10,12-12,14-14,16-16")}) {
		g = ranged(bad);
		EXPECT_EQ(g.rfind("HTTP/1.1 416", 0), 0u) << bad << ": " << g.substr(0, 300);
	}
	g = ranged("bytes=0-1,5-6"); /* valid, several: the whole file */
	EXPECT_EQ(g.rfind("HTTP/1.1 200", 0), 0u) << g.substr(0, 300);
	EXPECT_EQ(headerOf(g, "Content-Length"), n);

	/* Row 13: a stored file with a second link (hard-linked in from elsewhere) is not served.
	 */
	const fs::path relief = tmp_.path() / "state" / "scans" / id / "relief.png";
	fs::create_hard_link(relief, tmp_.path() / "elsewhere.png");
	g = rawGet(d->port(), "/api/v1/scans/" + id + "/files/relief.png", auth);
	EXPECT_EQ(g.rfind("HTTP/1.1 404", 0), 0u) << g.substr(0, 300);

	/* Row 12: errors do not name the state dir. */
	const std::string stateDir = (tmp_.path() / "state").string();
	{
		std::ofstream(tmp_.path() / "state" / "scans" / id / "manifest.json")
		    << "{ not json";
	}
	for (const std::string &p : std::vector<std::string> {"/api/v1/scans/" + id, path,
		 "/api/v1/scans/" + id + "/preview",
		 "/api/v1/scans/20990101-000000-00/files/unfolded.png"}) {
		g = rawGet(d->port(), p, auth, 4096);
		EXPECT_GE(std::atoi(g.c_str() + 9), 400) << p << ": " << g.substr(0, 300);
		EXPECT_EQ(g.find(stateDir), std::string::npos) << p << ": " << g;
	}
}

} // namespace
} // namespace relicscan::test

namespace relicscan::test
{
namespace
{

/* Rows 8 and 9: closed event streams free their client's connections at once; a burst of 1,000
 * requests from 6 clients (one address, each within the per-client limit) during a scan gets no
 * 5xx, and the scan completes with its files. */
TEST_F(DaemonHardening, StreamsFreeTheirSlotsAtOnceAndABurstDuringAScanGetsNo5xx)
{
	DaemonOptions o;
	o.views = 6;
	auto d = startDaemon(o);
	/* 8 streams from 127.0.0.2 (its limit), closed by the client. */
	std::vector<int> streams;
	const std::string req = "GET /api/v1/events HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer "
	    + d->token() + "\r\n\r\n";
	for (int i = 0; i < 8; ++i) {
		const int fd = connectFrom("127.0.0.2", d->port());
		ASSERT_GE(fd, 0);
		ASSERT_EQ(::send(fd, req.data(), req.size(), MSG_NOSIGNAL), ssize_t(req.size()));
		bool closed = false;
		const std::string got = readUntilClosed(fd, 500ms, closed);
		EXPECT_EQ(got.rfind("HTTP/1.1 200", 0), 0u) << got;
		streams.push_back(fd);
	}
	for (int fd : streams)
		::close(fd);
	const auto closedAt = Clock::now();
	std::this_thread::sleep_for(1s);
	for (int i = 0; i < 8; ++i) {
		const int fd = connectFrom("127.0.0.2", d->port());
		ASSERT_GE(fd, 0);
		const std::string h
		    = "GET /api/v1/health HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
		ASSERT_EQ(::send(fd, h.data(), h.size(), MSG_NOSIGNAL), ssize_t(h.size()));
		bool closed = false;
		const std::string got = readUntilClosed(fd, 3s, closed);
		::close(fd);
		EXPECT_EQ(got.rfind("HTTP/1.1 200", 0), 0u)
		    << "1 s after 8 streams were closed: " << got.substr(0, 200) << " ("
		    << std::chrono::duration_cast<std::chrono::milliseconds>(
			   Clock::now() - closedAt)
			   .count()
		    << " ms)";
	}

	/* The 16 streams are the token's: 16 open from two addresses, a 17th from a third gets its
	 * stream and the oldest is ended (it was 503 too_many_streams). */
	std::vector<int> open16;
	for (int i = 0; i < 16; ++i) {
		const int fd = connectFrom(i < 8 ? "127.0.0.2" : "127.0.0.3", d->port());
		ASSERT_GE(fd, 0);
		ASSERT_EQ(::send(fd, req.data(), req.size(), MSG_NOSIGNAL), ssize_t(req.size()));
		bool closed = false;
		EXPECT_EQ(readUntilClosed(fd, 300ms, closed).rfind("HTTP/1.1 200", 0), 0u) << i;
		open16.push_back(fd);
	}
	{
		const int fd = connectFrom("127.0.0.4", d->port());
		ASSERT_GE(fd, 0);
		ASSERT_EQ(::send(fd, req.data(), req.size(), MSG_NOSIGNAL), ssize_t(req.size()));
		bool closed = false;
		const std::string got = readUntilClosed(fd, 500ms, closed);
		EXPECT_EQ(got.rfind("HTTP/1.1 200", 0), 0u) << got.substr(0, 200);
		::close(fd);
		bool firstClosed = false;
		readUntilClosed(open16.front(), 2s, firstClosed);
		EXPECT_TRUE(firstClosed) << "the oldest stream was not ended for the new one";
	}
	for (int fd : open16)
		::close(fd);

	auto c = d->client();
	auto r = c->Post("/api/v1/scans", json {{"views", 6}}.dump(), "application/json");
	ASSERT_TRUE(r);
	ASSERT_EQ(r->status, 202) << r->body;
	const std::string id = json::parse(r->body)["id"];
	std::atomic<int> ok {0}, server {0}, other {0}, failed {0};
	std::vector<std::thread> clients;
	for (int k = 0; k < 6; ++k)
		clients.emplace_back([&, k] {
			auto cl = d->client();
			for (int i = 0; i < 167 && (k * 167 + i) < 1000; ++i) {
				const char *paths[]
				    = {"/api/v1/status", "/api/v1/scans", "/api/v1/health", "/"};
				auto res = cl->Get(paths[i % 4]);
				if (!res)
					++failed;
				else if (res->status >= 500)
					++server;
				else if (res->status == 200)
					++ok;
				else
					++other;
			}
		});
	for (auto &t : clients)
		t.join();
	std::printf("burst: %d ok, %d 5xx, %d other, %d failed\n", ok.load(), server.load(),
	    other.load(), failed.load());
	EXPECT_EQ(server, 0);
	EXPECT_EQ(failed, 0);
	EXPECT_EQ(ok, 1000);
	ASSERT_TRUE(d->waitStatus([](const json &s) { return s["job"].is_null(); }, 600s))
	    << d->log();
	EXPECT_EQ(d->status()["state"], "done");
	json m;
	auto mr = c->Get(("/api/v1/scans/" + id).c_str());
	ASSERT_TRUE(mr);
	ASSERT_EQ(mr->status, 200);
	m = json::parse(mr->body);
	for (const auto &[name, entry] : m["files"].items()) {
		const std::string bytes = readFile(tmp_.path() / "state" / "scans" / id / name);
		EXPECT_EQ(bytes.size(), entry["size"].get<size_t>()) << name;
		EXPECT_EQ(sha256Hex(bytes), entry["sha256"].get<std::string>()) << name;
	}
}

} // namespace
} // namespace relicscan::test

namespace relicscan::test
{
namespace
{

/* Row 7: renders are bounded in size (rows x cols), by a quota of the state dir (the oldest
 * renders removed past it) and by min_free_mb (old renders removed first, then 507). */
TEST_F(DaemonHardening, RendersAreBoundedInSizeByAQuotaAndByFreeSpace)
{
	DaemonOptions o;
	o.extraConfig = "";
	auto d = startDaemon(o);
	/* render_quota_mb = 1 through a reload (the harness writes [storage] itself). */
	auto setStorage = [&](const std::string &lines) {
		std::string text = readFile(d->configFile());
		const size_t p = text.find("\n[drivers]");
		ASSERT_NE(p, std::string::npos);
		const size_t q = text.find("min_free_mb = ");
		text = text.substr(0, q) + lines + text.substr(p);
		std::ofstream(d->configFile()) << text;
		d->signal(SIGHUP);
		std::this_thread::sleep_for(1500ms);
	};
	auto c = d->client();
	auto r = c->Post("/api/v1/scans", json {{"views", 2}}.dump(), "application/json");
	ASSERT_TRUE(r);
	ASSERT_EQ(r->status, 202) << r->body;
	const std::string id = json::parse(r->body)["id"];
	ASSERT_TRUE(d->waitStatus([](const json &s) { return s["job"].is_null(); }, 600s))
	    << d->log();
	const std::string unfold = "/api/v1/scans/" + id + "/unfold";

	auto big = c->Post(
	    unfold.c_str(), json {{"rows", 300}, {"cols", 400}}.dump(), "application/json");
	ASSERT_TRUE(big);
	EXPECT_EQ(big->status, 400) << big->body;
	EXPECT_NE(big->body.find("rows x cols"), std::string::npos) << big->body;

	setStorage("min_free_mb = 1\nrender_quota_mb = 1\n");
	std::vector<std::string> rids;
	for (int i = 0; i < 3; ++i) {
		auto s = c->Post(unfold.c_str(),
		    json {{"rows", 20}, {"cols", 36}, {"rotate_deg", 10 * i}}.dump(),
		    "application/json");
		ASSERT_TRUE(s);
		ASSERT_EQ(s->status, 201) << s->body;
		rids.push_back(json::parse(s->body)["id"]);
	}
	const fs::path renders = tmp_.path() / "state" / "scans" / id / "renders";
	uint64_t total = 0;
	int kept = 0;
	for (const auto &e : fs::recursive_directory_iterator(renders))
		if (e.is_regular_file())
			total += e.file_size();
	for (const auto &e : fs::directory_iterator(renders))
		kept += e.is_directory();
	std::printf("3 renders saved under a 1 MiB quota: %d kept, %llu bytes\n", kept,
	    static_cast<unsigned long long>(total));
	EXPECT_TRUE(fs::exists(renders / rids.back())) << "the newest render was removed";
	EXPECT_TRUE(total <= (1u << 20) || kept == 1) << kept << " renders, " << total << " bytes";
	EXPECT_FALSE(fs::exists(renders / rids.front())) << "the oldest render outlived the quota";

	/* min_free_mb above what is free: the old renders go first, then 507; the scan stays. */
	const int64_t freeMb = d->status().value("free_mb", int64_t(0));
	ASSERT_GT(freeMb, 0);
	setStorage("min_free_mb = " + std::to_string(freeMb + 100000) + "\nrender_quota_mb = 1\n");
	auto full
	    = c->Post(unfold.c_str(), json {{"rows", 20}, {"cols", 36}}.dump(), "application/json");
	ASSERT_TRUE(full);
	EXPECT_EQ(full->status, 507) << full->body;
	EXPECT_NE(full->body.find("min_free_mb"), std::string::npos) << full->body;
	kept = 0;
	for (const auto &e : fs::directory_iterator(renders))
		kept += e.is_directory();
	EXPECT_EQ(kept, 0) << "old renders were not removed first";
	EXPECT_TRUE(fs::exists(tmp_.path() / "state" / "scans" / id / "manifest.json"));
}

} // namespace
} // namespace relicscan::test
