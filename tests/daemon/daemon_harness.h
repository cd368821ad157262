#pragma once
/* The station daemon as a child process of a test, on the virtual rig, on a loopback port, with a
 * state dir of its own; an HTTP client with its token; the server-sent events it sends. */

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <httplib.h>
#include <nlohmann/json.hpp>

namespace relicscan::test {

/* A free loopback TCP port (bound and released: good enough for a test). */
int freeLoopbackPort();

std::string sha256Hex(const std::string &bytes);
std::string readFile(const std::filesystem::path &path);

struct DecodedPng {
	bool ok = false;
	int width = 0, height = 0;
	std::vector<uint8_t> rgba;
};
DecodedPng decodePng(const std::string &bytes);

struct DaemonOptions {
	std::filesystem::path stateDir;
	std::string extraConfig;  // appended TOML (sections not otherwise written)
	std::string http;         // more [http] lines ("tls_cert = ...\n")
	bool tls = false;         // the http lines configure HTTPS: the harness speaks it (no verification)
	int views = 3;
	std::string scene;        // scene TOML put before the harness's [rig] and [scan] (a [sherd], a [relic])
	int minFreeMb = 1;
	std::string drivers = "turntable = \"sim\"\ncamera = \"sim\"\nprojector = \"sim\"\n";
};

class Daemon
{
public:
	explicit Daemon(DaemonOptions options);
	~Daemon(); // SIGKILL if still running

	/* Writes the config and the scene, starts the process, waits until /health answers. */
	bool start(std::string &error);
	/* SIGTERM and wait (exit code), or SIGKILL. */
	int terminate(std::chrono::seconds timeout = std::chrono::seconds(60));
	void kill9();
	void signal(int sig);
	bool running();

	int port() const { return port_; }
	pid_t pid() const { return pid_; }
	/* The process's peak resident set (VmHWM), in KiB; -1 when it cannot be read. */
	long vmHwmKb() const;
	const std::filesystem::path &configFile() const { return config_; }
	const std::filesystem::path &logFile() const { return log_; }
	std::string log() const { return readFile(log_); }
	std::string token() const;
	httplib::Headers auth() const { return {{"Authorization", "Bearer " + token()}}; }
	std::unique_ptr<httplib::Client> client() const;
	std::string baseUrl() const; // "http://127.0.0.1:PORT" or https

	nlohmann::json status();
	/* Polls /status until pred holds (true) or the timeout passes (false). */
	bool waitStatus(const std::function<bool(const nlohmann::json &)> &pred, std::chrono::seconds timeout,
			std::chrono::milliseconds every = std::chrono::milliseconds(100));

private:
	DaemonOptions options_;
	std::filesystem::path config_, log_, scene_;
	int port_ = 0;
	pid_t pid_ = -1;
};

/* A TCP connection from source address `from` (a loopback address) to 127.0.0.1:port; -1 on
 * failure. */
int connectFrom(const char *from, int port);
/* What the server sends until it closes the connection or `wait` passes; closed says which. */
std::string readUntilClosed(int fd, std::chrono::milliseconds wait, bool &closed);

/* The small virtual rig's calibration, made once by a daemon at its first start (it calibrates by
 * itself) and kept in the build tree: ctest runs each test in a process of its own, and the first
 * one to get here calibrates under a lock while the others wait. Holds current.yml, current.json
 * and status.json (the /status calibration block). Empty with the reason on failure. */
std::filesystem::path rigCalibrationCache(std::string &error);
/* Copies it (made first when absent) into a state dir's calibration/. */
void installRigCalibration(const std::filesystem::path &stateDir);
/* A daemon on o.stateDir (which must be set) with the rig's calibration installed there, started
 * (a failure to start is a test failure, with the daemon's reason). */
std::unique_ptr<Daemon> startCalibratedDaemon(DaemonOptions o);

/* An /events stream read on a thread. */
class EventStream
{
public:
	struct Event {
		std::string name;
		nlohmann::json data;
	};
	EventStream(const Daemon &daemon);
	~EventStream();
	/* The next event for which pred holds (earlier ones are dropped), or nullopt at the timeout. */
	std::optional<Event> waitFor(const std::function<bool(const Event &)> &pred, std::chrono::seconds timeout);
	std::vector<Event> all() const;

private:
	std::unique_ptr<httplib::Client> client_;
	std::thread thread_;
	std::atomic<bool> stop_{false};
	mutable std::mutex mutex_;
	std::condition_variable cv_;
	std::deque<Event> pending_;
	std::vector<Event> seen_;
	std::string buffer_;
};

} // namespace relicscan::test
