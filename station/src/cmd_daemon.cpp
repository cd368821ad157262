/* relicscan daemon: the station. relicscan token: its API token. */
#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <thread>
#include <unistd.h>

#include <pthread.h>
#include <systemd/sd-daemon.h>

#include "avahi_service.h"
#include "http_api.h"
#include "relicscan/common/log.h"
#include "relicscan/common/log_format.h"
#include "relicscan/station/cli_common.h"
#include "relicscan/station/commands.h"
#include "station.h"
#include "station_config.h"

namespace relicscan::station {

namespace {

constexpr const char *kDefaultConfig = "/etc/relicscan/station.toml";

/* Blocks the signals the main loop waits for, in this thread and every thread started after. */
sigset_t blockDaemonSignals()
{
	sigset_t set;
	sigemptyset(&set);
	sigaddset(&set, SIGTERM);
	sigaddset(&set, SIGINT);
	sigaddset(&set, SIGHUP);
	pthread_sigmask(SIG_BLOCK, &set, nullptr);
	return set;
}

int runDaemon(const std::string &configPath)
{
	auto log = log::category("daemon");
	log::setFormat(log::formatForStderr(log::Format::Timestamped));
	StationConfigResult cr = loadStationConfig(configPath);
	if (!cr.status.ok())
		return reportError(cr.status);
	StationConfig config = std::move(cr.config);

	TokenResult tr = loadOrCreateToken(config.http.tokenFile);
	if (!tr.status.ok())
		return reportError({tr.status.code(), "[http] token_file: " + tr.status.message()});

	const sigset_t signals = blockDaemonSignals();
	Station station(config);
	if (Status st = station.start(); !st.ok()) {
		station.shutdown();
		return reportError(st);
	}
	HttpApi api(station, config, tr.token);
	if (Status st = api.bind(); !st.ok()) {
		station.shutdown();
		return reportError(st);
	}
	std::thread server([&] { api.serve(); });
	/* The page's name on the site network ([station] avahi_service; empty: none). */
	bool avahi = false;
	if (!config.host.avahiService.empty()) {
		const Status st = writeAvahiService(config.host.avahiService, config.host.name, api.port(),
						    !config.http.tlsCert.empty());
		avahi = st.ok();
		if (st.ok())
			log->info("Avahi: {} announces '{}' on port {}", config.host.avahiService.string(), config.host.name,
				  api.port());
		else
			log->info("Avahi: no service file ({})", st.message());
	}

	uint64_t watchdogUs = 0;
	const bool watchdog = sd_watchdog_enabled(0, &watchdogUs) > 0 && watchdogUs > 0;
	sd_notifyf(0, "READY=1\nSTATUS=%s", station.statusLine().c_str());
	log->info("relicscan daemon ready (config {}, port {})", configPath, api.port());

	/* The main loop: signals, the watchdog, STATUS= lines. */
	const int64_t tickNs = watchdog ? std::min<int64_t>(1'000'000'000, static_cast<int64_t>(watchdogUs) * 1000 / 3)
					: 1'000'000'000;
	std::string lastStatus;
	for (;;) {
		timespec ts{static_cast<time_t>(tickNs / 1'000'000'000), static_cast<long>(tickNs % 1'000'000'000)};
		siginfo_t info{};
		const int sig = sigtimedwait(&signals, &info, &ts);
		if (sig == SIGTERM || sig == SIGINT) {
			log->info("{}: stopping", sig == SIGTERM ? "SIGTERM" : "SIGINT");
			break;
		}
		if (sig == SIGHUP) {
			sd_notify(0, "RELOADING=1");
			StationConfigResult next = loadStationConfig(configPath);
			if (!next.status.ok())
				log->error("SIGHUP: the new config is refused, keeping the old one: {}", next.status.message());
			else if (Status st = station.reload(next.config); !st.ok())
				log->error("SIGHUP: keeping the old config: {}", st.message());
			else
				log->info("SIGHUP: config {} re-read", configPath);
			sd_notify(0, "READY=1");
		}
		if (watchdog)
			sd_notify(0, "WATCHDOG=1");
		const std::string line = station.statusLine();
		if (line != lastStatus) {
			sd_notifyf(0, "STATUS=%s", line.c_str());
			lastStatus = line;
		}
	}
	/* The table stopped and the projector blanked first, then the port closed. */
	if (avahi)
		::unlink(config.host.avahiService.c_str());
	station.shutdown();
	sd_notify(0, "STOPPING=1\nSTATUS=stopping");
	api.stop();
	server.join();
	log->info("stopped");
	return 0;
}

} // namespace

void addDaemonCommand(CLI::App &app, int &exitCode)
{
	auto config = std::make_shared<std::string>(kDefaultConfig);
	CLI::App *cmd = app.add_subcommand("daemon", kDaemonSummary);
	cmd->add_option("--config", *config, "the station's TOML config")->capture_default_str();
	cmd->callback([config, &exitCode] {
		/* The daemon logs what it does; -v adds the details. */
		if (spdlog::get_level() > spdlog::level::info)
			log::setLevel(spdlog::level::info);
		exitCode = runDaemon(*config);
	});
}

void addTokenCommand(CLI::App &app, int &exitCode)
{
	auto config = std::make_shared<std::string>(kDefaultConfig);
	CLI::App *cmd = app.add_subcommand("token", kTokenSummary);
	cmd->add_option("--config", *config, "the station's TOML config")->capture_default_str();
	cmd->callback([config, &exitCode] {
		StationConfigResult cr = loadStationConfig(*config);
		if (!cr.status.ok()) {
			exitCode = reportError(cr.status);
			return;
		}
		TokenResult tr = readToken(cr.config.http.tokenFile);
		if (!tr.status.ok()) {
			exitCode = reportError(tr.status);
			return;
		}
		std::printf("%s\n", tr.token.c_str());
		exitCode = 0;
	});
}

} // namespace relicscan::station
