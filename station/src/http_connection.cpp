#include "http_connection.h"

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <map>
#include <mutex>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <openssl/err.h>
#include <openssl/ssl.h>

#include "relicscan/common/log.h"

/* Last: its resolv.h defines _res, which breaks headers included after it. */
#include <httplib.h>

namespace relicscan::station {

namespace {

/* Waits until fd is ready for events or timeoutMs passes; false on timeout or error. */
bool waitFor(int fd, short events, int timeoutMs)
{
	pollfd p{fd, events, 0};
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
	sockaddr_storage ss{};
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
	sockaddr_storage ss{};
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
	PlainStream(int fd, int timeoutMs) : fd_(fd), timeoutMs_(timeoutMs) {}

	bool is_readable() const override { return waitFor(fd_, POLLIN, timeoutMs_); }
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
	void get_remote_ip_and_port(std::string &ip, int &port) const override { peerOf(fd_, ip, port); }
	void get_local_ip_and_port(std::string &ip, int &port) const override { localOf(fd_, ip, port); }
	socket_t socket() const override { return fd_; }
	/* Bytes already read from the socket and not yet handed out (TLS records). */
	virtual bool buffered() const { return false; }

protected:
	/* Not closed by the peer: readable with nothing to read means EOF. */
	bool alive() const
	{
		pollfd p{fd_, POLLIN, 0};
		if (::poll(&p, 1, 0) <= 0)
			return true;
		char c;
		return ::recv(fd_, &c, 1, MSG_PEEK | MSG_DONTWAIT) > 0;
	}

	int fd_;
	int timeoutMs_;
};

/* The same over a TLS session on the socket. */
class TlsStream : public PlainStream
{
public:
	TlsStream(int fd, SSL *ssl, int timeoutMs) : PlainStream(fd, timeoutMs), ssl_(ssl) {}

	bool is_readable() const override { return buffered() || waitFor(fd_, POLLIN, timeoutMs_); }
	bool buffered() const override { return SSL_pending(ssl_) > 0; }
	bool is_writable() const override { return waitFor(fd_, POLLOUT, timeoutMs_) && alive(); }
	ssize_t read(char *ptr, size_t size) override
	{
		for (;;) {
			if (SSL_pending(ssl_) == 0 && !waitFor(fd_, POLLIN, timeoutMs_))
				return -1;
			const int n = SSL_read(ssl_, ptr, static_cast<int>(std::min<size_t>(size, INT32_MAX)));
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
			const int n = SSL_write(ssl_, ptr, static_cast<int>(std::min<size_t>(size, INT32_MAX)));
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
	explicit ClientCounts(int max) : max_(max) {}
	bool acquire(const std::string &addr)
	{
		std::lock_guard lock(mutex_);
		int &n = counts_[addr];
		if (n >= max_)
			return false;
		++n;
		return true;
	}
	void release(const std::string &addr)
	{
		std::lock_guard lock(mutex_);
		auto it = counts_.find(addr);
		if (it != counts_.end() && --it->second <= 0)
			counts_.erase(it);
	}

private:
	const int max_;
	std::mutex mutex_;
	std::map<std::string, int> counts_;
};

const std::string kTooMany = [] {
	const std::string body = "{\"error\":\"too_many_connections\",\"detail\":\"too many connections from this client "
				 "at once; retry when one of them is done\"}";
	return "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\nContent-Length: " +
	       std::to_string(body.size()) + "\r\nRetry-After: 1\r\nConnection: close\r\n\r\n" + body;
}();

/* cpp-httplib's keep-alive loop (detail::process_server_socket_core in 0.11): requests on one
 * connection until the client closes it, it idles past the keep-alive timeout, the count is used
 * up, or the server stops. */
template <typename Serve>
void keepAlive(PlainStream &strm, const ConnectionLimits &l, const std::atomic<socket_t> &listening,
	       Serve &&serveOne)
{
	const int fd = strm.socket();
	for (int count = l.keepAliveMaxCount; count > 0 && listening != INVALID_SOCKET; --count) {
		/* Idle: wake every 100 ms to see whether the server stopped. */
		bool readable = strm.buffered();
		for (int waited = 0; !readable && waited < l.keepAliveTimeoutS * 1000 && listening != INVALID_SOCKET;
		     waited += 100)
			readable = waitFor(fd, POLLIN, 100);
		if (!readable)
			return;
		bool closed = false;
		if (!serveOne(strm, count == 1, closed) || closed)
			return;
	}
}

template <typename Base>
class Limited : public Base
{
public:
	template <typename... Args>
	Limited(const ConnectionLimits &l, Args &&...args) : Base(std::forward<Args>(args)...), limits_(l),
							    counts_(l.maxPerClient)
	{
	}

protected:
	bool overLimit(int fd, std::string &addr)
	{
		int port = 0;
		peerOf(fd, addr, port);
		if (counts_.acquire(addr))
			return false;
		log::category("http")->warn("{}: more than {} connections at once, refused", addr, limits_.maxPerClient);
		return true;
	}
	bool serveOne(httplib::Stream &strm, bool last, bool &closed)
	{
		return this->process_request(strm, last, closed, nullptr);
	}
	static void closeSocket(int fd)
	{
		::shutdown(fd, SHUT_RDWR);
		::close(fd);
	}

	const ConnectionLimits limits_;
	ClientCounts counts_;
};

class LimitedServer final : public Limited<httplib::Server>
{
public:
	explicit LimitedServer(const ConnectionLimits &l) : Limited(l) {}

private:
	bool process_and_close_socket(socket_t fd) override
	{
		std::string addr;
		PlainStream strm(fd, limits_.timeoutS * 1000);
		if (overLimit(fd, addr)) {
			(void)strm.write(kTooMany.data(), kTooMany.size());
			closeSocket(fd);
			return true;
		}
		keepAlive(strm, limits_, svr_sock_,
			  [this](httplib::Stream &s, bool last, bool &closed) { return serveOne(s, last, closed); });
		counts_.release(addr);
		closeSocket(fd);
		return true;
	}
};

class LimitedSslServer final : public Limited<httplib::SSLServer>
{
public:
	LimitedSslServer(const ConnectionLimits &l, const char *cert, const char *key) : Limited(l, cert, key) {}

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
		/* The handshake under the same timeouts as a request (a blocking socket with SO_*TIMEO). */
		timeval tv{limits_.timeoutS, 0};
		::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
		::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
		SSL *ssl = SSL_new(ssl_context());
		if (ssl && SSL_set_fd(ssl, fd) == 1 && SSL_accept(ssl) == 1) {
			TlsStream strm(fd, ssl, limits_.timeoutS * 1000);
			keepAlive(strm, limits_, svr_sock_,
				  [this](httplib::Stream &s, bool last, bool &closed) { return serveOne(s, last, closed); });
			SSL_shutdown(ssl);
		}
		ERR_clear_error();
		SSL_free(ssl);
		counts_.release(addr);
		closeSocket(fd);
		return true;
	}
};

} // namespace

std::unique_ptr<httplib::Server> makeLimitedServer(const ConnectionLimits &limits, const std::string &certFile,
						   const std::string &keyFile, std::string &error)
{
	if (certFile.empty())
		return std::make_unique<LimitedServer>(limits);
	auto s = std::make_unique<LimitedSslServer>(limits, certFile.c_str(), keyFile.c_str());
	if (!s->is_valid()) {
		error = "cannot load " + certFile + " and " + keyFile + " as a PEM certificate and key";
		return nullptr;
	}
	return s;
}

} // namespace relicscan::station
