#include "http_connection.h"

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <cstring>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <string_view>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <openssl/err.h>
#include <openssl/ssl.h>

#include "relicscan/common/log.h"

/* Last: its resolv.h defines _res, which breaks headers included after it. */
#include <httplib.h>

namespace relicscan::station
{

namespace
{

using Clock = std::chrono::steady_clock;

int msLeft(Clock::time_point deadline)
{
	const auto left
	    = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now())
		  .count();
	return left <= 0 ? 0 : left > INT32_MAX ? INT32_MAX : static_cast<int>(left);
}

/* Waits until fd is ready for events or timeoutMs passes; false on timeout or error. */
bool waitFor(int fd, short events, int timeoutMs)
{
	pollfd p {fd, events, 0};
	for (;;) {
		const int n = ::poll(&p, 1, timeoutMs);
		if (n < 0 && errno == EINTR)
			continue;
		return n > 0 && (p.revents & (events | POLLHUP | POLLERR)) != 0;
	}
}

void addressOf(const sockaddr_storage &ss, std::string &ip, int &port)
{
	char buf[INET6_ADDRSTRLEN] = {};
	if (ss.ss_family == AF_INET) {
		const auto *a = reinterpret_cast<const sockaddr_in *>(&ss);
		::inet_ntop(AF_INET, &a->sin_addr, buf, sizeof buf);
		port = ntohs(a->sin_port);
	} else if (ss.ss_family == AF_INET6) {
		const auto *a = reinterpret_cast<const sockaddr_in6 *>(&ss);
		::inet_ntop(AF_INET6, &a->sin6_addr, buf, sizeof buf);
		port = ntohs(a->sin6_port);
		/* An IPv4 client of a dual-stack socket counts as its IPv4 address. */
		constexpr const char *kMapped = "::ffff:";
		if (std::strncmp(buf, kMapped, 7) == 0 && std::strchr(buf + 7, '.')) {
			ip = buf + 7;
			return;
		}
	} else {
		port = 0;
	}
	ip = buf;
}

void peerOf(int fd, std::string &ip, int &port)
{
	sockaddr_storage ss {};
	socklen_t len = sizeof ss;
	if (::getpeername(fd, reinterpret_cast<sockaddr *>(&ss), &len) < 0) {
		ip.clear();
		port = 0;
		return;
	}
	addressOf(ss, ip, port);
}

void localOf(int fd, std::string &ip, int &port)
{
	sockaddr_storage ss {};
	socklen_t len = sizeof ss;
	if (::getsockname(fd, reinterpret_cast<sockaddr *>(&ss), &len) < 0) {
		ip.clear();
		port = 0;
		return;
	}
	addressOf(ss, ip, port);
}

/* A connected socket as cpp-httplib's Stream, with its timeouts. */
class PlainStream : public httplib::Stream
{
    public:
	PlainStream(int fd, int timeoutMs)
	    : fd_(fd)
	    , timeoutMs_(timeoutMs)
	{
	}

	bool is_readable() const override { return waitFor(fd_, POLLIN, readMs()); }
	bool is_writable() const override { return waitFor(fd_, POLLOUT, timeoutMs_) && alive(); }
	ssize_t read(char *ptr, size_t size) override
	{
		if (!is_readable())
			return -1;
		for (;;) {
			const ssize_t n = ::recv(fd_, ptr, size, 0);
			if (n < 0 && errno == EINTR)
				continue;
			return n;
		}
	}
	ssize_t write(const char *ptr, size_t size) override
	{
		if (!is_writable())
			return -1;
		for (;;) {
			const ssize_t n = ::send(fd_, ptr, size, MSG_NOSIGNAL);
			if (n < 0 && errno == EINTR)
				continue;
			return n;
		}
	}
	void get_remote_ip_and_port(std::string &ip, int &port) const override
	{
		peerOf(fd_, ip, port);
	}
	void get_local_ip_and_port(std::string &ip, int &port) const override
	{
		localOf(fd_, ip, port);
	}
	socket_t socket() const override { return fd_; }
	/* Bytes already read from the socket and not yet handed out (TLS records). */
	virtual bool buffered() const { return false; }
	/* Reads end at this time too (the front's head and body deadlines). */
	void setReadDeadline(Clock::time_point t) { deadline_ = t; }

    protected:
	int readMs() const { return std::min(timeoutMs_, msLeft(deadline_)); }

	/* Not closed by the peer: readable with nothing to read means EOF. */
	bool alive() const
	{
		pollfd p {fd_, POLLIN, 0};
		if (::poll(&p, 1, 0) <= 0)
			return true;
		char c;
		return ::recv(fd_, &c, 1, MSG_PEEK | MSG_DONTWAIT) > 0;
	}

	int fd_;
	int timeoutMs_;
	Clock::time_point deadline_ = Clock::time_point::max();
};

/* The same over a TLS session on the socket. */
class TlsStream : public PlainStream
{
    public:
	TlsStream(int fd, SSL *ssl, int timeoutMs)
	    : PlainStream(fd, timeoutMs)
	    , ssl_(ssl)
	{
	}

	bool is_readable() const override { return buffered() || waitFor(fd_, POLLIN, readMs()); }
	bool buffered() const override { return SSL_pending(ssl_) > 0; }
	bool is_writable() const override { return waitFor(fd_, POLLOUT, timeoutMs_) && alive(); }
	ssize_t read(char *ptr, size_t size) override
	{
		for (;;) {
			if (SSL_pending(ssl_) == 0 && !waitFor(fd_, POLLIN, readMs()))
				return -1;
			const int n = SSL_read(
			    ssl_, ptr, static_cast<int>(std::min<size_t>(size, INT32_MAX)));
			if (n > 0)
				return n;
			const int e = SSL_get_error(ssl_, n);
			if (e == SSL_ERROR_WANT_READ)
				continue;
			if (e == SSL_ERROR_WANT_WRITE && waitFor(fd_, POLLOUT, timeoutMs_))
				continue;
			return e == SSL_ERROR_ZERO_RETURN ? 0 : -1;
		}
	}
	ssize_t write(const char *ptr, size_t size) override
	{
		for (;;) {
			if (!is_writable())
				return -1;
			const int n = SSL_write(
			    ssl_, ptr, static_cast<int>(std::min<size_t>(size, INT32_MAX)));
			if (n > 0)
				return n;
			const int e = SSL_get_error(ssl_, n);
			if (e == SSL_ERROR_WANT_WRITE)
				continue;
			if (e == SSL_ERROR_WANT_READ && waitFor(fd_, POLLIN, timeoutMs_))
				continue;
			return -1;
		}
	}

    private:
	SSL *ssl_;
};

/* Connections in service per client address. */
class ClientCounts
{
    public:
	explicit ClientCounts(int max)
	    : max_(max)
	{
	}
	/* Waits up to waitMs for a slot: a client that closes a connection and opens the next at
	 * once (keep-alive's end) is not refused for the moment its old one takes to be released.
	 */
	bool acquire(const std::string &addr, int waitMs)
	{
		std::unique_lock lock(mutex_);
		if (!freed_.wait_for(lock, std::chrono::milliseconds(waitMs),
			[&] { return counts_[addr] < max_; })) {
			if (counts_[addr] == 0)
				counts_.erase(addr);
			return false;
		}
		++counts_[addr];
		return true;
	}
	void release(const std::string &addr)
	{
		{
			std::lock_guard lock(mutex_);
			auto it = counts_.find(addr);
			if (it != counts_.end() && --it->second <= 0)
				counts_.erase(it);
		}
		freed_.notify_all();
	}

    private:
	const int max_;
	std::mutex mutex_;
	std::condition_variable freed_;
	std::map<std::string, int> counts_;
};

/* Refusals in the log: the first one of a minute as a line of its own, the others counted and
 * summed up in one line when the minute is over (at the next refusal after it). */
class RefusalLog
{
    public:
	void note(const std::string &addr, const std::string &what)
	{
		const auto now = std::chrono::steady_clock::now();
		std::lock_guard lock(mutex_);
		if (started_ && now - since_ < std::chrono::minutes(1)) {
			++counts_[what];
			addrs_.insert(addr);
			return;
		}
		auto log = log::category("http");
		if (!counts_.empty()) {
			int total = 0;
			std::string parts;
			for (const auto &[w, n] : counts_) {
				total += n;
				parts += (parts.empty() ? "" : ", ") + std::to_string(n) + " " + w;
			}
			log->warn("{} more refused in the last minute from {} address(es): {}",
			    total, addrs_.size(), parts);
		}
		counts_.clear();
		addrs_.clear();
		started_ = true;
		since_ = now;
		log->warn("{}: {}, refused (further refusals: one line a minute)", addr, what);
	}

    private:
	std::mutex mutex_;
	bool started_ = false;
	std::chrono::steady_clock::time_point since_;
	std::map<std::string, int> counts_;
	std::set<std::string> addrs_;
};

const char *statusText(int status)
{
	switch (status) {
	case 400:
		return "Bad Request";
	case 404:
		return "Not Found";
	case 408:
		return "Request Timeout";
	case 413:
		return "Payload Too Large";
	case 414:
		return "URI Too Long";
	case 431:
		return "Request Header Fields Too Large";
	case 501:
		return "Not Implemented";
	case 503:
		return "Service Unavailable";
	default:
		return "Error";
	}
}

std::string cannedAnswer(int status, const std::string &error, const std::string &detail,
    const ConnectionLimits &l, const char *extra = "")
{
	const std::string body = "{\"error\":\"" + error + "\",\"detail\":\"" + detail + "\"}\n";
	std::string out = "HTTP/1.1 " + std::to_string(status) + " " + statusText(status)
	    + "\r\nContent-Type: application/json\r\nContent-Length: " + std::to_string(body.size())
	    + "\r\nCache-Control: no-store\r\n" + extra;
	for (const auto &[k, v] : l.headers)
		out += k + ": " + v + "\r\n";
	return out + "Connection: close\r\n\r\n" + body;
}

/* A refusal of the front's: the status and the error's code and detail. */
struct Refusal {
	int status = 0; // 0: none; -1: the connection ended (nothing to answer)
	std::string error, detail;
};

Refusal refuse(int status, std::string error, std::string detail)
{
	return {status, std::move(error), std::move(detail)};
}

/* The connection's transport with the bytes read beyond the current request. */
class Reader
{
    public:
	Reader(PlainStream &t)
	    : t_(t)
	{
	}

	/* More bytes into buf_ before the deadline: false on timeout (timedOut) or the end. */
	bool fill(Clock::time_point deadline, bool &timedOut)
	{
		timedOut = false;
		if (!t_.buffered() && !waitFor(t_.socket(), POLLIN, msLeft(deadline))) {
			timedOut = true;
			return false;
		}
		char tmp[4096];
		t_.setReadDeadline(deadline);
		const ssize_t n = t_.read(tmp, sizeof tmp);
		t_.setReadDeadline(Clock::time_point::max());
		if (n <= 0) {
			timedOut = n < 0 && msLeft(deadline) == 0;
			return false;
		}
		buf_.append(tmp, static_cast<size_t>(n));
		return true;
	}
	void write(const std::string &s) { (void)t_.write(s.data(), s.size()); }
	bool pending() const { return pos_ < buf_.size() || t_.buffered(); }
	std::string buf_;
	size_t pos_ = 0; // where the current request starts
	/* Forgets the bytes before pos_. */
	void compact()
	{
		buf_.erase(0, pos_);
		pos_ = 0;
	}

    private:
	PlainStream &t_;
};

bool iequals(std::string_view a, std::string_view b)
{
	return a.size() == b.size()
	    && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
		       return std::tolower(static_cast<unsigned char>(x))
			   == std::tolower(static_cast<unsigned char>(y));
	       });
}

std::string_view trim(std::string_view v)
{
	while (!v.empty() && (v.front() == ' ' || v.front() == '\t'))
		v.remove_prefix(1);
	while (!v.empty() && (v.back() == ' ' || v.back() == '\t'))
		v.remove_suffix(1);
	return v;
}

/* Reads a request's head into r.buf_ under the head's bounds and deadline: on success headEnd is
 * where the blank line after it starts. */
Refusal readHead(Reader &r, const ConnectionLimits &l, size_t &headEnd)
{
	/* Empty lines before a request line are ignored (RFC 9112 2.2). */
	const auto headDeadline = Clock::now() + std::chrono::milliseconds(l.headTimeoutMs);
	size_t scanned = 0;
	headEnd = std::string::npos;
	for (;;) {
		while (r.buf_.size() >= 2 && r.buf_.compare(0, 2, "\r\n") == 0)
			r.buf_.erase(0, 2);
		const size_t lineEnd = r.buf_.find("\r\n");
		if ((lineEnd == std::string::npos ? r.buf_.size() : lineEnd) > l.maxRequestLine)
			return refuse(414, "uri_too_long",
			    "the request line is longer than " + std::to_string(l.maxRequestLine)
				+ " bytes");
		headEnd = r.buf_.find("\r\n\r\n", scanned >= 3 ? scanned - 3 : 0);
		if (headEnd != std::string::npos && headEnd + 4 > l.maxHeadBytes)
			headEnd = std::string::npos; // refused below
		if (headEnd != std::string::npos)
			return {};
		scanned = r.buf_.size();
		size_t lines = 0;
		for (size_t p = r.buf_.find("\r\n");
		     p != std::string::npos && lines <= size_t(l.maxHeaders) + 1;
		     p = r.buf_.find("\r\n", p + 2))
			++lines;
		if (r.buf_.size() > l.maxHeadBytes || lines > size_t(l.maxHeaders) + 1)
			return refuse(431, "headers_too_large",
			    "the request's head is over " + std::to_string(l.maxHeadBytes)
				+ " bytes or " + std::to_string(l.maxHeaders) + " header lines");
		bool timedOut = false;
		if (!r.fill(headDeadline, timedOut)) {
			if (timedOut && !r.buf_.empty())
				return refuse(408, "request_timeout",
				    "the request's head did not arrive within "
					+ std::to_string(l.headTimeoutMs / 1000) + " s");
			return {-1, {}, {}};
		}
	}
}

/* What a request's head says: its line, the headers passed on, and the body's framing. */
struct RequestHead {
	std::string method, path; // the path without its query
	/* The request line and the headers but the framing ones, each with its CRLF. */
	std::string kept;
	std::optional<uint64_t> length;
	bool chunked = false, framing = false, expectContinue = false;
};

/* The head's lines (each with its CRLF) against the header count and cpp-httplib's line length. */
Refusal checkHeadLines(std::string_view head, const ConnectionLimits &l)
{
	size_t lines = 0, longest = 0;
	for (size_t b = 0, e; (e = head.find("\r\n", b)) != std::string_view::npos; b = e + 2) {
		++lines;
		longest = std::max(longest, e - b);
	}
	/* cpp-httplib reads a header line of at most CPPHTTPLIB_HEADER_MAX_LENGTH (8 KiB). */
	if (lines > size_t(l.maxHeaders) + 1 || longest + 2 > CPPHTTPLIB_HEADER_MAX_LENGTH)
		return refuse(431, "headers_too_large",
		    "the request has more than " + std::to_string(l.maxHeaders)
			+ " header lines or one longer than 8 KiB");
	return {};
}

/* The request line (without its CRLF): the method, the path, and the line kept. */
Refusal parseRequestLine(std::string_view line, RequestHead &h)
{
	const size_t sp1 = line.find(' '), sp2 = line.rfind(' ');
	if (sp1 == std::string_view::npos || sp2 == sp1)
		return refuse(400, "bad_request", "the request line is not METHOD TARGET VERSION");
	h.method = std::string(line.substr(0, sp1));
	h.path = std::string(line.substr(sp1 + 1, sp2 - sp1 - 1));
	if (const size_t q = h.path.find('?'); q != std::string::npos)
		h.path.resize(q);
	h.kept = std::string(line);
	h.kept += "\r\n";
	return {};
}

/* The header lines (each with its CRLF): the framing ones read, the others kept. */
Refusal parseHeaders(std::string_view headers, RequestHead &h)
{
	for (size_t p = 0; p < headers.size();) {
		const size_t e = headers.find("\r\n", p);
		const std::string_view line = headers.substr(p, e - p);
		p = e + 2;
		const size_t colon = line.find(':');
		if (line.empty() || line.front() == ' ' || line.front() == '\t'
		    || colon == std::string_view::npos || colon == 0
		    || line.substr(0, colon).find_first_of(" \t") != std::string_view::npos)
			return refuse(400, "bad_request", "a header line is not NAME: VALUE");
		const std::string_view name = line.substr(0, colon),
				       value = trim(line.substr(colon + 1));
		if (iequals(name, "Transfer-Encoding")) {
			if (!iequals(value, "chunked") || h.chunked)
				return refuse(501, "not_implemented",
				    "the only transfer coding taken is chunked");
			h.chunked = h.framing = true;
			continue;
		}
		if (iequals(name, "Expect")) {
			h.expectContinue = iequals(value, "100-continue");
			continue;
		}
		if (iequals(name, "Content-Length")) {
			uint64_t n = 0;
			const auto [ptr, ec]
			    = std::from_chars(value.data(), value.data() + value.size(), n);
			if (value.empty() || ec != std::errc() || ptr != value.data() + value.size()
			    || (h.length && *h.length != n))
				return refuse(
				    400, "bad_request", "Content-Length is not one number");
			h.length = n;
			h.framing = true;
			continue;
		}
		h.kept += line;
		h.kept += "\r\n";
	}
	return {};
}

/* The framing against the limits: one framing, a body only where one is taken, not too large. */
Refusal checkFraming(const RequestHead &h, const ConnectionLimits &l)
{
	if (h.chunked && h.length)
		return refuse(400, "bad_request", "both Content-Length and Transfer-Encoding");
	if (h.framing && (!h.length || *h.length > 0) && l.bodyAllowed
	    && !l.bodyAllowed(h.method, h.path))
		return refuse(404, "not_found", "no such path takes a body");
	if (h.length && *h.length > l.maxBody)
		return refuse(413, "payload_too_large",
		    "the body is larger than " + std::to_string(l.maxBody / 1024) + " KiB");
	return {};
}

/* The request line and the headers (the head up to its last CRLF), checked in this order. */
Refusal parseHead(std::string_view head, const ConnectionLimits &l, RequestHead &h)
{
	if (Refusal why = checkHeadLines(head, l); why.status != 0)
		return why;
	const size_t p = head.find("\r\n");
	if (Refusal why = parseRequestLine(head.substr(0, p), h); why.status != 0)
		return why;
	if (Refusal why = parseHeaders(head.substr(p + 2), h); why.status != 0)
		return why;
	return checkFraming(h, l);
}

/* A body's bytes from r.pos_ on, all before the body's deadline. */
class BodyReader
{
    public:
	BodyReader(Reader &r, const ConnectionLimits &l)
	    : r_(r)
	    , l_(l)
	    , deadline_(Clock::now() + std::chrono::milliseconds(l.bodyTimeoutMs))
	    , slow_(refuse(408, "request_timeout",
		  "the body did not arrive within " + std::to_string(l.bodyTimeoutMs / 1000)
		      + " s"))
	{
	}

	/* The body of a Content-Length. */
	Refusal readLength(uint64_t length, std::string &body)
	{
		Refusal why;
		if (!need(length, why))
			return why;
		body = r_.buf_.substr(r_.pos_, length);
		r_.pos_ += length;
		return {};
	}

	/* A chunked body, its trailers read and dropped. */
	Refusal readChunked(std::string &body)
	{
		Refusal why;
		for (;;) {
			std::string sizeLine;
			if (!lineOf(256, sizeLine, why))
				return why;
			const std::string_view hex
			    = trim(std::string_view(sizeLine).substr(0, sizeLine.find(';')));
			uint64_t n = 0;
			const auto [ptr, ec]
			    = std::from_chars(hex.data(), hex.data() + hex.size(), n, 16);
			if (hex.empty() || ec != std::errc() || ptr != hex.data() + hex.size())
				return refuse(400, "bad_request",
				    "a chunk's size is not a hexadecimal number");
			if (n > l_.maxBody - body.size())
				return refuse(413, "payload_too_large",
				    "the body is larger than " + std::to_string(l_.maxBody / 1024)
					+ " KiB");
			if (n == 0)
				break;
			if (!need(n + 2, why))
				return why;
			if (r_.buf_.compare(r_.pos_ + n, 2, "\r\n") != 0)
				return refuse(400, "bad_request", "a chunk does not end with CRLF");
			body.append(r_.buf_, r_.pos_, n);
			r_.pos_ += n + 2;
			if (r_.pos_ > 64 * 1024)
				r_.compact();
		}
		/* Trailers: read and dropped, within the head's bounds. */
		for (int count = 0;; ++count) {
			std::string t;
			if (!lineOf(l_.maxHeadBytes, t, why))
				return why;
			if (t.empty())
				break;
			if (count >= l_.maxHeaders)
				return refuse(431, "headers_too_large", "too many trailer lines");
		}
		return {};
	}

    private:
	/* At least n bytes after pos_, or a refusal (status -1: the end). */
	bool need(size_t n, Refusal &why)
	{
		while (r_.buf_.size() - r_.pos_ < n) {
			bool timedOut = false;
			if (!r_.fill(deadline_, timedOut)) {
				why = timedOut ? slow_ : Refusal {-1, {}, {}};
				return false;
			}
		}
		return true;
	}

	/* A line (without its CRLF) of at most max bytes after pos_. */
	bool lineOf(size_t max, std::string &lineOut, Refusal &why)
	{
		for (;;) {
			const size_t e = r_.buf_.find("\r\n", r_.pos_);
			if (e != std::string::npos && e - r_.pos_ <= max) {
				lineOut = r_.buf_.substr(r_.pos_, e - r_.pos_);
				r_.pos_ = e + 2;
				return true;
			}
			if (r_.buf_.size() - r_.pos_ > max + 2) {
				why = refuse(400, "bad_request",
				    "a chunk's size line or a trailer is too long");
				return false;
			}
			if (!need(r_.buf_.size() - r_.pos_ + 1, why))
				return false;
		}
	}

	Reader &r_;
	const ConnectionLimits &l_;
	const Clock::time_point deadline_;
	const Refusal slow_;
};

/*
 * Reads one request's head and body under the limits; on success `out` is the request as
 * cpp-httplib is to read it (the head with its framing rewritten to a Content-Length, then the
 * body). r.buf_ keeps what follows the request.
 */
Refusal readRequest(Reader &r, const ConnectionLimits &l, std::string &out)
{
	r.compact();
	size_t headEnd = std::string::npos;
	if (Refusal why = readHead(r, l, headEnd); why.status != 0)
		return why;

	/* The request line and the framing headers. */
	RequestHead h;
	const std::string_view head(r.buf_.data(), headEnd + 2); // lines, each with its CRLF
	if (Refusal why = parseHead(head, l, h); why.status != 0)
		return why;
	r.pos_ = headEnd + 4;

	/* The body. */
	if (h.expectContinue && (h.chunked || (h.length && *h.length > 0))) {
		static const std::string kContinue = "HTTP/1.1 100 Continue\r\n\r\n";
		r.write(kContinue);
	}
	BodyReader body(r, l);
	std::string bytes;
	if (h.length) {
		if (Refusal why = body.readLength(*h.length, bytes); why.status != 0)
			return why;
	} else if (h.chunked) {
		if (Refusal why = body.readChunked(bytes); why.status != 0)
			return why;
	}
	if (h.framing || h.method == "POST" || h.method == "PUT" || h.method == "PATCH"
	    || h.method == "PRI")
		h.kept += "Content-Length: " + std::to_string(bytes.size()) + "\r\n";
	out = std::move(h.kept);
	out += "\r\n";
	out += bytes;
	return {};
}

/* One request from memory for cpp-httplib; its answer goes to the transport. */
class RequestStream : public httplib::Stream
{
    public:
	RequestStream(PlainStream &t, const std::string &bytes)
	    : t_(t)
	    , bytes_(bytes)
	{
	}

	bool is_readable() const override { return pos_ < bytes_.size(); }
	bool is_writable() const override { return t_.is_writable(); }
	ssize_t read(char *ptr, size_t size) override
	{
		const size_t n = std::min(size, bytes_.size() - pos_);
		std::memcpy(ptr, bytes_.data() + pos_, n);
		pos_ += n;
		return static_cast<ssize_t>(n);
	}
	ssize_t write(const char *ptr, size_t size) override { return t_.write(ptr, size); }
	void get_remote_ip_and_port(std::string &ip, int &port) const override
	{
		t_.get_remote_ip_and_port(ip, port);
	}
	void get_local_ip_and_port(std::string &ip, int &port) const override
	{
		t_.get_local_ip_and_port(ip, port);
	}
	socket_t socket() const override { return t_.socket(); }

    private:
	PlainStream &t_;
	const std::string &bytes_;
	size_t pos_ = 0;
};

/* Closes after an answer without a reset: the peer's unread bytes are drained first (bounded). */
void lingeringClose(int fd)
{
	::shutdown(fd, SHUT_WR);
	const auto until = Clock::now() + std::chrono::seconds(1);
	char buf[16384];
	for (size_t total = 0; total < 8 * 1024 * 1024 && waitFor(fd, POLLIN, msLeft(until));) {
		const ssize_t n = ::recv(fd, buf, sizeof buf, MSG_DONTWAIT);
		if (n <= 0 && !(n < 0 && (errno == EINTR || errno == EAGAIN)))
			break;
		if (n > 0)
			total += static_cast<size_t>(n);
	}
}

/* The keep-alive loop (cpp-httplib's detail::process_server_socket_core in 0.11, with the front's
 * reading): requests on one connection until the client closes it, it idles past the keep-alive
 * timeout, the count is used up, a request is refused, or the server stops. */
template<typename Serve>
bool keepAlive(PlainStream &strm, const ConnectionLimits &l, const std::atomic<socket_t> &listening,
    RefusalLog &refusals, const std::string &addr, Serve &&serveOne)
{
	const int fd = strm.socket();
	Reader reader(strm);
	std::string request;
	for (int count = l.keepAliveMaxCount; count > 0 && listening != INVALID_SOCKET; --count) {
		/* Idle: wake every 100 ms to see whether the server stopped. */
		bool readable = reader.pending();
		for (int waited = 0; !readable && waited < l.keepAliveTimeoutS * 1000
		     && listening != INVALID_SOCKET;
		     waited += 100)
			readable = waitFor(fd, POLLIN, 100);
		if (!readable)
			return false;
		const Refusal why = readRequest(reader, l, request);
		if (why.status < 0)
			return false;
		if (why.status > 0) {
			refusals.note(addr, std::to_string(why.status) + " " + why.error);
			const std::string answer
			    = cannedAnswer(why.status, why.error, why.detail, l);
			(void)strm.write(answer.data(), answer.size());
			return true; // the caller releases the client's slot, then lingers
		}
		RequestStream rs(strm, request);
		bool closed = false;
		if (!serveOne(rs, count == 1, closed) || closed)
			return false;
	}
	return false;
}

template<typename Base> class Limited : public Base
{
    public:
	template<typename... Args>
	Limited(const ConnectionLimits &l, Args &&...args)
	    : Base(std::forward<Args>(args)...)
	    , limits_(l)
	    , counts_(l.maxPerClient)
	    , tooMany_(cannedAnswer(503, "too_many_connections",
		  "too many connections from this client at "
		  "once; retry when one of them is done",
		  l, "Retry-After: 1\r\n"))
	{
	}

    protected:
	bool overLimit(int fd, std::string &addr)
	{
		int port = 0;
		peerOf(fd, addr, port);
		if (counts_.acquire(addr, 250))
			return false;
		refusals_.note(addr,
		    "more than " + std::to_string(limits_.maxPerClient) + " connections at once");
		return true;
	}
	/* True when a refusal was answered: close with lingeringClose (after the slot's release).
	 */
	bool serve(PlainStream &strm, const std::string &addr)
	{
		return keepAlive(strm, limits_, this->svr_sock_, refusals_, addr,
		    [this](httplib::Stream &s, bool last, bool &closed) {
			    /* Ranges are the handlers' (http_api.cpp: validated, from the file):
			     * cpp-httplib 0.11 builds multipart answers in memory and does not
			     * clamp them. */
			    return this->process_request(
				s, last, closed, [](httplib::Request &req) { req.ranges.clear(); });
		    });
	}
	static void closeSocket(int fd)
	{
		::shutdown(fd, SHUT_RDWR);
		::close(fd);
	}

	const ConnectionLimits limits_;
	ClientCounts counts_;
	RefusalLog refusals_;
	const std::string tooMany_;
};

class LimitedServer final : public Limited<httplib::Server>
{
    public:
	explicit LimitedServer(const ConnectionLimits &l)
	    : Limited(l)
	{
	}

	/* The bytes as one connection's input, through the front and the routes; answers dropped.
	 */
	void serveBytes(const std::string &bytes)
	{
		int sv[2];
		if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) < 0)
			return;
		int big = 4 << 20;
		::setsockopt(sv[0], SOL_SOCKET, SO_SNDBUF, &big, sizeof big);
		::setsockopt(sv[1], SOL_SOCKET, SO_RCVBUF, &big, sizeof big);
		for (size_t at = 0; at < bytes.size();) {
			const ssize_t n = ::send(sv[0], bytes.data() + at, bytes.size() - at,
			    MSG_NOSIGNAL | MSG_DONTWAIT);
			if (n <= 0)
				break;
			at += size_t(n);
		}
		::shutdown(sv[0], SHUT_WR);
		/* Answers go nowhere: the peer's end is drained as they come. */
		class Sink : public PlainStream
		{
		    public:
			using PlainStream::PlainStream;
			bool is_writable() const override { return true; }
			ssize_t write(const char *, size_t size) override
			{
				return static_cast<ssize_t>(size);
			}
		} strm(sv[1], 100);
		std::atomic<socket_t> listening {sv[1]};
		const std::string addr = "fuzz";
		keepAlive(strm, limits_, listening, refusals_, addr,
		    [this](httplib::Stream &s, bool last, bool &closed) {
			    return this->process_request(
				s, last, closed, [](httplib::Request &req) { req.ranges.clear(); });
		    });
		::close(sv[0]);
		::close(sv[1]);
	}

    private:
	bool process_and_close_socket(socket_t fd) override
	{
		std::string addr;
		PlainStream strm(fd, limits_.timeoutS * 1000);
		if (overLimit(fd, addr)) {
			(void)strm.write(tooMany_.data(), tooMany_.size());
			closeSocket(fd);
			return true;
		}
		const bool linger = serve(strm, addr);
		counts_.release(addr);
		if (linger)
			lingeringClose(fd);
		closeSocket(fd);
		return true;
	}
};

/* SSL_accept on a non-blocking socket within the deadline. */
bool handshake(SSL *ssl, int fd, Clock::time_point deadline)
{
	const int flags = ::fcntl(fd, F_GETFL);
	::fcntl(fd, F_SETFL, flags | O_NONBLOCK);
	bool ok = false;
	for (;;) {
		const int n = SSL_accept(ssl);
		if (n == 1) {
			ok = true;
			break;
		}
		const int e = SSL_get_error(ssl, n);
		if (e == SSL_ERROR_WANT_READ && waitFor(fd, POLLIN, msLeft(deadline)))
			continue;
		if (e == SSL_ERROR_WANT_WRITE && waitFor(fd, POLLOUT, msLeft(deadline)))
			continue;
		break;
	}
	::fcntl(fd, F_SETFL, flags);
	return ok;
}

class LimitedSslServer final : public Limited<httplib::SSLServer>
{
    public:
	LimitedSslServer(const ConnectionLimits &l, const char *cert, const char *key)
	    : Limited(l, cert, key)
	{
	}

    private:
	bool process_and_close_socket(socket_t fd) override
	{
		/* Counted before the handshake (a client can stall that too); past the limit the
		 * connection is closed without one: there is no HTTP to answer in before it. */
		std::string addr;
		if (overLimit(fd, addr)) {
			closeSocket(fd);
			return true;
		}
		/* The whole handshake within timeout_s (a byte at a time is not a way to hold it).
		 */
		bool linger = false;
		SSL *ssl = SSL_new(ssl_context());
		if (ssl && SSL_set_fd(ssl, fd) == 1
		    && handshake(ssl, fd, Clock::now() + std::chrono::seconds(limits_.timeoutS))) {
			TlsStream strm(fd, ssl, limits_.timeoutS * 1000);
			linger = serve(strm, addr);
			SSL_shutdown(ssl);
		}
		ERR_clear_error();
		SSL_free(ssl);
		counts_.release(addr);
		if (linger)
			lingeringClose(fd);
		closeSocket(fd);
		return true;
	}
};

constexpr const char *kTls12Ciphers = "ECDHE-ECDSA-AES128-GCM-SHA256:ECDHE-RSA-AES128-GCM-SHA256:"
				      "ECDHE-ECDSA-AES256-GCM-SHA384:ECDHE-RSA-AES256-GCM-SHA384:"
				      "ECDHE-ECDSA-CHACHA20-POLY1305:ECDHE-RSA-CHACHA20-POLY1305";
constexpr const char *kTls13Suites
    = "TLS_AES_128_GCM_SHA256:TLS_AES_256_GCM_SHA384:TLS_CHACHA20_POLY1305_SHA256";

} // namespace

int checkRanges(
    const std::string &header, uint64_t size, size_t maxRanges, uint64_t &first, uint64_t &last)
{
	if (header.rfind("bytes=", 0) != 0)
		return 0;
	std::vector<std::pair<uint64_t, uint64_t>> ranges;
	size_t p = 6;
	bool any = false;
	for (;;) {
		const size_t comma = header.find(',', p);
		std::string spec
		    = header.substr(p, comma == std::string::npos ? std::string::npos : comma - p);
		spec.erase(0, spec.find_first_not_of(" \t"));
		spec.erase(spec.find_last_not_of(" \t") + 1);
		const size_t dash = spec.find('-');
		if (dash == std::string::npos)
			return 0;
		auto number = [](const std::string &t, uint64_t &v) {
			const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
			return !t.empty() && ec == std::errc() && ptr == t.data() + t.size();
		};
		const std::string a = spec.substr(0, dash), b = spec.substr(dash + 1);
		uint64_t x = 0, y = 0;
		if (a.empty()) { /* the last y bytes */
			if (!number(b, y))
				return 0;
			if (y > 0 && size > 0) {
				ranges.emplace_back(size - std::min(y, size), size - 1);
				any = true;
			}
		} else {
			if (!number(a, x) || (!b.empty() && (!number(b, y) || y < x)))
				return 0;
			if (x < size) {
				ranges.emplace_back(
				    x, b.empty() ? size - 1 : std::min(y, size - 1));
				any = true;
			}
		}
		if (ranges.size() > maxRanges)
			return -1;
		if (comma == std::string::npos)
			break;
		p = comma + 1;
	}
	if (!any)
		return -1;
	std::vector<std::pair<uint64_t, uint64_t>> sorted = ranges;
	std::sort(sorted.begin(), sorted.end());
	for (size_t i = 1; i < sorted.size(); ++i)
		if (sorted[i].first <= sorted[i - 1].second)
			return -1;
	if (ranges.size() > 1)
		return 2;
	first = ranges[0].first;
	last = ranges[0].second;
	return 1;
}

void serveBytes(httplib::Server &server, const std::string &bytes)
{
	if (auto *s = dynamic_cast<LimitedServer *>(&server))
		s->serveBytes(bytes);
}

std::unique_ptr<httplib::Server> makeLimitedServer(const ConnectionLimits &limits,
    const std::string &certFile, const std::string &keyFile, std::string &error)
{
	if (certFile.empty())
		return std::make_unique<LimitedServer>(limits);
	/* The key's mode as the token file's: private to its owner. */
	struct stat st {
	};
	if (::stat(keyFile.c_str(), &st) == 0 && (st.st_mode & 077)) {
		char mode[8];
		std::snprintf(mode, sizeof mode, "%04o", unsigned(st.st_mode & 07777));
		error = "key file " + keyFile + " is open to group or others (mode " + mode
		    + "); chmod 600 " + keyFile;
		return nullptr;
	}
	auto s = std::make_unique<LimitedSslServer>(limits, certFile.c_str(), keyFile.c_str());
	if (!s->is_valid()) {
		error = "cannot load " + certFile + " and " + keyFile
		    + " as a PEM certificate and key";
		return nullptr;
	}
	/* Mozilla's "intermediate" profile (v5.7): TLS 1.2 and 1.3, ECDHE (and DHE, which OpenSSL
	 * offers only with DH parameters, which are not set) with AEAD suites only. */
	SSL_CTX *ctx = s->ssl_context();
	if (SSL_CTX_set_min_proto_version(ctx, TLS1_2_VERSION) != 1
	    || SSL_CTX_set_cipher_list(ctx, kTls12Ciphers) != 1
	    || SSL_CTX_set_ciphersuites(ctx, kTls13Suites) != 1) {
		error
		    = "OpenSSL refuses the TLS 1.2 / 1.3 suites of Mozilla's intermediate profile";
		return nullptr;
	}
	SSL_CTX_set_options(ctx, SSL_OP_NO_RENEGOTIATION | SSL_OP_CIPHER_SERVER_PREFERENCE);
	return s;
}

} // namespace relicscan::station
