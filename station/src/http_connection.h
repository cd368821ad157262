#pragma once

#include <memory>
#include <string>

namespace httplib {
class Server;
}

namespace relicscan::station {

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
struct ConnectionLimits {
	int maxPerClient = 8;
	int timeoutS = 10;         // read and write timeouts (also the TLS handshake's)
	int keepAliveTimeoutS = 5; // an idle keep-alive connection is closed after this
	int keepAliveMaxCount = 100;
};

/* Plain HTTP when certFile is empty. nullptr with error set when the certificate or key cannot be
 * loaded. */
std::unique_ptr<httplib::Server> makeLimitedServer(const ConnectionLimits &limits, const std::string &certFile,
						   const std::string &keyFile, std::string &error);

} // namespace relicscan::station
