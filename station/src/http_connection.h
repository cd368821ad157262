#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace httplib
{
class Server;
}

namespace relicscan::station
{

/*
 * The daemon's HTTP(S) server with a limit on the connections served at once per client address.
 *
 * cpp-httplib serves each accepted connection on a pool thread for as long as the client keeps it
 * (keep-alive) or stalls it (up to the read timeout), and has no per-client limit: one client that
 * opens connections and sends nothing holds every thread of the pool. Here each connection is
 * counted against its peer's address when a pool thread takes it; past maxPerClient it is answered
 * at once with 503 ("too many connections from this client", Retry-After: 1) and closed, so a
 * stalled or greedy client keeps at most maxPerClient threads and the others serve everyone else.
 * Over TLS the count is taken before the handshake and a connection past the limit is closed
 * without one.
 * The connection itself (keep-alive loop, read and write timeouts, TLS over OpenSSL with the
 * server's SSL_CTX) is served as cpp-httplib does it, through its protected process_request.
 */
/*
 * Before cpp-httplib parses anything, the front reads each request's head itself, under bounds
 * (cpp-httplib 0.11 has none of them: it reads headers a byte at a time with no count, size or
 * deadline, and reads chunked or unframed bodies whole):
 * - the request line at most maxRequestLine bytes (else 414), the head at most maxHeadBytes and
 *   maxHeaders lines (else 431), all of it within headTimeoutMs of its first byte (else 408);
 * - the body by its framing: Content-Length over maxBody is refused (413) before a byte of it is
 *   read; a chunked body is decoded here and refused (413) as soon as its chunks pass maxBody; a
 *   request with neither has no body (RFC 9112 6.3: what follows is the next request); both, or a
 *   coding other than chunked, 400 / 501; a body for a route that takes none (bodyAllowed) 404;
 *   the whole body within bodyTimeoutMs;
 * - then cpp-httplib gets the head (Content-Length rewritten) and the body from memory, and writes
 *   its response to the socket.
 * A refusal is answered with one JSON error and Connection: close, the connection drained (at most
 * 8 MiB / 1 s, so that the client reads the answer rather than a reset) and closed. Memory per
 * connection: maxHeadBytes + 4 KiB + maxBody.
 */
struct ConnectionLimits {
	int maxPerClient = 8;
	int timeoutS = 10; // read and write timeouts (also the TLS handshake's)
	int keepAliveTimeoutS = 5; // an idle keep-alive connection is closed after this
	int keepAliveMaxCount = 100;
	size_t maxRequestLine = 8192;
	size_t maxHeadBytes = 16384;
	int maxHeaders = 64;
	size_t maxBody = 64 * 1024;
	int headTimeoutMs = 5000;
	int bodyTimeoutMs = 10000;
	/* Whether a request with this method and path may carry a body (empty: any). */
	std::function<bool(const std::string &method, const std::string &path)> bodyAllowed;
	/* Headers added to every answer of the front's own (the API adds them to its answers). */
	std::vector<std::pair<std::string, std::string>> headers;
};

/* Plain HTTP when certFile is empty. nullptr with error set when the certificate or key cannot be
 * loaded. */
std::unique_ptr<httplib::Server> makeLimitedServer(const ConnectionLimits &limits,
    const std::string &certFile, const std::string &keyFile, std::string &error);

/* The ranges of a Range header on a body of `size` bytes (RFC 9110 14.2), checked: 0 when the
 * header is absent or not a byte-range set (ignored: the whole body), 1 with [first, last] for one
 * satisfiable range (clamped to the body), 2 for several satisfiable, non-overlapping ranges
 * (ignored too: the whole body; cpp-httplib's multipart answers are built in memory), -1 for an
 * unsatisfiable set, too many ranges or overlapping ones (416). */
int checkRanges(
    const std::string &header, uint64_t size, size_t maxRanges, uint64_t &first, uint64_t &last);

/* For the fuzz target (tests/fuzz): the bytes as one plain connection's input to a server made by
 * makeLimitedServer, through the front and the server's routes; the answers are dropped. */
void serveBytes(httplib::Server &server, const std::string &bytes);

} // namespace relicscan::station
