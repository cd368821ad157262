#pragma once

namespace relicscan::log {

/* How lines look, for every category existing and future: Plain "[I] unfold: ..." (the CLI),
 * Timestamped "2026-12-16 14:15:02.123 [I] station: ..." (a daemon on a terminal), Journal
 * "<6>station: ..." (under systemd: journald takes the sd-daemon level prefix and adds the time). */
enum class Format { Plain, Timestamped, Journal };
void setFormat(Format format);
/* Journal when stderr is the journal's stream (JOURNAL_STREAM names it), else the given one. */
Format formatForStderr(Format otherwise);

} // namespace relicscan::log
