"""Recording of runs to MCAP, reading them back, deterministic replay and Rerun views (DESIGN §7).

A run folder `runs/<run_id>/` holds `run.mcap` (and `run.001.mcap`, ... when a restarted recorder
continued the run), `run.json` (wall-clock facts: host, start time, wall seconds; never in the MCAP)
and `run.rrd` (the Rerun view). Every MCAP segment, profile "simrob", holds:

* metadata `simrob.run` (JSON values: format, scenario, scenario_file, scenario_source, seed, run_id,
  dt_s, ticks, roles, versions, attachments = {name: sha256}), `simrob.segment` (index,
  resumed_after_tick) and, once closed, `simrob.summary`;
* the scenario TOML and every file it names as attachments (time 0), so one file replays the run;
* channels (message encoding "msgpack", no schema): `clock/grant` (the grant's canonical bytes),
  `clock/fingerprint` (the 32-byte chain after the tick), one per blackboard key `role/entry` (the
  envelope bytes as they travelled), `events/swap`, `events/fault`; every message has log time =
  publish time = sim ns and sequence = tick;
* zstd-compressed chunks of 20 ticks each (layout.TICKS_PER_CHUNK, the last one may hold fewer). A flush
  that does not complete a chunk appends the ticks since the last flush to `run.mcap.pending` (an MCAP
  stream of one chunk per flush), removed once they are in a chunk: a crash loses at most the tick
  being written, and RunReader reads a cut-off segment's pending file after it.

Modules: writer (RunWriter), reader (RunReader), playback (Playback participant), replay (replay),
rerun_view (RerunLogger, RerunSink, rrd_from_recording), rerun_control (the control entries), rerun_blueprint
(the layout), rerun_style (colours), cli_support (replay/inspect/view commands),
mcap_stream (the MCAP encoder), layout (names and constants), errors, synthetic (test/bench data).
"""
