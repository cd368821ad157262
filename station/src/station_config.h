#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "relicscan/common/status.h"
#include "relicscan/drivers/button.h"
#include "relicscan/drivers/camera.h"
#include "relicscan/sl/exposure_plan.h"
#include "relicscan/drivers/projector.h"
#include "relicscan/drivers/status_led.h"
#include "relicscan/drivers/turntable.h"

namespace relicscan::station {

/*
 * The station's configuration: one TOML file (default /etc/relicscan/station.toml), every key
 * checked when it is read. An unknown section or key, a wrong type or a value out of range is
 * refused with one line naming it: "<file>: [http] port: 70000 is out of range 1..65535".
 *
 * [http]     bind, port, token_file, tls_cert, tls_key (both or neither), web_root (empty: found),
 *            max_connections_per_client (1..64), timeout_s (1..600)
 * [storage]  state_dir, min_free_mb (0..10^7), render_quota_mb, free_archived (archived scans removed,
 *            oldest first, while the disk holds less than min_free_mb)
 * [station]  name (a DNS label; empty: the host name), avahi_service (the Avahi service file written at
 *            start, removed at stop; empty: none)
 * [archive]  enabled, remote ("name:path" of rclone_config), rclone_config, bwlimit (rclone's),
 *            source_organization (bag-info.txt's Source-Organization), retry_min_s, retry_max_s
 * [drivers]  turntable "gpiod:CHIP" | "mock[:faults]" | "sim"; camera "v4l2:/dev/videoN" |
 *            "libcamera:N" | "sim" | "mock"; projector "drm:/dev/dri/cardN" | "sim" | "mock";
 *            button and led "gpiod:CHIP:LINE" | "mock" | "sim" | "none"
 * [turntable] step_line, dir_line, enable_line, home_line (offsets on the turntable's chip),
 *            dir_active_low, enable_active_low, home_active_low, microsteps, full_steps_per_rev,
 *            gear_ratio, max_speed_deg_s, accel_deg_s2, home_speed_deg_s, home_offset_deg, realtime,
 *            settle_ms (0..10000, default 0: the plate's settle time after a move, no frame exposed
 *            before it; hw-check measures it), step_late_limit_us (0..1000000, default 20000: a
 *            step this late fails the move; 0: no limit), step_pulse_us (0.1..1000, default 2)
 * [camera]   width, height, pixel_format ("rgb8" | "grey8"), fps, exposure ("auto": metered per relic
 *            at each scan's start and locked for it, the default; or microseconds, fixed; the older
 *            exposure_us is the same number, 0 for "auto"), gain (0: auto; with a fixed exposure),
 *            white_balance_k (0: auto, else 1000..20000); the three are applied when the camera opens
 *            (a control the camera lacks fails it with one line) and read back
 * [projector] connector, mode
 * [button]   active_low, bias ("as-is" | "pull-up" | "pull-down" | "disabled"), long_press_ms
 *            (default 2000), debounce_ms
 * [led]      active_low
 * [sim]      scene (a virtual rig scene file; empty: the built-in one)
 * [scan]     views (1..360), voxel_mm (0..10), icp, hdr ("auto": bracket where the metered levels
 *            need it, "off", 2 or 3 exposures per view)
 * [unfold]   rows (1..1000), cols (3..3600)
 * [calibration] board_cols (3..50), board_rows (3..50): the printed board's inner corners across
 *            and down; square_mm (1..200): its square's side as printed (measure it); lift_mm
 *            (0..200): the height of its lowest row of inner corners above the plate when it stands
 *            in its holder (where the turntable frame's z = 0 is put). Defaults: the virtual rig's.
 */
struct StationConfig {
	struct Http {
		std::string bind = "0.0.0.0";
		int port = 8080;
		std::filesystem::path tokenFile = "/var/lib/relicscan/token";
		std::filesystem::path tlsCert; // both set: HTTPS
		std::filesystem::path tlsKey;
		std::filesystem::path webRoot; // empty: the installed or the source tree's web/
		int maxConnectionsPerClient = 8; // a browser opens up to 6 at once
		int timeoutS = 10;             // read and write timeouts of a connection
	} http;
	struct Storage {
		std::filesystem::path stateDir = "/var/lib/relicscan";
		int64_t minFreeMb = 500;
		int64_t renderQuotaMb = 2048; // saved renders, all scans: the oldest are removed past it
		bool freeArchived = false;    // archived scans removed, oldest first, below min_free_mb
	} storage;
	/* [station]: the station's name on the site network and on the archive. */
	struct Host {
		std::string name; // as read ("" in the file: the host name, filled in here)
		std::filesystem::path avahiService = "/etc/avahi/services/relicscan.service"; // "": none
	} host;
	/* [archive]: every stored scan copied as a BagIt bag to remote/<scan id>/ by rclone. */
	struct Archive {
		bool enabled = false;
		std::string remote;                  // "name:path" of rclone's config
		std::filesystem::path rcloneConfig = "/etc/relicscan/rclone.conf"; // rclone's own config file
		std::string bwlimit = "off";         // rclone's --bwlimit ("1M", "512k", "off", "UP:DOWN")
		std::string sourceOrganization;      // bag-info.txt's Source-Organization
		int retryMinS = 10, retryMaxS = 600; // the backoff after a failed attempt, doubling
	} archive;
	/* [drivers] as written (device strings), and the driver configs made from them and the
	 * device sections; button / led "none": buttonWired / ledWired false. */
	struct Drivers {
		std::string turntable = "sim", camera = "sim", projector = "sim", button = "none", led = "none";
	} drivers;
	drivers::TurntableConfig turntable;
	drivers::CameraConfig camera;
	drivers::ProjectorConfig projector;
	drivers::ButtonConfig button;
	drivers::StatusLedConfig led;
	bool buttonWired = false;
	bool ledWired = false;
	struct Sim {
		std::filesystem::path scene;
	} sim;
	struct Scan {
		int views = 24;
		double voxelMm = 0.25;
		bool icp = false;
		/* [camera] exposure = "auto": metered per relic at each scan's start and locked (the
		 * camera in manual throughout); a number: that exposure, fixed (camera.controls). */
		bool meterExposure = true;
		sl::HdrMode hdr = sl::HdrMode::Auto; // [scan] hdr = "auto" | "off" | 2 | 3
	} scan;
	struct Unfold {
		int rows = 20;
		int cols = 36;
	} unfold;
	struct Calibration {
		int boardCols = 8; // inner corners, as sl::BoardSpec counts them
		int boardRows = 6;
		double squareMm = 12.0;
		double liftMm = 15.0;
	} calibration;

	std::filesystem::path source; // the file it was read from (empty: defaults / a string)

	/* The turntable, camera and projector are all "sim": the virtual rig. */
	bool onVirtualRig() const;
};

struct StationConfigResult {
	Status status; // InvalidArgument with the one line naming file, section and key; NotFound; IoError
	StationConfig config;
};

/* Reads and checks a file. */
StationConfigResult loadStationConfig(const std::filesystem::path &path);
/* Parses and checks TOML text; sourceName is what messages name as the file. */
StationConfigResult parseStationConfig(std::string_view toml, const std::string &sourceName);

/* The config as JSON for the manifest and /status (same section and key names as the file;
 * no secrets: paths only). */
nlohmann::json stationConfigJson(const StationConfig &config);

/* The API token. */
struct TokenResult {
	Status status;
	std::string token;  // 64 hex digits (32 random bytes from getrandom)
	bool created = false;
};
/* Reads the token file, or when it is absent makes it: 32 random bytes as hex, mode 0600, written
 * atomically (its folder created 0700 when missing). A file that is empty, shorter than 32
 * characters or readable by group or others is refused with the reason. */
TokenResult loadOrCreateToken(const std::filesystem::path &file);
/* Reads it only (relicscan token). */
TokenResult readToken(const std::filesystem::path &file);
/* Constant-time comparison (the length is not secret). */
bool tokensEqual(std::string_view a, std::string_view b);

} // namespace relicscan::station
