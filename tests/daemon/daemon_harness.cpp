#include "daemon_harness.h"

#include <arpa/inet.h>

#include <cerrno>
#include <csignal>
#include <cstring>

#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <openssl/evp.h>
#include <png.h>
#include <poll.h>
#include <sys/file.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

namespace relicscan::test {

namespace fs = std::filesystem;
using json = nlohmann::json;

int freeLoopbackPort()
{
	const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
	sockaddr_in a{};
	a.sin_family = AF_INET;
	a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	a.sin_port = 0;
	socklen_t len = sizeof a;
	int port = 0;
	if (::bind(fd, reinterpret_cast<sockaddr *>(&a), sizeof a) == 0 &&
	    ::getsockname(fd, reinterpret_cast<sockaddr *>(&a), &len) == 0)
		port = ntohs(a.sin_port);
	::close(fd);
	return port;
}

std::string sha256Hex(const std::string &bytes)
{
	unsigned char md[EVP_MAX_MD_SIZE];
	unsigned int n = 0;
	EVP_Digest(bytes.data(), bytes.size(), md, &n, EVP_sha256(), nullptr);
	static const char *hex = "0123456789abcdef";
	std::string out;
	for (unsigned i = 0; i < n; ++i) {
		out += hex[md[i] >> 4];
		out += hex[md[i] & 15];
	}
	return out;
}

std::string readFile(const fs::path &path)
{
	std::ifstream in(path, std::ios::binary);
	return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

DecodedPng decodePng(const std::string &bytes)
{
	DecodedPng d;
	png_image img{};
	img.version = PNG_IMAGE_VERSION;
	if (!png_image_begin_read_from_memory(&img, bytes.data(), bytes.size()))
		return d;
	img.format = PNG_FORMAT_RGBA;
	d.rgba.resize(PNG_IMAGE_SIZE(img));
	if (!png_image_finish_read(&img, nullptr, d.rgba.data(), 0, nullptr)) {
		png_image_free(&img);
		return d;
	}
	d.width = static_cast<int>(img.width);
	d.height = static_cast<int>(img.height);
	d.ok = true;
	return d;
}

Daemon::Daemon(DaemonOptions options) : options_(std::move(options))
{
	config_ = options_.stateDir.parent_path() / (options_.stateDir.filename().string() + ".toml");
	log_ = options_.stateDir.parent_path() / (options_.stateDir.filename().string() + ".log");
	scene_ = options_.stateDir.parent_path() / "scene.toml";
}

Daemon::~Daemon()
{
	if (pid_ > 0)
		kill9();
}

bool Daemon::start(std::string &error)
{
	port_ = freeLoopbackPort();
	{
		std::ofstream s(scene_);
		s << options_.scene << "[rig]\npreset = \"small\"\n[scan]\nviews = " << options_.views << "\n";
	}
	{
		std::ofstream c(config_);
		c << "[http]\nbind = \"127.0.0.1\"\nport = " << port_ << "\ntoken_file = \""
		  << (options_.stateDir / "token").string() << "\"\ntimeout_s = 5\n" << options_.http
		  << "[storage]\nstate_dir = \"" << options_.stateDir.string() << "\"\nmin_free_mb = " << options_.minFreeMb
		  << "\n[drivers]\n" << options_.drivers << "[sim]\nscene = \"" << scene_.string() << "\"\n"
		  << "[scan]\nviews = " << options_.views << "\n[station]\navahi_service = \"\"\n" << options_.extraConfig;
	}
	pid_ = ::fork();
	if (pid_ == 0) {
		const int fd = ::open(log_.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
		::dup2(fd, 1);
		::dup2(fd, 2);
		::setpgid(0, 0);
		::execl(RELICSCAN_BINARY, RELICSCAN_BINARY, "daemon", "--config", config_.c_str(), static_cast<char *>(nullptr));
		::_exit(127);
	}
	const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
	while (std::chrono::steady_clock::now() < until) {
		int st = 0;
		if (::waitpid(pid_, &st, WNOHANG) == pid_) {
			pid_ = -1;
			error = "the daemon exited: " + log();
			return false;
		}
		httplib::Client c(baseUrl());
		c.enable_server_certificate_verification(false);
		c.set_connection_timeout(1, 0);
		if (auto r = c.Get("/api/v1/health"); r && r->status == 200)
			return true;
		std::this_thread::sleep_for(std::chrono::milliseconds(100));
	}
	error = "the daemon did not answer /health within 60 s: " + log();
	return false;
}

long Daemon::vmHwmKb() const
{
	if (pid_ <= 0)
		return -1;
	std::ifstream in("/proc/" + std::to_string(pid_) + "/status");
	std::string line;
	while (std::getline(in, line))
		if (line.rfind("VmHWM:", 0) == 0)
			return std::stol(line.substr(6));
	return -1;
}

int connectFrom(const char *from, int port)
{
	const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
	if (fd < 0)
		return -1;
	sockaddr_in src{};
	src.sin_family = AF_INET;
	::inet_pton(AF_INET, from, &src.sin_addr);
	sockaddr_in dst{};
	dst.sin_family = AF_INET;
	dst.sin_port = htons(static_cast<uint16_t>(port));
	::inet_pton(AF_INET, "127.0.0.1", &dst.sin_addr);
	if (::bind(fd, reinterpret_cast<sockaddr *>(&src), sizeof src) < 0 ||
	    ::connect(fd, reinterpret_cast<sockaddr *>(&dst), sizeof dst) < 0) {
		::close(fd);
		return -1;
	}
	return fd;
}

std::string readUntilClosed(int fd, std::chrono::milliseconds wait, bool &closed)
{
	std::string got;
	closed = false;
	const auto until = std::chrono::steady_clock::now() + wait;
	for (;;) {
		const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - std::chrono::steady_clock::now());
		if (left.count() <= 0)
			return got;
		pollfd p{fd, POLLIN, 0};
		if (::poll(&p, 1, static_cast<int>(left.count())) <= 0)
			return got;
		char buf[4096];
		const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
		if (n <= 0) {
			closed = true;
			return got;
		}
		got.append(buf, static_cast<size_t>(n));
	}
}

bool Daemon::running()
{
	if (pid_ <= 0)
		return false;
	int st = 0;
	if (::waitpid(pid_, &st, WNOHANG) == pid_) {
		pid_ = -1;
		return false;
	}
	return true;
}

int Daemon::terminate(std::chrono::seconds timeout)
{
	if (pid_ <= 0)
		return -1;
	::kill(pid_, SIGTERM);
	const auto until = std::chrono::steady_clock::now() + timeout;
	while (std::chrono::steady_clock::now() < until) {
		int st = 0;
		if (::waitpid(pid_, &st, WNOHANG) == pid_) {
			pid_ = -1;
			return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
		}
		std::this_thread::sleep_for(std::chrono::milliseconds(50));
	}
	kill9();
	return -2;
}

void Daemon::signal(int sig)
{
	if (pid_ > 0)
		::kill(pid_, sig);
}

void Daemon::kill9()
{
	if (pid_ <= 0)
		return;
	::kill(pid_, SIGKILL);
	int st = 0;
	::waitpid(pid_, &st, 0);
	pid_ = -1;
}

std::string Daemon::token() const
{
	std::string t = readFile(options_.stateDir / "token");
	while (!t.empty() && (t.back() == '\n' || t.back() == ' '))
		t.pop_back();
	return t;
}

std::string Daemon::baseUrl() const
{
	return std::string(options_.tls ? "https" : "http") + "://127.0.0.1:" + std::to_string(port_);
}

std::unique_ptr<httplib::Client> Daemon::client() const
{
	auto c = std::make_unique<httplib::Client>(baseUrl());
	c->enable_server_certificate_verification(false);
	c->set_connection_timeout(5, 0);
	c->set_read_timeout(120, 0);
	c->set_default_headers(auth());
	return c;
}

json Daemon::status()
{
	auto c = client();
	auto r = c->Get("/api/v1/status");
	if (!r || r->status != 200)
		return json();
	return json::parse(r->body, nullptr, false);
}

bool Daemon::waitStatus(const std::function<bool(const json &)> &pred, std::chrono::seconds timeout,
			std::chrono::milliseconds every)
{
	const auto until = std::chrono::steady_clock::now() + timeout;
	while (std::chrono::steady_clock::now() < until) {
		const json s = status();
		if (s.is_object() && pred(s))
			return true;
		std::this_thread::sleep_for(every);
	}
	return false;
}

fs::path rigCalibrationCache(std::string &error)
{
	const fs::path cache = RELICSCAN_DAEMON_TEST_CACHE;
	fs::create_directories(cache.parent_path());
	const int lock = ::open((cache.string() + ".lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
	if (lock < 0) {
		error = "cannot open the cache's lock";
		return {};
	}
	::flock(lock, LOCK_EX);
	struct Unlock {
		int fd;
		~Unlock()
		{
			::flock(fd, LOCK_UN);
			::close(fd);
		}
	} unlock{lock};
	if (fs::exists(cache / "current.yml") && fs::exists(cache / "status.json"))
		return cache;
	const fs::path first = cache.string() + ".first";
	fs::remove_all(first);
	fs::create_directories(first);
	DaemonOptions o;
	o.stateDir = first / "state";
	Daemon d(o);
	if (!d.start(error))
		return {};
	const bool calibrated = d.waitStatus(
		[](const json &s) { return s["calibration"].value("present", false) && s["job"].is_null(); },
		std::chrono::seconds(900), std::chrono::milliseconds(500));
	const json s = d.status();
	if (!calibrated || s["state"] != "done") {
		error = "the first start did not calibrate the rig: " + s.dump() + "\n" + d.log();
		return {};
	}
	if (d.terminate() != 0) {
		error = "the daemon did not stop cleanly: " + d.log();
		return {};
	}
	const fs::path tmp = cache.string() + ".tmp";
	fs::remove_all(tmp);
	fs::copy(o.stateDir / "calibration", tmp, fs::copy_options::recursive);
	std::ofstream(tmp / "status.json") << s["calibration"].dump();
	fs::remove_all(cache);
	fs::rename(tmp, cache);
	fs::remove_all(first);
	return cache;
}

void installRigCalibration(const fs::path &stateDir)
{
	/* The cache made first when no test before this one in the process made it (a test run
	 * alone: --gtest_filter, or ctest's one test per process). */
	std::string error;
	const fs::path cache = rigCalibrationCache(error);
	if (cache.empty()) {
		ADD_FAILURE() << "no calibration of the rig: " << error;
		return;
	}
	fs::create_directories(stateDir / "calibration");
	for (const char *f : {"current.yml", "current.json"})
		if (fs::exists(cache / f))
			fs::copy_file(cache / f, stateDir / "calibration" / f, fs::copy_options::overwrite_existing);
}

std::unique_ptr<Daemon> startCalibratedDaemon(DaemonOptions o)
{
	EXPECT_FALSE(o.stateDir.empty());
	installRigCalibration(o.stateDir);
	auto d = std::make_unique<Daemon>(o);
	std::string error;
	EXPECT_TRUE(d->start(error)) << error;
	return d;
}

EventStream::EventStream(const Daemon &daemon) : client_(daemon.client())
{
	client_->set_read_timeout(30, 0);
	thread_ = std::thread([this] {
		while (!stop_) {
			client_->Get("/api/v1/events", [this](const char *data, size_t len) {
				std::lock_guard lock(mutex_);
				buffer_.append(data, len);
				size_t end;
				while ((end = buffer_.find("\n\n")) != std::string::npos) {
					const std::string block = buffer_.substr(0, end);
					buffer_.erase(0, end + 2);
					Event e;
					size_t pos = 0;
					while (pos < block.size()) {
						size_t nl = block.find('\n', pos);
						if (nl == std::string::npos)
							nl = block.size();
						const std::string line = block.substr(pos, nl - pos);
						if (line.rfind("event: ", 0) == 0)
							e.name = line.substr(7);
						else if (line.rfind("data: ", 0) == 0)
							e.data = json::parse(line.substr(6), nullptr, false);
						pos = nl + 1;
					}
					if (!e.name.empty()) {
						pending_.push_back(e);
						seen_.push_back(e);
						cv_.notify_all();
					}
				}
				return !stop_.load();
			});
			if (!stop_)
				std::this_thread::sleep_for(std::chrono::milliseconds(200));
		}
	});
}

EventStream::~EventStream()
{
	stop_ = true;
	client_->stop();
	if (thread_.joinable())
		thread_.join();
}

std::optional<EventStream::Event> EventStream::waitFor(const std::function<bool(const Event &)> &pred,
						       std::chrono::seconds timeout)
{
	std::unique_lock lock(mutex_);
	const auto until = std::chrono::steady_clock::now() + timeout;
	for (;;) {
		while (!pending_.empty()) {
			Event e = std::move(pending_.front());
			pending_.pop_front();
			if (pred(e))
				return e;
		}
		if (cv_.wait_until(lock, until) == std::cv_status::timeout && pending_.empty())
			return std::nullopt;
	}
}

std::vector<EventStream::Event> EventStream::all() const
{
	std::lock_guard lock(mutex_);
	return seen_;
}

} // namespace relicscan::test
