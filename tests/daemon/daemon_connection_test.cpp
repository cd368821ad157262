/* The daemon's connections: a client that opens connections and stalls them keeps at most
 * [http] max_connections_per_client of them served (the rest answered 503 at once), the other
 * clients are served meanwhile, a stalled connection is closed after [http] timeout_s; and HTTPS
 * with a certificate (the TLS handshake and records on the same limits). Raw sockets on loopback,
 * the stalling client on 127.0.0.2. */
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/rsa.h>
#include <openssl/ssl.h>
#include <openssl/x509.h>

#include "daemon_harness.h"
#include "test_data.h"

namespace relicscan::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace std::chrono_literals;

class DaemonConnections : public ::testing::Test
{
protected:
	void SetUp() override
	{
		std::string error;
		ASSERT_FALSE(rigCalibrationCache(error).empty()) << error;
	}

	std::unique_ptr<Daemon> startDaemon(DaemonOptions o)
	{
		o.stateDir = tmp_.path() / "state";
		return startCalibratedDaemon(o);
	}

	TempDir tmp_;
};

TEST_F(DaemonConnections, AStallingClientKeepsItsLimitTheOthersAreServedStalledOnesAreClosed)
{
	DaemonOptions o;
	o.http = "max_connections_per_client = 3\n";
	o.views = 3;
	auto d = startDaemon(o); // timeout_s = 5 (the harness)
	ASSERT_TRUE(d->running());

	/* 12 connections from 127.0.0.2, each with half a request line and then nothing. */
	std::vector<int> stalled;
	for (int i = 0; i < 12; ++i) {
		const int fd = connectFrom("127.0.0.2", d->port());
		ASSERT_GE(fd, 0) << std::strerror(errno);
		const std::string part = "GET /api/v1/health HTTP/1.1\r\nHost: x\r\n";
		ASSERT_EQ(::send(fd, part.data(), part.size(), MSG_NOSIGNAL), static_cast<ssize_t>(part.size()));
		stalled.push_back(fd);
	}
	/* Nine of them are answered 503 and closed at once (well before the 5 s read timeout); three
	 * are being served, waiting for the rest of their request. */
	std::this_thread::sleep_for(1s);
	int refused = 0;
	std::vector<int> held;
	for (int fd : stalled) {
		bool closed = false;
		const std::string got = readUntilClosed(fd, 100ms, closed);
		if (closed) {
			EXPECT_EQ(got.rfind("HTTP/1.1 503", 0), 0u) << got;
			EXPECT_NE(got.find("too_many_connections"), std::string::npos) << got;
			EXPECT_NE(got.find("Retry-After: 1"), std::string::npos) << got;
			++refused;
			::close(fd);
		} else {
			EXPECT_TRUE(got.empty()) << got;
			held.push_back(fd);
		}
	}
	EXPECT_EQ(refused, 9);
	ASSERT_EQ(held.size(), 3u);

	/* Meanwhile another client is served, again and again, and so are 127.0.0.2's three. */
	for (int i = 0; i < 5; ++i) {
		auto c = d->client();
		auto r = c->Get("/api/v1/status");
		ASSERT_TRUE(r) << "request " << i;
		EXPECT_EQ(r->status, 200);
	}
	EXPECT_EQ(d->status()["state"], "idle");

	/* The held ones are closed by the server after the head's deadline (5 s), with a 408 for the
	 * request that never ended. */
	for (int fd : held) {
		bool closed = false;
		const std::string got = readUntilClosed(fd, 15s, closed);
		EXPECT_TRUE(closed) << "a stalled connection was kept past timeout_s";
		EXPECT_EQ(got.rfind("HTTP/1.1 408", 0), 0u) << got;
		::close(fd);
	}

	/* Its slots are free again: a whole request from 127.0.0.2 is answered. */
	const int fd = connectFrom("127.0.0.2", d->port());
	ASSERT_GE(fd, 0);
	const std::string req = "GET /api/v1/health HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
	ASSERT_EQ(::send(fd, req.data(), req.size(), MSG_NOSIGNAL), static_cast<ssize_t>(req.size()));
	bool closed = false;
	const std::string got = readUntilClosed(fd, 5s, closed);
	::close(fd);
	EXPECT_EQ(got.rfind("HTTP/1.1 200", 0), 0u) << got;
	EXPECT_NE(got.find("\"ok\":true"), std::string::npos) << got;
	EXPECT_NE(d->log().find("127.0.0.2: more than 3 connections at once, refused"), std::string::npos) << d->log();
	/* The other refusals of that minute are not a line each (a summary line a minute). */
	const std::string log = d->log();
	size_t lines = 0;
	for (size_t p = log.find("connections at once"); p != std::string::npos; p = log.find("connections at once", p + 1))
		++lines;
	EXPECT_EQ(lines, 1u) << log;
}

/* A self-signed certificate for 127.0.0.1 (RSA 2048, a day), PEM. */
void writeSelfSigned(const fs::path &cert, const fs::path &key)
{
	EVP_PKEY *pkey = EVP_RSA_gen(2048);
	ASSERT_NE(pkey, nullptr);
	X509 *x = X509_new();
	ASN1_INTEGER_set(X509_get_serialNumber(x), 1);
	X509_gmtime_adj(X509_getm_notBefore(x), 0);
	X509_gmtime_adj(X509_getm_notAfter(x), 86400);
	X509_set_pubkey(x, pkey);
	X509_NAME *name = X509_get_subject_name(x);
	X509_NAME_add_entry_by_txt(name, "CN", MBSTRING_ASC, reinterpret_cast<const unsigned char *>("127.0.0.1"), -1, -1, 0);
	X509_set_issuer_name(x, name);
	ASSERT_GT(X509_sign(x, pkey, EVP_sha256()), 0);
	FILE *f = std::fopen(cert.c_str(), "w");
	ASSERT_NE(f, nullptr);
	PEM_write_X509(f, x);
	std::fclose(f);
	f = std::fopen(key.c_str(), "w");
	ASSERT_NE(f, nullptr);
	PEM_write_PrivateKey(f, pkey, nullptr, nullptr, 0, nullptr, nullptr);
	std::fclose(f);
	fs::permissions(key, fs::perms::owner_read | fs::perms::owner_write);
	X509_free(x);
	EVP_PKEY_free(pkey);
}

/* Whether a TLS handshake with the daemon succeeds when the client offers only these versions
 * and suites (the negotiated suite's name in `suite`). */
bool handshakeWith(int port, int minVersion, int maxVersion, const char *ciphers, const char *suites, std::string &suite)
{
	SSL_CTX *ctx = SSL_CTX_new(TLS_client_method());
	SSL_CTX_set_min_proto_version(ctx, minVersion);
	SSL_CTX_set_max_proto_version(ctx, maxVersion);
	SSL_CTX_set_security_level(ctx, 0);
	if (ciphers)
		SSL_CTX_set_cipher_list(ctx, ciphers);
	if (suites)
		SSL_CTX_set_ciphersuites(ctx, suites);
	const int fd = connectFrom("127.0.0.1", port);
	SSL *ssl = SSL_new(ctx);
	SSL_set_fd(ssl, fd);
	const bool ok = fd >= 0 && SSL_connect(ssl) == 1;
	suite = ok ? SSL_get_cipher_name(ssl) : "";
	if (ok)
		SSL_shutdown(ssl);
	SSL_free(ssl);
	SSL_CTX_free(ctx);
	ERR_clear_error();
	if (fd >= 0)
		::close(fd);
	return ok;
}

TEST_F(DaemonConnections, HttpsWithACertificateServesTheApiAndKeepsTheLimit)
{
	const fs::path cert = tmp_.path() / "cert.pem", key = tmp_.path() / "key.pem";
	writeSelfSigned(cert, key);
	if (HasFatalFailure())
		return;
	DaemonOptions o;
	o.http = "tls_cert = \"" + cert.string() + "\"\ntls_key = \"" + key.string() + "\"\nmax_connections_per_client = 2\n";
	o.tls = true;
	auto d = startDaemon(o);
	ASSERT_TRUE(d->running());

	/* The API over TLS, with the token; keep-alive: several requests on one connection. */
	auto c = d->client();
	for (int i = 0; i < 3; ++i) {
		auto r = c->Get("/api/v1/status");
		ASSERT_TRUE(r) << httplib::to_string(r.error());
		EXPECT_EQ(r->status, 200);
		EXPECT_EQ(json::parse(r->body)["state"], "idle");
	}
	httplib::Client anon(d->baseUrl());
	anon.enable_server_certificate_verification(false);
	auto r = anon.Get("/api/v1/status");
	ASSERT_TRUE(r);
	EXPECT_EQ(r->status, 401);

	/* Mozilla's intermediate profile: TLS 1.2 with ECDHE and an AEAD suite, TLS 1.3; not RSA key
	 * exchange, CBC, SHA-1 or TLS 1.1. */
	std::string suite;
	EXPECT_TRUE(handshakeWith(d->port(), TLS1_2_VERSION, TLS1_2_VERSION, "ECDHE-RSA-AES128-GCM-SHA256", nullptr, suite));
	EXPECT_EQ(suite, "ECDHE-RSA-AES128-GCM-SHA256");
	EXPECT_TRUE(handshakeWith(d->port(), TLS1_2_VERSION, TLS1_2_VERSION, "ECDHE-RSA-CHACHA20-POLY1305", nullptr, suite));
	EXPECT_TRUE(handshakeWith(d->port(), TLS1_3_VERSION, TLS1_3_VERSION, nullptr, "TLS_AES_256_GCM_SHA384", suite));
	EXPECT_EQ(suite, "TLS_AES_256_GCM_SHA384");
	for (const char *weak : {"AES128-SHA", "AES256-GCM-SHA384", "ECDHE-RSA-AES128-SHA", "ECDHE-RSA-AES128-SHA256"})
		EXPECT_FALSE(handshakeWith(d->port(), TLS1_2_VERSION, TLS1_2_VERSION, weak, nullptr, suite)) << weak << ": " << suite;
	EXPECT_FALSE(handshakeWith(d->port(), TLS1_VERSION, TLS1_1_VERSION, "ALL:@SECLEVEL=0", nullptr, suite)) << suite;

	/* Plain HTTP to the HTTPS port gets no HTTP answer. */
	httplib::Client plain("127.0.0.1", d->port());
	plain.set_read_timeout(3, 0);
	auto p = plain.Get("/api/v1/health");
	EXPECT_TRUE(!p || p->status != 200);

	/* Connections from 127.0.0.2 that start no handshake: two are held (until timeout_s), the
	 * third is closed at once; the daemon goes on serving over TLS meanwhile. */
	std::vector<int> stalled;
	for (int i = 0; i < 2; ++i)
		stalled.push_back(connectFrom("127.0.0.2", d->port()));
	std::this_thread::sleep_for(300ms); /* taken by pool threads, in order */
	const int third = connectFrom("127.0.0.2", d->port());
	ASSERT_GE(third, 0);
	bool thirdClosed = false;
	EXPECT_EQ(readUntilClosed(third, 2s, thirdClosed), "");
	EXPECT_TRUE(thirdClosed) << "a third stalled connection was not refused";
	::close(third);
	for (int fd : stalled) {
		bool closed = false;
		readUntilClosed(fd, 200ms, closed);
		EXPECT_FALSE(closed) << "a stalled handshake within the limit was closed before timeout_s";
	}
	for (int i = 0; i < 3; ++i) {
		auto s = c->Get("/api/v1/health");
		ASSERT_TRUE(s);
		EXPECT_EQ(s->status, 200);
	}
	for (int fd : stalled) {
		ASSERT_GE(fd, 0);
		bool closed = false;
		readUntilClosed(fd, 12s, closed);
		EXPECT_TRUE(closed);
		::close(fd);
	}
}

TEST_F(DaemonConnections, AKeyFileOpenToOthersIsRefusedWithOneLine)
{
	const fs::path cert = tmp_.path() / "cert.pem", key = tmp_.path() / "key.pem";
	writeSelfSigned(cert, key);
	if (HasFatalFailure())
		return;
	fs::permissions(key, fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read | fs::perms::others_read);
	DaemonOptions o;
	o.stateDir = tmp_.path() / "state";
	installRigCalibration(o.stateDir);
	o.http = "tls_cert = \"" + cert.string() + "\"\ntls_key = \"" + key.string() + "\"\n";
	o.tls = true;
	Daemon d(o);
	std::string error;
	EXPECT_FALSE(d.start(error)) << "a world-readable key was taken";
	const std::string log = d.log();
	EXPECT_NE(log.find("key file " + key.string() + " is open to group or others (mode 0644); chmod 600"), std::string::npos)
		<< log;
}

} // namespace
} // namespace relicscan::test
