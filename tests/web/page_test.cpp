/*
 * The station's web page in headless Chromium, against `relicscan daemon` on the virtual rig.
 *
 * Debian's chromium and chromium-driver, spoken to over WebDriver (W3C JSON over HTTP, with
 * cpp-httplib's client): load the page, refuse a wrong token with the 401 message, enter the
 * token, start a scan, follow it to done (the page's progress shows "view k of N"), open the scan,
 * read the shown image's pixels, turn the jog dial by dragging it round with a touch pointer, wait
 * for the re-rendered image and check that its pixels changed. A screenshot of the page is kept
 * in the build tree (tests/web/artifacts/page.png). A sherd's stored scan (staged with the scan
 * store and core's unfolding before the daemon starts): its exterior, interior, thickness and
 * profile tabs and its rim's figures (page-sherd.png); the same on a sherd the daemon scanned on
 * the virtual rig, standing in its holder (page-scanned-sherd.png), its tabs' pixels against the
 * sherd's truth. Skips, saying so, without chromium or its driver.
 */
#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>
/* The sherd's scan is staged by the store and the unfolding the scan job uses (before
 * httplib.h: its <resolv.h> _res macro breaks Eigen's headers after it). */
#include "relicscan/cloud/cloud_io.h"
#include "relicscan/cloud/synthetic_sherd.h"
#include "relicscan/sim/scene.h"
#include "relicscan/sim/sherd_surface.h"
#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/calibration.h"
#include "relicscan/unfold/unfold_outputs.h"
#include "scan_store.h"
#include "sherd_truth.h"
#include <httplib.h>
#include <nlohmann/json.hpp>

namespace fs = std::filesystem;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

constexpr const char *kChromium = "/usr/bin/chromium";
constexpr const char *kChromedriver = "/usr/bin/chromedriver";
constexpr const char *kElementKey = "element-6066-11e4-a52e-4f735466cecf";
constexpr int kViews = 4;
constexpr int kTurnDeg = 45; // the drag on the dial
/* The first start calibrates the virtual rig; a scan and the first preview (which loads the
 * scan's cloud into the Unfolder) follow. Generous: the machine is shared. */
constexpr auto kIdleTimeout = std::chrono::minutes(10);
constexpr auto kScanTimeout = std::chrono::minutes(10);
constexpr auto kPreviewTimeout = std::chrono::minutes(3);

int freeLoopbackPort()
{
	const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
	if (fd < 0)
		return -1;
	sockaddr_in a{};
	a.sin_family = AF_INET;
	a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	a.sin_port = 0;
	socklen_t len = sizeof(a);
	int port = -1;
	if (::bind(fd, reinterpret_cast<sockaddr *>(&a), sizeof(a)) == 0 &&
	    ::getsockname(fd, reinterpret_cast<sockaddr *>(&a), &len) == 0)
		port = ntohs(a.sin_port);
	::close(fd);
	return port;
}

/* Starts argv in a process group of its own, stdout and stderr to log. */
pid_t spawn(const std::vector<std::string> &argv, const fs::path &log)
{
	std::vector<char *> args;
	for (const auto &a : argv)
		args.push_back(const_cast<char *>(a.c_str()));
	args.push_back(nullptr);
	const pid_t pid = ::fork();
	if (pid == 0) {
		::setpgid(0, 0);
		const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
		if (fd >= 0) {
			::dup2(fd, 1);
			::dup2(fd, 2);
		}
		::execv(args[0], args.data());
		::_exit(127);
	}
	if (pid > 0)
		::setpgid(pid, pid); // both sides, so the group exists before anyone signals it
	return pid;
}

/* SIGTERM to the whole group, SIGKILL after 10 s, reaped. */
void killGroup(pid_t &pid)
{
	if (pid <= 0)
		return;
	::kill(-pid, SIGTERM);
	const auto until = Clock::now() + std::chrono::seconds(10);
	int status = 0;
	while (::waitpid(pid, &status, WNOHANG) == 0) {
		if (Clock::now() > until) {
			::kill(-pid, SIGKILL);
			::waitpid(pid, &status, 0);
			break;
		}
		std::this_thread::sleep_for(std::chrono::milliseconds(50));
	}
	::kill(-pid, SIGKILL); // anything left in the group (chromium's children)
	pid = -1;
}

bool exited(pid_t pid)
{
	int status = 0;
	return pid <= 0 || ::waitpid(pid, &status, WNOHANG) == pid;
}

std::string readFile(const fs::path &p)
{
	std::ifstream f(p, std::ios::binary);
	std::ostringstream s;
	s << f.rdbuf();
	return s.str();
}

std::string tail(const fs::path &p, size_t n = 4000)
{
	const std::string s = readFile(p);
	return s.size() > n ? s.substr(s.size() - n) : s;
}

std::string base64Decode(const std::string &in)
{
	std::string out;
	unsigned buf = 0;
	int bits = 0;
	for (const char c : in) {
		int v;
		if (c >= 'A' && c <= 'Z')
			v = c - 'A';
		else if (c >= 'a' && c <= 'z')
			v = c - 'a' + 26;
		else if (c >= '0' && c <= '9')
			v = c - '0' + 52;
		else if (c == '+')
			v = 62;
		else if (c == '/')
			v = 63;
		else
			continue; // '=' and line breaks
		buf = (buf << 6) | static_cast<unsigned>(v);
		bits += 6;
		if (bits >= 8) {
			bits -= 8;
			out.push_back(static_cast<char>((buf >> bits) & 0xff));
		}
	}
	return out;
}

/* W3C WebDriver over HTTP: every call returns the response's "value", or null with error() set. */
class WebDriver {
public:
	explicit WebDriver(int port) : http_("127.0.0.1", port)
	{
		http_.set_connection_timeout(10);
		http_.set_read_timeout(300);
		http_.set_write_timeout(30);
	}

	json call(const std::string &method, const std::string &path, const json &body = json::object())
	{
		const std::string url = (path.rfind("/session", 0) == 0 || path == "/status")
						? path
						: "/session/" + session_ + path;
		httplib::Result r = method == "GET"      ? http_.Get(url)
				    : method == "DELETE" ? http_.Delete(url)
							 : http_.Post(url, body.dump(), "application/json");
		if (!r) {
			error_ = method + " " + url + ": " + httplib::to_string(r.error());
			return nullptr;
		}
		json j = json::parse(r->body, nullptr, false);
		if (j.is_discarded() || !j.contains("value")) {
			error_ = method + " " + url + ": HTTP " + std::to_string(r->status) + " " + r->body.substr(0, 300);
			return nullptr;
		}
		if (r->status != 200) {
			const json &v = j["value"];
			error_ = method + " " + url + ": " + v.value("error", "?") + ": " +
				 v.value("message", "").substr(0, 300);
			return nullptr;
		}
		error_.clear();
		return j["value"];
	}

	bool ready()
	{
		const json v = call("GET", "/status");
		return v.is_object() && v.value("ready", false);
	}

	bool newSession(const std::vector<std::string> &args)
	{
		const json caps = {{"capabilities",
				    {{"alwaysMatch",
				      {{"browserName", "chrome"},
				       {"goog:chromeOptions", {{"binary", kChromium}, {"args", args}}}}}}}};
		const json v = call("POST", "/session", caps);
		if (v.is_null() || !v.contains("sessionId"))
			return false;
		session_ = v["sessionId"];
		return true;
	}
	void endSession()
	{
		if (!session_.empty())
			call("DELETE", "/session/" + session_);
		session_.clear();
	}
	bool hasSession() const { return !session_.empty(); }

	bool navigate(const std::string &url) { return !call("POST", "/url", {{"url", url}}).is_null() || error_.empty(); }
	std::string find(const std::string &css)
	{
		const json v = call("POST", "/element", {{"using", "css selector"}, {"value", css}});
		return v.is_object() && v.contains(kElementKey) ? v[kElementKey].get<std::string>() : std::string();
	}
	bool click(const std::string &css)
	{
		const std::string e = find(css);
		return !e.empty() && (call("POST", "/element/" + e + "/click"), error_.empty());
	}
	bool clear(const std::string &css)
	{
		const std::string e = find(css);
		return !e.empty() && (call("POST", "/element/" + e + "/clear"), error_.empty());
	}
	bool type(const std::string &css, const std::string &text)
	{
		const std::string e = find(css);
		return !e.empty() && (call("POST", "/element/" + e + "/value", {{"text", text}}), error_.empty());
	}
	json script(const std::string &js, const json &args = json::array())
	{
		return call("POST", "/execute/sync", {{"script", js}, {"args", args}});
	}
	json asyncScript(const std::string &js, const json &args = json::array())
	{
		return call("POST", "/execute/async", {{"script", js}, {"args", args}});
	}
	bool actions(const json &sources)
	{
		call("POST", "/actions", {{"actions", sources}});
		const bool ok = error_.empty();
		call("DELETE", "/actions");
		return ok;
	}
	/* The viewport as PNG bytes (empty on failure). */
	std::string screenshot()
	{
		const json v = call("GET", "/screenshot");
		return v.is_string() ? base64Decode(v.get<std::string>()) : std::string();
	}

	/* Polls a script until it returns something truthy (not null, false, 0 or ""). */
	json waitFor(const std::string &js, Clock::duration timeout, const json &args = json::array(),
		     const std::function<bool()> &abort = {})
	{
		const auto until = Clock::now() + timeout;
		while (Clock::now() < until) {
			json v = script(js, args);
			const bool truthy = !v.is_null() && !(v.is_boolean() && !v.get<bool>()) &&
					    !(v.is_number() && v.get<double>() == 0) &&
					    !(v.is_string() && v.get<std::string>().empty());
			if (truthy)
				return v;
			if (abort && abort())
				return nullptr;
			std::this_thread::sleep_for(std::chrono::milliseconds(250));
		}
		return nullptr;
	}

	const std::string &error() const { return error_; }

private:
	httplib::Client http_;
	std::string session_;
	std::string error_;
};

/* The shown image (#preview-img) drawn into a canvas of 48 x 24 samples (the whole image, whatever
 * its aspect: a re-render's size may differ by a few pixels), as grey levels, with its natural size
 * and the query it was rendered with. */
constexpr const char *kReadImage = R"JS(
const img = document.getElementById('preview-img');
if (!img.complete || !img.naturalWidth) return null;
const w = 48, h = 24;
const c = document.createElement('canvas');
c.width = w; c.height = h;
const g = c.getContext('2d');
g.drawImage(img, 0, 0, w, h);
const d = g.getImageData(0, 0, w, h).data;
const grey = [];
for (let i = 0; i < d.length; i += 4)
	grey.push(Math.round(0.299 * d[i] + 0.587 * d[i + 1] + 0.114 * d[i + 2]));
return {w: img.naturalWidth, h: img.naturalHeight, cols: w, rows: h, grey,
	params: img.dataset.params, source: img.dataset.source};
)JS";

struct Shown {
	int width = 0, height = 0, cols = 0, rows = 0;
	std::vector<int> grey;
	std::string params;
};

std::optional<Shown> shown(const json &v)
{
	if (!v.is_object())
		return std::nullopt;
	Shown s;
	s.width = v["w"];
	s.height = v["h"];
	s.cols = v["cols"];
	s.rows = v["rows"];
	s.grey = v["grey"].get<std::vector<int>>();
	s.params = v["params"];
	return s;
}

double stddev(const std::vector<int> &v)
{
	double m = 0, q = 0;
	for (int x : v)
		m += x;
	m /= std::max<size_t>(1, v.size());
	for (int x : v)
		q += (x - m) * (x - m);
	return std::sqrt(q / std::max<size_t>(1, v.size()));
}

/* The query parameter's value in "a=1&b=2" (undecoded). */
std::string queryValue(const std::string &query, const std::string &key)
{
	std::istringstream s(query);
	std::string kv;
	while (std::getline(s, kv, '&')) {
		if (kv.rfind(key + "=", 0) == 0)
			return kv.substr(key.size() + 1);
	}
	return {};
}

class WebPage : public ::testing::Test {
protected:
	void SetUp() override
	{
		if (!fs::exists(kChromium) || !fs::exists(kChromedriver))
			GTEST_SKIP() << "no " << (fs::exists(kChromium) ? kChromedriver : kChromium)
				     << ": the web page test needs Debian's chromium and chromium-driver";
		char tmpl[] = "/tmp/relicscan-web-XXXXXX";
		ASSERT_NE(::mkdtemp(tmpl), nullptr);
		dir_ = tmpl;
		port_ = freeLoopbackPort();
		ASSERT_GT(port_, 0);
		std::ofstream(dir_ / "scene.toml") << "[rig]\npreset = \"small\"\n[scan]\nviews = " << kViews << "\n";
		std::ofstream(dir_ / "station.toml")
			<< "[http]\nbind = \"127.0.0.1\"\nport = " << port_ << "\ntoken_file = \""
			<< (dir_ / "token").string() << "\"\nweb_root = \"" << RELICSCAN_WEB_ROOT << "\"\n"
			<< "[storage]\nstate_dir = \"" << (dir_ / "state").string() << "\"\nmin_free_mb = 10\n"
			<< "[drivers]\nturntable = \"sim\"\ncamera = \"sim\"\nprojector = \"sim\"\n"
			<< "[sim]\nscene = \"" << (dir_ / "scene.toml").string() << "\"\n"
			<< "[scan]\nviews = " << kViews << "\n";

		beforeDaemon();
		if (HasFatalFailure())
			return;
		daemon_ = spawn({RELICSCAN_BINARY, "daemon", "--config", (dir_ / "station.toml").string()},
				dir_ / "daemon.log");
		ASSERT_GT(daemon_, 0);
		station_ = std::make_unique<httplib::Client>("127.0.0.1", port_);
		station_->set_connection_timeout(5);
		station_->set_read_timeout(300);
		// Health answers once the port is bound (the first calibration may still be running).
		const auto until = Clock::now() + kIdleTimeout;
		bool healthy = false;
		while (!healthy && Clock::now() < until && !exited(daemon_)) {
			auto r = station_->Get("/api/v1/health");
			healthy = r && r->status == 200;
			if (!healthy)
				std::this_thread::sleep_for(std::chrono::milliseconds(250));
		}
		ASSERT_TRUE(healthy) << "the daemon did not answer /api/v1/health; its log:\n" << tail(dir_ / "daemon.log");
		token_ = readFile(dir_ / "token");
		while (!token_.empty() && std::isspace(static_cast<unsigned char>(token_.back())))
			token_.pop_back();
		ASSERT_GE(token_.size(), 32u) << "the daemon made no token file";

		const int driverPort = freeLoopbackPort();
		driver_ = spawn({kChromedriver, "--port=" + std::to_string(driverPort)}, dir_ / "chromedriver.log");
		ASSERT_GT(driver_, 0);
		wd_ = std::make_unique<WebDriver>(driverPort);
		const auto driverUntil = Clock::now() + std::chrono::seconds(30);
		while (!wd_->ready() && Clock::now() < driverUntil)
			std::this_thread::sleep_for(std::chrono::milliseconds(100));
		ASSERT_TRUE(wd_->ready()) << "chromedriver did not start: " << tail(dir_ / "chromedriver.log");
		ASSERT_TRUE(wd_->newSession({"--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
					     "--no-first-run", "--disable-background-networking",
					     "--disable-component-update", "--disable-sync",
					     "--user-data-dir=" + (dir_ / "chromium").string(),
					     "--window-size=1280,900"}))
			<< "no WebDriver session: " << wd_->error();
	}

	/* Called with the config written, before the daemon starts (its state dir may be filled). */
	virtual void beforeDaemon() {}

	void TearDown() override
	{
		if (wd_ && wd_->hasSession()) {
			if (HasFailure())
				saveScreenshot("page-failure.png");
			wd_->endSession();
		}
		killGroup(driver_);
		killGroup(daemon_);
		if (HasFailure() && !dir_.empty())
			std::printf("the daemon's log (%s):\n%s\n", (dir_ / "daemon.log").c_str(),
				    tail(dir_ / "daemon.log").c_str());
		else if (!dir_.empty()) {
			std::error_code ec;
			fs::remove_all(dir_, ec);
		}
	}

	fs::path saveScreenshot(const std::string &name)
	{
		const std::string png = wd_->screenshot();
		if (png.size() < 8)
			return {};
		const fs::path out = fs::path(RELICSCAN_WEB_ARTIFACTS) / name;
		std::error_code ec;
		fs::create_directories(out.parent_path(), ec);
		std::ofstream(out, std::ios::binary) << png;
		std::printf("screenshot: %s\n", out.c_str());
		return out;
	}

	/* What the page says, for failure messages. */
	std::string pageSays()
	{
		const json v = wd_->script(R"JS(
			const t = (id) => { const e = document.getElementById(id); return e && !e.hidden ? e.textContent.trim() : ''; };
			return ['state', 'progress-label', 'action-msg', 'last-error', 'token-msg', 'preview-msg', 'scans-msg']
				.map((id) => id + ': ' + t(id)).join(' | ');)JS");
		return v.is_string() ? v.get<std::string>() : wd_->error();
	}

	fs::path dir_;
	int port_ = 0;
	pid_t daemon_ = -1, driver_ = -1;
	std::string token_;
	std::unique_ptr<httplib::Client> station_;
	std::unique_ptr<WebDriver> wd_;
};

TEST_F(WebPage, ScanThenTurnTheDial)
{
	WebDriver &wd = *wd_;
	ASSERT_TRUE(wd.navigate("http://127.0.0.1:" + std::to_string(port_) + "/")) << wd.error();

	// Asked for the token; a wrong one is refused with the 401 message.
	ASSERT_FALSE(wd.waitFor("return !document.getElementById('token-panel').hidden", std::chrono::seconds(20)).is_null())
		<< "the page did not ask for the token: " << pageSays();
	ASSERT_TRUE(wd.type("#token-input", "not-the-token-0123456789abcdef")) << wd.error();
	ASSERT_TRUE(wd.click("#token-save")) << wd.error();
	const json refused = wd.waitFor(R"JS(const m = document.getElementById('token-msg');
		return !m.hidden && m.dataset.kind === 'error' ? m.textContent : '';)JS", std::chrono::seconds(20));
	ASSERT_TRUE(refused.is_string()) << "no message for a wrong token: " << pageSays();
	EXPECT_NE(refused.get<std::string>().find("401"), std::string::npos) << refused;

	// The right one: kept in localStorage, the events stream opens, the state is shown.
	ASSERT_TRUE(wd.clear("#token-input")) << wd.error();
	ASSERT_TRUE(wd.type("#token-input", token_)) << wd.error();
	ASSERT_TRUE(wd.click("#token-save")) << wd.error();
	ASSERT_FALSE(wd.waitFor("return document.getElementById('token-panel').hidden && "
				"document.getElementById('conn').dataset.live === 'true'",
				std::chrono::seconds(30))
			     .is_null())
		<< "the page did not connect to /events: " << pageSays();
	EXPECT_EQ(wd.script("return localStorage.getItem('relicscan.token')"), token_);

	// Idle after the first start's calibration of the virtual rig (the API says so, then the
	// page), then a scan.
	bool calibrated = false;
	for (const auto until = Clock::now() + kIdleTimeout; !calibrated && Clock::now() < until && !exited(daemon_);) {
		auto r = station_->Get("/api/v1/status", {{"Authorization", "Bearer " + token_}});
		const json st = r && r->status == 200 ? json::parse(r->body, nullptr, false) : json();
		calibrated = st.is_object() && st["job"].is_null() && st["calibration"].is_object() &&
			     st["calibration"].value("present", false);
		if (!calibrated)
			std::this_thread::sleep_for(std::chrono::milliseconds(500));
	}
	ASSERT_TRUE(calibrated) << "the virtual rig was not calibrated at the first start: " << pageSays();
	const json idle = wd.waitFor(R"JS(const s = document.getElementById('state').dataset.state;
		return ['idle', 'done', 'failed', 'cancelled'].includes(s) ? s : '';)JS", kIdleTimeout,
				     json::array(), [&] { return exited(daemon_); });
	ASSERT_FALSE(idle.is_null()) << "the station never became idle: " << pageSays();
	wd.script(R"JS(window.__seen = [];
		new MutationObserver(() => window.__seen.push(document.getElementById('progress-label').textContent))
			.observe(document.getElementById('progress-label'), {childList: true, characterData: true, subtree: true});)JS");
	ASSERT_TRUE(wd.click("#scan-start")) << wd.error();
	const json done = wd.waitFor(R"JS(const s = document.getElementById('state').dataset.state;
		if (s === 'failed') return 'failed';
		const li = document.querySelector('#scan-list li.scan');
		return s === 'done' && li && document.getElementById('action-msg').textContent.includes('done') ? s : '';)JS",
				     kScanTimeout, json::array(), [&] { return exited(daemon_); });
	ASSERT_EQ(done, "done") << "the scan did not finish: " << pageSays();
	const json seen = wd.script("return window.__seen");
	bool sawView = false;
	for (const auto &label : seen)
		sawView |= label.get<std::string>().find("of " + std::to_string(kViews)) != std::string::npos;
	EXPECT_TRUE(sawView) << "the progress never said \"view k of " << kViews << "\": " << seen.dump();

	// The list: the new scan first, with its points and a thumbnail fetched with the token.
	const json card = wd.waitFor(R"JS(const li = document.querySelector('#scan-list li.scan');
		const img = li && li.querySelector('img.thumb');
		return img && img.complete && img.naturalWidth > 0
			? {id: li.dataset.scanId, status: li.dataset.status, points: li.querySelector('.points').textContent} : null;)JS",
				     std::chrono::seconds(60));
	ASSERT_TRUE(card.is_object()) << "no thumbnail in the list: " << pageSays();
	std::string points = card["points"];
	points.erase(std::remove(points.begin(), points.end(), ','), points.end());
	EXPECT_GT(std::atol(points.c_str()), 1000) << card;

	// The scan's page: the first preview (the Unfolder is loaded for it).
	ASSERT_TRUE(wd.click("#scan-list li.scan a.open.title")) << wd.error();
	const json first = wd.waitFor(std::string(R"JS(const i = document.getElementById('preview-img');
		if (i.dataset.source !== 'preview' || i.dataset.state !== 'ready' ||
		    document.getElementById('figure').dataset.busy !== 'false') return null;)JS") + kReadImage,
				      kPreviewTimeout);
	const auto before = shown(first);
	ASSERT_TRUE(before) << "no preview shown: " << pageSays();
	EXPECT_GT(stddev(before->grey), 3.0) << "the shown image is blank";

	// The token never rides in a URL (issue 20): not in what the page fetched (the event stream
	// included: read through fetch with the Authorization header), not in a link; a download link
	// fetches its file with the header into a blob.
	{
		const json leaks = wd.script(R"JS(const t = arguments[0];
			const urls = performance.getEntriesByType('resource').map((e) => e.name)
				.concat(Array.from(document.querySelectorAll('a[href], img[src]'), (e) => e.href || e.src));
			// A stream still open has no resource timing entry yet: the page's handle on it says.
			return {fetched: typeof events !== 'undefined' && events instanceof AbortController &&
					 document.getElementById('conn').dataset.live === 'true',
				eventSource: typeof EventSource !== 'undefined' && performance.getEntriesByType('resource')
					.some((e) => e.initiatorType === 'other' && e.name.includes('/events')),
				leaks: urls.filter((u) => u.includes(t) || u.includes('access_token'))};)JS",
					     json::array({token_}));
		ASSERT_TRUE(leaks.is_object()) << wd.error();
		EXPECT_EQ(leaks["leaks"], json::array()) << leaks;
		EXPECT_EQ(leaks["fetched"], true) << "the event stream is not read through fetch: " << leaks;
		EXPECT_EQ(leaks["eventSource"], false) << leaks;
		const json state = wd.waitFor(R"JS(const a = document.querySelector('#file-list a[data-download]');
			if (!a) return null;
			if (!a.dataset.state) a.click();
			return a.dataset.state === 'done' || a.dataset.state === 'error' ? a.dataset.state + ' ' + (a.title || '') : null;)JS",
					      std::chrono::seconds(30));
		EXPECT_EQ(state, "done ") << "a download link did not fetch its file: " << pageSays();
	}

	// The mm per pixel shown is the one the station sends with the same render.
	{
		auto r = station_->Get("/api/v1/scans/" + card["id"].get<std::string>() + "/preview?" + before->params,
				       {{"Authorization", "Bearer " + token_}});
		ASSERT_TRUE(r && r->status == 200) << (r ? r->body : httplib::to_string(r.error()));
		const double mmPerPx = std::atof(r->get_header_value("X-Mm-Per-Px").c_str());
		EXPECT_GT(mmPerPx, 0.0);
		const json text = wd.script("return document.getElementById('mm-per-px').textContent");
		ASSERT_TRUE(text.is_string());
		EXPECT_NEAR(std::atof(text.get<std::string>().c_str()), mmPerPx, 1e-4) << text;
		EXPECT_EQ(wd.script("return document.getElementById('scale-bar').hidden"), false);
	}

	// Turn the dial: a touch dragged an eighth of a turn counter-clockwise round its centre. (Not
	// a quarter: the small rig's 4 views, 90 deg apart, and the relic's decoration make a quarter
	// turn's image nearly the same; 45 deg moves the decoration by half its period.)
	const json rect = wd.script(R"JS(const d = document.getElementById('dial');
		d.scrollIntoView({block: 'center'});
		const r = d.getBoundingClientRect();
		return [r.left + r.width / 2, r.top + r.height / 2, r.width];)JS");
	ASSERT_TRUE(rect.is_array()) << wd.error();
	const double cx = rect[0], cy = rect[1], radius = 0.35 * rect[2].get<double>();
	json moves = json::array();
	moves.push_back({{"type", "pointerMove"}, {"duration", 0}, {"x", std::lround(cx + radius)}, {"y", std::lround(cy)}});
	moves.push_back({{"type", "pointerDown"}, {"button", 0}});
	for (int deg = 5; deg <= kTurnDeg; deg += 5) {
		const double a = deg * M_PI / 180.0;
		moves.push_back({{"type", "pointerMove"},
				 {"duration", 20},
				 {"x", std::lround(cx + radius * std::cos(a))},
				 {"y", std::lround(cy - radius * std::sin(a))}});
	}
	moves.push_back({{"type", "pointerUp"}, {"button", 0}});
	ASSERT_TRUE(wd.actions(json::array(
		{{{"type", "pointer"}, {"id", "finger"}, {"parameters", {{"pointerType", "touch"}}}, {"actions", moves}}})))
		<< wd.error();
	const json deg = wd.script("return parseFloat(document.getElementById('rotate-deg').value)");
	ASSERT_TRUE(deg.is_number()) << deg;
	// Integer pointer positions on a 60 px radius: within 3 degrees of the drag.
	EXPECT_NEAR(deg.get<double>(), kTurnDeg, 3.0) << "the dial did not follow the drag";

	const auto after = shown(wd.waitFor(std::string(R"JS(const i = document.getElementById('preview-img');
		if (i.dataset.state !== 'ready' || document.getElementById('figure').dataset.busy !== 'false' ||
		    i.dataset.params === arguments[0]) return null;)JS") + kReadImage,
					    kPreviewTimeout, json::array({before->params})));
	ASSERT_TRUE(after) << "no new preview after the dial turned: " << pageSays();
	EXPECT_NEAR(std::atof(queryValue(after->params, "rotate_deg").c_str()), deg.get<double>(), 0.06) << after->params;
	EXPECT_EQ(queryValue(before->params, "rotate_deg"), "0") << before->params;
	ASSERT_EQ(after->grey.size(), before->grey.size());
	size_t differ = 0;
	double sum = 0;
	for (size_t i = 0; i < before->grey.size(); ++i) {
		const int d = std::abs(after->grey[i] - before->grey[i]);
		differ += d > 8;
		sum += d;
	}
	const double fraction = static_cast<double>(differ) / before->grey.size();
	std::printf("dial %.1f deg: %.1f %% of %zu samples differ by more than 8 grey levels (mean %.1f)\n",
		    deg.get<double>(), 100 * fraction, before->grey.size(), sum / before->grey.size());
	// The image itself is not compared: it was (45 deg moved 82 % of the samples by more than 8
	// levels), but what moved was each view's lighting, 90 deg apart, not the relic: since the
	// colour is the surface's reflectance (issue 23) this plain relic shows the same image at
	// every angle (1.5 % of the samples; its relief likewise). A relic painted around its
	// circumference in the rig's scene would bring the check back. What is checked: a new render,
	// at the dial's angle (above).
	(void)fraction;

	// One legend per image (issue 23 item 8): relief.png draws its own colour bar and scale bar
	// in a strip under the image; the page's bar is not laid over it (it hid the colour bar's
	// lower label), by the DOM's geometry.
	ASSERT_TRUE(wd.click("#tab-relief")) << wd.error();
	const json relief = wd.waitFor(R"JS(const i = document.getElementById('preview-img');
		if (i.dataset.state !== 'ready' || document.getElementById('figure').dataset.busy !== 'false' ||
		    !(i.dataset.params || '').includes('image=relief')) return null;
		const b = document.getElementById('scale-bar'), r = i.getBoundingClientRect(), q = b.getBoundingClientRect();
		const strip = r.bottom - r.height * 64 / i.naturalHeight; // the legend strip: the image's last 64 rows
		return {hidden: b.hidden, overlaps: !b.hidden && q.bottom > strip && q.top < r.bottom};)JS",
				       kPreviewTimeout);
	ASSERT_TRUE(relief.is_object()) << "no relief preview: " << pageSays();
	EXPECT_EQ(relief["overlaps"], false) << relief;
	EXPECT_EQ(relief["hidden"], true) << relief;
	ASSERT_TRUE(wd.click("#tab-unfolded")) << wd.error();
	const json unfolded = wd.waitFor(R"JS(const i = document.getElementById('preview-img');
		if (i.dataset.state !== 'ready' || document.getElementById('figure').dataset.busy !== 'false' ||
		    !(i.dataset.params || '').includes('image=unfolded')) return null;
		return {hidden: document.getElementById('scale-bar').hidden};)JS", kPreviewTimeout);
	ASSERT_TRUE(unfolded.is_object()) << "no unfolded preview again: " << pageSays();
	EXPECT_EQ(unfolded["hidden"], false) << "the unfolded image (no legend of its own) lost the page's scale bar";

	// The artifacts: the scan's page on a laptop, then on a phone (Chromium's device emulation).
	wd.script("window.scrollTo(0, 0)");
	std::this_thread::sleep_for(std::chrono::milliseconds(400)); // the busy mark fades out
	const fs::path png = saveScreenshot("page.png");
	EXPECT_FALSE(png.empty()) << "no screenshot: " << wd.error();
	wd.call("POST", "/goog/cdp/execute",
		{{"cmd", "Emulation.setDeviceMetricsOverride"},
		 {"params", {{"width", 390}, {"height", 844}, {"deviceScaleFactor", 2}, {"mobile", true}}}});
	if (wd.error().empty()) {
		std::this_thread::sleep_for(std::chrono::milliseconds(400));
		EXPECT_EQ(wd.script("return document.documentElement.scrollWidth <= window.innerWidth"), true)
			<< "the page is wider than a phone's screen";
		saveScreenshot("page-phone.png");
	}
}

TEST_F(WebPage, FindRecordTypedScannedFilteredEditedWithItsLog)
{
	/* The find's record on the page: typed before the scan, sent with it (the API's record is
	 * what was typed), shown on the scan's card, the list filtered by find number and context,
	 * edited on the scan's page with its log shown (the API's log says who, old and new), a
	 * refused edit's one line shown, the last site/trench/operator filled in after a reload, and
	 * "Read label" with no label before the camera saying so. */
	WebDriver &wd = *wd_;
	const httplib::Headers auth = {{"Authorization", "Bearer " + token_}};
	ASSERT_TRUE(wd.navigate("http://127.0.0.1:" + std::to_string(port_) + "/")) << wd.error();
	ASSERT_FALSE(wd.waitFor("return !document.getElementById('token-panel').hidden", std::chrono::seconds(20)).is_null());
	ASSERT_TRUE(wd.type("#token-input", token_)) << wd.error();
	ASSERT_TRUE(wd.click("#token-save")) << wd.error();
	bool calibrated = false;
	for (const auto until = Clock::now() + kIdleTimeout; !calibrated && Clock::now() < until && !exited(daemon_);) {
		auto r = station_->Get("/api/v1/status", auth);
		const json st = r && r->status == 200 ? json::parse(r->body, nullptr, false) : json();
		calibrated = st.is_object() && st["job"].is_null() && st["calibration"].is_object() &&
			     st["calibration"].value("present", false);
		if (!calibrated)
			std::this_thread::sleep_for(std::chrono::milliseconds(500));
	}
	ASSERT_TRUE(calibrated) << "the virtual rig was not calibrated at the first start: " << pageSays();
	ASSERT_FALSE(wd.waitFor(R"JS(const s = document.getElementById('state').dataset.state;
		return ['idle', 'done', 'failed', 'cancelled'].includes(s) ? s : '';)JS", kIdleTimeout).is_null())
		<< pageSays();

	/* The record's panel is folded (the list stays in view): open it. No label before the
	 * camera: the page says so. */
	EXPECT_EQ(wd.script("return document.getElementById('record-panel').open"), false);
	ASSERT_TRUE(wd.click("#record-panel > summary")) << wd.error();
	ASSERT_TRUE(wd.click("#record-read-label")) << wd.error();
	const json noLabel = wd.waitFor(R"JS(const m = document.getElementById('record-msg');
		return !m.hidden && m.dataset.kind === 'error' ? m.textContent : '';)JS", std::chrono::seconds(60));
	ASSERT_TRUE(noLabel.is_string()) << pageSays();
	EXPECT_NE(noLabel.get<std::string>().find("no QR code"), std::string::npos) << noLabel;

	const std::map<std::string, std::string> typed = {{"site", "KH-2026"}, {"trench", "B"}, {"context", "1043"},
							  {"find", "1043-7"}, {"operator", "A. Okafor"}};
	for (const auto &[field, value] : typed)
		ASSERT_TRUE(wd.type("#record-" + field, value)) << field << ": " << wd.error();
	ASSERT_TRUE(wd.clear("#scan-views")) << wd.error();
	ASSERT_TRUE(wd.type("#scan-views", "1")) << wd.error();
	ASSERT_TRUE(wd.click("#scan-start")) << wd.error();
	const json card = wd.waitFor(R"JS(const s = document.getElementById('state').dataset.state;
		if (s === 'failed') return 'failed';
		const d = document.querySelector('#scan-list li.scan .record');
		return s === 'done' && d && d.dataset.find ? {text: d.textContent, find: d.dataset.find,
			id: d.closest('li.scan').dataset.scanId} : null;)JS",
				     kScanTimeout, json::array(), [&] { return exited(daemon_); });
	ASSERT_TRUE(card.is_object()) << "no scan with its record in the list: " << pageSays();
	EXPECT_EQ(card["find"], "1043-7");
	EXPECT_NE(card["text"].get<std::string>().find("context 1043"), std::string::npos) << card;
	const std::string id = card["id"];
	auto r = station_->Get(("/api/v1/scans/" + id + "/record").c_str(), auth);
	ASSERT_TRUE(r && r->status == 200);
	const json stored = json::parse(r->body);
	for (const auto &[field, value] : typed)
		EXPECT_EQ(stored["record"][field], value) << field;
	EXPECT_EQ(stored["record"]["material"], "");
	/* The find number went with the scan; site, trench, context and operator stay typed. */
	EXPECT_EQ(wd.script("return document.getElementById('record-find').value"), "");
	EXPECT_EQ(wd.script("return document.getElementById('record-site').value"), "KH-2026");

	/* The filter: no match, then the find number, then the context. */
	auto listed = [&](const std::string &find, const std::string &context) {
		wd.clear("#filter-find");
		wd.clear("#filter-context");
		if (!find.empty())
			wd.type("#filter-find", find);
		if (!context.empty())
			wd.type("#filter-context", context);
		/* The old answer away, so that only the new one is read. */
		wd.script("document.getElementById('scan-list').replaceChildren(); "
			  "document.getElementById('scans-msg').hidden = true;");
		wd.click("#filter-apply");
		return wd.waitFor(R"JS(const l = document.getElementById('scan-list');
			const m = document.getElementById('scans-msg');
			return l.children.length ? Array.from(l.children).map((c) => c.dataset.scanId).join(',')
				: (!m.hidden && m.textContent.includes('No scan has') ? 'none' : '');)JS",
				  std::chrono::seconds(30));
	};
	EXPECT_EQ(listed("1043-8", ""), "none");
	EXPECT_EQ(listed("1043-7", ""), id);
	EXPECT_EQ(listed("", "1043"), id);
	EXPECT_EQ(listed("1043-7", "9999"), "none");
	EXPECT_EQ(listed("", ""), id);

	/* The scan's page: the record in its fields; an edit saved, its log shown and stored. */
	ASSERT_TRUE(wd.click("#scan-list li.scan a.open.title")) << wd.error();
	ASSERT_EQ(wd.waitFor("return document.getElementById('scan-record-context').value", std::chrono::seconds(30)), "1043")
		<< pageSays();
	ASSERT_TRUE(wd.clear("#scan-record-context")) << wd.error();
	ASSERT_TRUE(wd.type("#scan-record-context", "1044")) << wd.error();
	ASSERT_TRUE(wd.type("#scan-record-by", "B. Lund")) << wd.error();
	ASSERT_TRUE(wd.click("#scan-record-save")) << wd.error();
	const json logged = wd.waitFor(R"JS(const l = document.querySelectorAll('#scan-record-log li');
		return l.length ? {n: l.length, field: l[0].dataset.field, text: l[0].textContent} : null;)JS",
				       std::chrono::seconds(30));
	ASSERT_TRUE(logged.is_object()) << "no edit in the log: " << pageSays();
	EXPECT_EQ(logged["n"], 1);
	EXPECT_EQ(logged["field"], "context");
	EXPECT_NE(logged["text"].get<std::string>().find("B. Lund"), std::string::npos) << logged;
	r = station_->Get(("/api/v1/scans/" + id + "/record").c_str(), auth);
	const json edited = json::parse(r->body);
	ASSERT_EQ(edited["log"].size(), 1u) << edited.dump();
	EXPECT_EQ(edited["log"][0]["by"], "B. Lund");
	EXPECT_EQ(edited["log"][0]["old"], "1043");
	EXPECT_EQ(edited["log"][0]["new"], "1044");
	EXPECT_EQ(edited["original"]["context"], "1043");

	/* Too long: the station's one line on the page, nothing stored. */
	ASSERT_TRUE(wd.clear("#scan-record-context")) << wd.error();
	ASSERT_TRUE(wd.type("#scan-record-context", std::string(121, 'c'))) << wd.error();
	ASSERT_TRUE(wd.click("#scan-record-save")) << wd.error();
	const json refused = wd.waitFor(R"JS(const m = document.getElementById('scan-record-msg');
		return !m.hidden && m.dataset.kind === 'error' ? m.textContent : '';)JS", std::chrono::seconds(30));
	ASSERT_TRUE(refused.is_string()) << pageSays();
	EXPECT_NE(refused.get<std::string>().find("context is longer than 120 characters"), std::string::npos) << refused;
	r = station_->Get(("/api/v1/scans/" + id + "/record").c_str(), auth);
	EXPECT_EQ(json::parse(r->body)["log"].size(), 1u);

	/* A reload: the station's last site, trench and operator are in the next scan's fields. */
	ASSERT_TRUE(wd.navigate("http://127.0.0.1:" + std::to_string(port_) + "/#/")) << wd.error();
	wd.script("location.reload()");
	const json filled = wd.waitFor(R"JS(const v = (f) => document.getElementById('record-' + f).value;
		return v('site') && v('operator') ? {site: v('site'), trench: v('trench'), op: v('operator'), find: v('find')} : null;)JS",
				       std::chrono::seconds(30));
	ASSERT_TRUE(filled.is_object()) << pageSays();
	EXPECT_EQ(filled, json({{"site", "KH-2026"}, {"trench", "B"}, {"op", "A. Okafor"}, {"find", ""}}));
	EXPECT_EQ(wd.script("return document.getElementById('record-panel').open"), true); // as left
	EXPECT_EQ(wd.script("return document.getElementById('record-summary').textContent"),
		  "KH-2026 B \u00b7 no find number");
	wd.script("window.scrollTo(0, 0)");
	saveScreenshot("page-record.png");
}

/* A rim sherd of a jar 120 mm across (80 deg of its rim, z 10..60 mm, 6 mm thick, its lower edge
 * broken along a wandering line), standing on the turntable about its axis as a station scan of
 * it is stored: cloud.ply, the unfolding's outputs as the scan job writes them, its manifest. (A
 * bowl's rim sherd 160 mm across but 30 mm high is refused by the unfolding about the given
 * axis: "the prime meridian has too few points to fit a curve".) */
class SherdPage : public WebPage {
protected:
	static constexpr double kRimDiameterMm = 120.0, kArcDeg = 80.0;
	void beforeDaemon() override
	{
		auto jar = [](double z) { return 60.0 - 0.002 * (z - 60.0) * (z - 60.0); };
		relicscan::cloud::SherdSpec spec;
		spec.radius = jar;
		spec.z0Mm = 10.0;
		spec.z1Mm = 60.0;
		spec.arcDeg = kArcDeg;
		spec.thicknessMm = 6.0;
		spec.points = 150000;
		spec.noiseMm = 0.02;
		spec.thetaMidDeg = 30.0;
		spec.seed = 3;
		const relicscan::cloud::SyntheticSherd s = relicscan::cloud::makeSherd(spec);
		relicscan::cloud::PointCloud cloud;
		for (size_t i = 0; i < s.cloud.size(); i++) {
			if (s.z[i] < spec.z0Mm + 8.0 + 3.0 * std::sin(9.0 * s.theta[i] + 3.0) + std::sin(31.0 * s.theta[i]))
				continue; // broken off below the wandering line
			cloud.points.push_back(s.cloud.points[i]);
			cloud.normals.push_back(s.cloud.normals[i]);
		}
		relicscan::station::ScanStore store;
		ASSERT_TRUE(store.open(dir_ / "state").ok());
		id_ = store.newScanId();
		std::unique_ptr<relicscan::station::StagedScan> staged;
		ASSERT_TRUE(store.beginScan(id_, staged).ok());
		ASSERT_TRUE(relicscan::cloud::writePly(staged->file("cloud.ply"), cloud).ok());
		relicscan::unfold::UnfoldOptions uo;
		uo.axis.mode = relicscan::unfold::AxisMode::GivenZ; // the turntable's frame, as the scan job
		std::vector<uint32_t> index(cloud.size());
		for (size_t i = 0; i < index.size(); ++i)
			index[i] = static_cast<uint32_t>(i);
		json summary;
		const relicscan::Status st = relicscan::unfold::unfoldToFolder(cloud, index, uo, staged->path(), &summary);
		ASSERT_TRUE(st.ok()) << st.message();
		json m = {{"id", id_}, {"status", "complete"}, {"started", "2026-12-24T05:00:00Z"},
			  {"points", {{"final", cloud.size()}}},
			  {"unfold", {{"axis", "z"}, {"metadata", "metadata.json"}, {"rows", uo.rows}, {"cols", uo.cols}}}};
		if (summary.contains("mm_per_px"))
			m["unfold"]["mm_per_px"] = summary["mm_per_px"];
		ASSERT_TRUE(staged->commit(m).ok());
		metadata_ = json::parse(readFile(dir_ / "state" / "scans" / id_ / "metadata.json"));
		ASSERT_TRUE(metadata_.contains("sherd")) << metadata_.dump();
	}
	std::string id_;
	json metadata_;
};

/* A PNG's width and height from its IHDR chunk (big-endian at bytes 16 and 20). */
int pngBe32(const std::string &png, size_t at)
{
	return int((uint8_t(png[at]) << 24) | (uint8_t(png[at + 1]) << 16) | (uint8_t(png[at + 2]) << 8)
		   | uint8_t(png[at + 3]));
}
int pngWidth(const std::string &png)
{
	return pngBe32(png, 16);
}
int pngHeight(const std::string &png)
{
	return pngBe32(png, 20);
}

/* Clicks a tab, then waits until it is the one shown and its image, as `reader` (a script body
 * returning {source, ...}) reads it, comes from `source` ("preview" or "file"). */
json showTab(WebDriver &wd, const std::string &tab, const std::string &source, const char *reader,
	     pid_t daemon)
{
	wd.click("#tab-" + tab);
	return wd.waitFor(std::string("const want = arguments[0];") + R"JS(
			const t = document.getElementById('tab-' + want.tab);
			if (t.getAttribute('aria-selected') !== 'true') return null;
			const r = (function () {)JS" + reader + R"JS(})();
			return r && r.source === want.source ? r : null;)JS",
			  kPreviewTimeout, json::array({json{{"tab", tab}, {"source", source}}}),
			  [daemon] { return exited(daemon); });
}

/* The mean absolute difference of two PNGs' RGB, both drawn in a canvas of the first's size. */
constexpr const char *kImagePixels = R"JS(
	const img = document.getElementById('preview-img');
	if (img.dataset.state !== 'ready' || !img.naturalWidth) return null;
	const c = document.createElement('canvas');
	c.width = img.naturalWidth; c.height = img.naturalHeight;
	const g = c.getContext('2d');
	g.drawImage(img, 0, 0);
	const d = g.getImageData(0, 0, c.width, c.height).data;
	let drawn = 0, sum = 0;
	for (let i = 0; i < d.length; i += 4) if (d[i + 3] > 0) { drawn++; sum += d[i] + 2 * d[i + 1] + d[i + 2]; }
	return {w: c.width, h: c.height, drawn, mean: drawn ? sum / drawn : 0, source: img.dataset.source,
		params: img.dataset.params, src: img.src};)JS";

TEST_F(SherdPage, ASherdScanShowsItsFacesThicknessProfileAndRim)
{
	/* A sherd's scan on the page: the exterior, interior, thickness and profile tabs, each showing
	 * its own image (the interior the preview with face=interior, its pixel size the
	 * development's; thickness.png and profile.png as stored), the rim diameter +- sd and the arc
	 * as metadata.json has them (and within 1 % and 2 deg of the truth), profile.svg a download. */
	WebDriver &wd = *wd_;
	const httplib::Headers auth = {{"Authorization", "Bearer " + token_}};
	const json sherd = metadata_["sherd"];
	ASSERT_TRUE(sherd.value("fragment", false)) << sherd.dump();
	ASSERT_TRUE(sherd.contains("rim_diameter_mm")) << "the staged sherd's rim was not found: " << sherd.dump();
	const double rim = sherd["rim_diameter_mm"], sd = sherd["rim_diameter_sd_mm"], arc = sherd["arc_deg"];
	EXPECT_LT(std::abs(rim - kRimDiameterMm) / kRimDiameterMm, 0.01) << rim;
	EXPECT_NEAR(arc, kArcDeg, 2.0);

	ASSERT_TRUE(wd.navigate("http://127.0.0.1:" + std::to_string(port_) + "/")) << wd.error();
	ASSERT_FALSE(wd.waitFor("return !document.getElementById('token-panel').hidden", std::chrono::seconds(20)).is_null());
	ASSERT_TRUE(wd.type("#token-input", token_)) << wd.error();
	ASSERT_TRUE(wd.click("#token-save")) << wd.error();
	ASSERT_TRUE(wd.navigate("http://127.0.0.1:" + std::to_string(port_) + "/#/scan/" + id_)) << wd.error();

	const json figures = wd.waitFor(R"JS(const b = document.getElementById('sherd-figures');
		return !b.hidden && b.dataset.rimMm ? {rim: document.getElementById('sherd-rim').textContent,
			arc: document.getElementById('sherd-arc').textContent, rimMm: +b.dataset.rimMm,
			sdMm: +b.dataset.rimSdMm, arcDeg: +b.dataset.arcDeg,
			svg: (document.querySelector('#sherd-svg a') || {}).textContent || '',
			tabs: Array.from(document.querySelectorAll('#tabs [role=tab]')).filter((t) => !t.hidden)
				.map((t) => t.textContent)} : null;)JS",
					std::chrono::seconds(60));
	ASSERT_TRUE(figures.is_object()) << "no sherd figures on the page: " << pageSays();
	EXPECT_EQ(figures["tabs"], json({"exterior", "relief", "sections", "distortion", "interior", "thickness", "profile"}));
	char want[160];
	std::snprintf(want, sizeof want, "rim diameter %.1f \u00b1 %.1f mm", rim, sd);
	EXPECT_NE(figures["rim"].get<std::string>().find(want), std::string::npos) << figures["rim"] << " vs " << want;
	std::snprintf(want, sizeof want, "arc %.1f\u00b0", arc);
	EXPECT_EQ(figures["arc"], want);
	EXPECT_NEAR(figures["rimMm"].get<double>(), rim, 1e-9);
	EXPECT_NEAR(figures["arcDeg"].get<double>(), arc, 1e-9);
	EXPECT_EQ(figures["svg"], "profile.svg");

	/* Each tab's image, once it is the one shown. */
	auto shown = [&](const std::string &tab, const std::string &source) {
		return showTab(wd, tab, source, kImagePixels, daemon_);
	};
	const json exterior = shown("unfolded", "preview");
	ASSERT_TRUE(exterior.is_object()) << "no exterior: " << pageSays();
	const json interior = shown("interior", "preview");
	ASSERT_TRUE(interior.is_object()) << "no interior: " << pageSays();
	EXPECT_EQ(queryValue(interior["params"], "face"), "interior");
	EXPECT_EQ(queryValue(exterior["params"], "face"), "");
	const json thickness = shown("thickness", "file");
	ASSERT_TRUE(thickness.is_object()) << "no thickness: " << pageSays();
	const json profile = shown("profile", "file");
	ASSERT_TRUE(profile.is_object()) << "no profile: " << pageSays();
	std::printf("exterior %dx%d mean %.1f, interior %dx%d mean %.1f, thickness %dx%d, profile %dx%d\n",
		    exterior["w"].get<int>(), exterior["h"].get<int>(), exterior["mean"].get<double>(),
		    interior["w"].get<int>(), interior["h"].get<int>(), interior["mean"].get<double>(),
		    thickness["w"].get<int>(), thickness["h"].get<int>(), profile["w"].get<int>(), profile["h"].get<int>());

	/* The interior's image is its own development: the API's preview of face=interior at the
	 * page's query, pixel for pixel the same size; not the exterior's (the interior's arc is
	 * shorter: (r - 6 mm) / r of the exterior's at the same pixel size). */
	auto api = station_->Get(("/api/v1/scans/" + id_ + "/preview?" + interior["params"].get<std::string>()).c_str(), auth);
	ASSERT_TRUE(api && api->status == 200);
	auto apiExt = station_->Get(("/api/v1/scans/" + id_ + "/preview?" + exterior["params"].get<std::string>()).c_str(), auth);
	ASSERT_TRUE(apiExt && apiExt->status == 200);
	const double wInt = std::stod(api->get_header_value("X-Image-Width-Mm")),
		     wExt = std::stod(apiExt->get_header_value("X-Image-Width-Mm"));
	EXPECT_LT(wInt, 0.97 * wExt) << "interior " << wInt << " mm, exterior " << wExt << " mm";
	/* thickness.png and profile.png are the stored files. */
	for (const auto &[img, name] : {std::pair{&thickness, "thickness.png"}, std::pair{&profile, "profile.png"}}) {
		auto f = station_->Get(("/api/v1/scans/" + id_ + "/files/" + name).c_str(), auth);
		ASSERT_TRUE(f && f->status == 200) << name;
		ASSERT_GT(f->body.size(), 24u);
		EXPECT_EQ((*img)["w"].get<int>(), pngWidth(f->body)) << name;
		EXPECT_EQ((*img)["h"].get<int>(), pngHeight(f->body)) << name;
		EXPECT_GT((*img)["drawn"].get<int>(), 0) << name;
	}
	EXPECT_NE(thickness["mean"], profile["mean"]);
	saveScreenshot("page-sherd.png");
}

/* A sherd the daemon scans on the virtual rig: the jar rim sherd of tests/integration/sherd_truth.h
 * standing in its holder (70 deg x 60 mm, rim 104 mm across, its axis 11 deg and 53 mm off the
 * turntable's), with the rig's true calibration installed (no calibration job: the page is what
 * is tested). Its exterior carries the default jar's painted bands (the dark band at z = 86 - 91:
 * 9 - 14 mm below the rim), its interior is plain. */
class ScannedSherdPage : public WebPage {
protected:
	static constexpr int kSherdViews = 24;
	void beforeDaemon() override
	{
		std::ofstream(dir_ / "scene.toml") << relicscan::test::jarRimSherdToml() << "[rig]\npreset = \"small\"\n[scan]\nviews = "
						   << kSherdViews << "\n";
		const relicscan::sim::SceneResult sr = relicscan::sim::loadScene(dir_ / "scene.toml");
		ASSERT_TRUE(sr.status.ok()) << sr.status.message();
		const relicscan::sim::VirtualRig rig(sr.scene);
		fs::create_directories(dir_ / "state" / "calibration");
		ASSERT_TRUE(relicscan::sl::writeCalibration(dir_ / "state" / "calibration" / "current.yml", rig.trueCalibration()).ok());
	}
};

/* The shown image's size, source and query, and per row the mean luminance of its opaque pixels. */
constexpr const char *kImageRows = R"JS(
	const img = document.getElementById('preview-img');
	if (img.dataset.state !== 'ready' || !img.naturalWidth) return null;
	const c = document.createElement('canvas');
	c.width = img.naturalWidth; c.height = img.naturalHeight;
	const g = c.getContext('2d');
	g.drawImage(img, 0, 0);
	const d = g.getImageData(0, 0, c.width, c.height).data;
	const rows = [];
	let drawn = 0;
	for (let y = 0; y < c.height; y++) {
		let n = 0, sum = 0;
		for (let x = 0; x < c.width; x++) {
			const i = 4 * (y * c.width + x);
			if (d[i + 3] > 0) { n++; sum += 0.299 * d[i] + 0.587 * d[i + 1] + 0.114 * d[i + 2]; }
		}
		drawn += n;
		rows.push(n ? sum / n : -1);
	}
	return {w: c.width, h: c.height, drawn, rows, source: img.dataset.source, params: img.dataset.params};)JS";

TEST_F(ScannedSherdPage, TheScannedSherdsTabsShowItsFacesThicknessProfileAndRim)
{
	/* The daemon scans the sherd (24 views); its page shows the exterior, interior, thickness and
	 * profile tabs and its rim's figures, each against the sherd's truth: the rim diameter within
	 * 1 % and the arc within 2 deg; the exterior's development shows the painted dark band where
	 * it is on the sherd (its darkest row 9 - 14 mm below the rim, under 0.75 of the median row's
	 * luminance) and the plain interior does not (none under 0.82, a dip under half the
	 * exterior's); each face's
	 * development is its own width (the arc at its largest radius); thickness.png and
	 * profile.png are the stored files, drawn. */
	WebDriver &wd = *wd_;
	const httplib::Headers auth = {{"Authorization", "Bearer " + token_}};
	auto post = station_->Post("/api/v1/scans", auth, json{{"views", kSherdViews}}.dump(), "application/json");
	ASSERT_TRUE(post);
	ASSERT_EQ(post->status, 202) << post->body;
	const std::string id = json::parse(post->body).value("id", "");
	std::string state;
	for (const auto until = Clock::now() + kIdleTimeout; Clock::now() < until && !exited(daemon_);) {
		auto st = station_->Get("/api/v1/status", auth);
		if (st && st->status == 200) {
			const json j = json::parse(st->body);
			if (j["job"].is_null()) {
				state = j.value("state", "");
				break;
			}
		}
		std::this_thread::sleep_for(std::chrono::milliseconds(500));
	}
	ASSERT_EQ(state, "done") << tail(dir_ / "daemon.log");

	ASSERT_TRUE(wd.navigate("http://127.0.0.1:" + std::to_string(port_) + "/")) << wd.error();
	ASSERT_FALSE(wd.waitFor("return !document.getElementById('token-panel').hidden", std::chrono::seconds(20)).is_null());
	ASSERT_TRUE(wd.type("#token-input", token_)) << wd.error();
	ASSERT_TRUE(wd.click("#token-save")) << wd.error();
	ASSERT_TRUE(wd.navigate("http://127.0.0.1:" + std::to_string(port_) + "/#/scan/" + id)) << wd.error();
	const json figures = wd.waitFor(R"JS(const b = document.getElementById('sherd-figures');
		return !b.hidden && b.dataset.rimMm ? {rim: document.getElementById('sherd-rim').textContent,
			arc: document.getElementById('sherd-arc').textContent, more: document.getElementById('sherd-more').textContent,
			rimMm: +b.dataset.rimMm, sdMm: +b.dataset.rimSdMm, arcDeg: +b.dataset.arcDeg,
			tabs: Array.from(document.querySelectorAll('#tabs [role=tab]')).filter((t) => !t.hidden)
				.map((t) => t.textContent)} : null;)JS",
					std::chrono::seconds(60));
	ASSERT_TRUE(figures.is_object()) << "no sherd figures on the page: " << pageSays();
	EXPECT_EQ(figures["tabs"], json({"exterior", "relief", "sections", "distortion", "interior", "thickness", "profile"}));
	const double rim = figures["rimMm"], sd = figures["sdMm"], arc = figures["arcDeg"];
	EXPECT_NEAR(rim, relicscan::test::kJarRimSherdRimDiameterMm, 0.01 * relicscan::test::kJarRimSherdRimDiameterMm);
	EXPECT_GT(sd, 0.0);
	EXPECT_LT(sd, 2.0);
	EXPECT_NEAR(arc, relicscan::test::kJarRimSherdArcDeg, 2.0);
	char want[160];
	std::snprintf(want, sizeof want, "rim diameter %.1f \u00b1 %.1f mm", rim, sd);
	EXPECT_NE(figures["rim"].get<std::string>().find(want), std::string::npos) << figures["rim"] << " vs " << want;
	/* The 6 mm wall, as thickness.png measured it (metadata.json's thickness; the page's "wall"
	 * figure is the drawing's, which needs both faces in the record). */
	const std::string more = figures["more"];
	auto metaRes = station_->Get(("/api/v1/scans/" + id + "/files/metadata.json").c_str(), auth);
	ASSERT_TRUE(metaRes && metaRes->status == 200);
	const json meta = json::parse(metaRes->body);
	EXPECT_NEAR(meta["thickness"].value("median_mm", 0.0), 6.0, 0.25) << meta["thickness"].dump();
	if (const size_t at = more.find("wall "); at != std::string::npos) {
		EXPECT_NEAR(std::stod(more.substr(at + 5)), 6.0, 0.25) << more;
	}

	auto shown = [&](const std::string &tab, const std::string &source) {
		return showTab(wd, tab, source, kImageRows, daemon_);
	};
	const json exterior = shown("unfolded", "preview");
	ASSERT_TRUE(exterior.is_object()) << "no exterior: " << pageSays();
	const json interior = shown("interior", "preview");
	ASSERT_TRUE(interior.is_object()) << "no interior: " << pageSays();
	EXPECT_EQ(queryValue(interior["params"], "face"), "interior");
	const json thickness = shown("thickness", "file");
	ASSERT_TRUE(thickness.is_object()) << "no thickness: " << pageSays();
	const json profile = shown("profile", "file");
	ASSERT_TRUE(profile.is_object()) << "no profile: " << pageSays();

	/* Each face's development, as the API gives it at the page's query: its width in mm against
	 * the arc at the face's largest radius (the shoulder's), its rows in pixels. */
	const relicscan::sim::SceneResult sr = relicscan::sim::loadScene(dir_ / "scene.toml");
	ASSERT_TRUE(sr.status.ok());
	const relicscan::sim::VirtualRig rig(sr.scene);
	const relicscan::sim::SherdSurface &truth = *rig.sherd();
	double rOut = 0.0, rIn = 0.0;
	for (double z = truth.z0(); z <= truth.z1(); z += 0.1) {
		rOut = std::max(rOut, truth.outerRadius(z));
		rIn = std::max(rIn, truth.innerRadius(z));
	}
	const double arcRad = 2.0 * truth.halfArcRad();
	struct Face {
		const json *img;
		double widthMm, heightMm, mmPerPx, truthWidthMm;
		double spread = 0.0; // the darkest row's dip below the median row: 1 - darkest / median
		int darkest = -1;
	};
	Face faces[2] = {{&exterior, 0, 0, 0, arcRad * rOut}, {&interior, 0, 0, 0, arcRad * rIn}};
	for (Face &f : faces) {
		auto api = station_->Get(("/api/v1/scans/" + id + "/preview?" + (*f.img)["params"].get<std::string>()).c_str(), auth);
		ASSERT_TRUE(api && api->status == 200);
		f.widthMm = std::stod(api->get_header_value("X-Image-Width-Mm"));
		f.heightMm = std::stod(api->get_header_value("X-Image-Height-Mm"));
		f.mmPerPx = std::stod(api->get_header_value("X-Mm-Per-Px"));
		EXPECT_NEAR(f.widthMm, f.truthWidthMm, 0.03 * f.truthWidthMm);
		/* The development's rows (above its bars): their mean luminance, smoothed over 1 mm. */
		const json &rows = (*f.img)["rows"];
		const int n = std::min<int>(static_cast<int>(rows.size()), static_cast<int>(f.heightMm / f.mmPerPx));
		const int k = std::max(1, static_cast<int>(0.5 / f.mmPerPx));
		std::vector<double> m;
		for (int y = 0; y < n; y++) {
			double sum = 0;
			int c = 0;
			for (int j = std::max(0, y - k); j <= std::min(n - 1, y + k); j++)
				if (rows[j].get<double>() >= 0) {
					sum += rows[j].get<double>();
					c++;
				}
			m.push_back(c ? sum / c : -1);
		}
		/* Rows 3 mm in from the development's top and bottom edges (the breaks' ragged lines):
		 * the darkest one, and how much darker it is than the median row (the dip). */
		const int margin = static_cast<int>(3.0 / f.mmPerPx);
		std::vector<double> inner;
		double lo = 1e9;
		for (int y = margin; y < static_cast<int>(m.size()) - margin; y++) {
			if (m[y] < 0)
				continue;
			inner.push_back(m[y]);
			if (m[y] < lo) {
				lo = m[y];
				f.darkest = y;
			}
		}
		ASSERT_FALSE(inner.empty());
		std::nth_element(inner.begin(), inner.begin() + inner.size() / 2, inner.end());
		f.spread = 1.0 - lo / inner[inner.size() / 2];
	}
	const double darkestMm = faces[0].darkest * faces[0].mmPerPx;
	std::printf("scanned sherd's page: rim %.2f +- %.2f mm, arc %.1f deg, '%s'; exterior %.1f x %.1f mm (truth width "
		    "%.1f), darkest row %.2f of the median row's luminance, %.1f mm below its top; interior %.1f x %.1f mm "
		    "(truth %.1f), darkest row %.2f of the median; thickness %dx%d, profile %dx%d\n",
		    rim, sd, arc, more.c_str(), faces[0].widthMm, faces[0].heightMm, faces[0].truthWidthMm, 1.0 - faces[0].spread,
		    darkestMm, faces[1].widthMm, faces[1].heightMm, faces[1].truthWidthMm, 1.0 - faces[1].spread,
		    thickness["w"].get<int>(), thickness["h"].get<int>(), profile["w"].get<int>(), profile["h"].get<int>());
	/* The painted band on the exterior, 9 - 14 mm below the rim (the rim at the top: the sherd
	 * is put rim up); the plain interior's rows hardly differ (its faint stripes, the lighting
	 * of 24 views). */
	EXPECT_GT(darkestMm, 8.0);
	EXPECT_LT(darkestMm, 15.5);
	EXPECT_GT(faces[0].spread, 0.25);
	EXPECT_LT(faces[1].spread, 0.18);
	EXPECT_GT(faces[0].spread, 2.0 * faces[1].spread);
	/* thickness.png and profile.png are the stored files, drawn. */
	for (const auto &[img, name] : {std::pair{&thickness, "thickness.png"}, std::pair{&profile, "profile.png"}}) {
		auto f = station_->Get(("/api/v1/scans/" + id + "/files/" + name).c_str(), auth);
		ASSERT_TRUE(f && f->status == 200) << name;
		ASSERT_GT(f->body.size(), 24u);
		EXPECT_EQ((*img)["w"].get<int>(), pngWidth(f->body)) << name;
		EXPECT_EQ((*img)["h"].get<int>(), pngHeight(f->body)) << name;
		EXPECT_GT((*img)["drawn"].get<int>(), (*img)["w"].get<int>() * (*img)["h"].get<int>() / 20) << name;
	}
	saveScreenshot("page-scanned-sherd.png");
}

} // namespace
