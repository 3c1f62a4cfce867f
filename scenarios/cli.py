"""The `simrob` command line: run, check, list, and the per-process entry points of a distributed run."""
from __future__ import annotations

import argparse
import importlib
import json
import signal
import sys
import time
from pathlib import Path

from bus.errors import ERROR_PREFIX, EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, ScenarioError, SimulationError

BENCHES = ("stack", "clock", "world", "localizer", "recorder", "r250", "detmath", "planner")


def _scenario(args, check=None) -> "Scenario":  # noqa: F821 - imported lazily to keep `simrob --help` fast
    """The scenario of the command line; `check`: the roles whose checks run (None: all)."""
    from scenarios.loader import load_scenario
    return load_scenario(args.scenario, check).with_overrides(seed=args.seed, ticks=args.ticks)


def default_run_id(scenario) -> str:
    """Deterministic: the same scenario and seed give the same run id, hence byte-identical recordings."""
    return f"{scenario.name}-s{scenario.seed}"


def _clear_recording(run_dir: Path) -> None:
    for old in list(run_dir.glob("run*.mcap")) + list(run_dir.glob("run*.mcap.pending")) + [run_dir / "run.json", run_dir / "run.rrd"]:
        if old.is_file():
            old.unlink()


def _progress(total: int, quiet: bool):
    """A progress callback `on_tick(tick, grant)` drawing a bar on stderr when it is a terminal."""
    if quiet or not sys.stderr.isatty():
        return None, lambda: None
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
    progress = Progress(TextColumn("tick {task.completed}/{task.total}"), BarColumn(), TimeRemainingColumn(),
                        transient=True)
    task = progress.add_task("run", total=total)
    progress.start()
    return (lambda tick, _grant: progress.update(task, completed=tick + 1)), progress.stop


def cmd_run(args) -> int:
    from bus.inproc import run_scenario
    from bus.launcher import run_zenoh
    from scenarios.loader import check_roles

    zenoh = args.transport == "zenoh"  # over zenoh each role's process checks its own role as it starts
    scenario = _scenario(args, check=() if zenoh else None)
    overrides = _impl_overrides(scenario, args.impl, args.transport)
    run_id = args.run_id or default_run_id(scenario)
    run_dir = Path(args.out) / run_id
    record = not args.no_record
    if args.tls and args.transport == "inproc":
        raise ScenarioError("simrob run", "--tls", "an in-process run has no links to encrypt",
                            "drop --tls, or run over zenoh")
    if record:
        run_dir.mkdir(parents=True, exist_ok=True)
        _clear_recording(run_dir)
    on_tick, stop_progress = _progress(scenario.ticks, args.json)
    viewer = []
    if args.view:
        from recorder.rerun_view import RerunSink
        viewer.append(RerunSink(scenario, run_id, spawn=True))
    try:
        if args.transport == "inproc":
            sinks = list(viewer)
            if record:
                from recorder.writer import RunWriter
                sinks.append(RunWriter(run_dir / "run.mcap", scenario, run_id, list(scenario.role_names),
                                       impls=overrides))
            result = run_scenario(scenario, sinks=sinks, run_id=run_id, on_tick=on_tick, impl_overrides=overrides)
        else:
            result = run_zenoh(scenario, run_dir, run_id, record, missing_timeout_s=args.timeout, on_tick=on_tick,
                               extra_sinks=viewer, tls=_tls_dir(args), impl_overrides=overrides,
                               while_starting=lambda: check_roles(scenario, _rust_roles(scenario, overrides)))
    finally:
        stop_progress()
    report = result.as_dict()
    report.update({"scenario": scenario.name, "seed": scenario.seed})
    if record:
        report["recording"] = str(run_dir / "run.mcap")
        _add_wall_facts(run_dir, report)
        from scenarios.metrics import localization_metrics
        metrics = localization_metrics(run_dir)
        if metrics is not None:
            report["localization"] = vars(metrics)
        from scenarios.metrics import navigation_metrics, plan_report
        navigation = navigation_metrics(run_dir)
        if navigation is not None:
            report["navigation"] = vars(navigation)
        plans = plan_report(run_dir, scenario)
        if plans is not None:
            report["plans"] = plans
        if not args.no_rrd:
            from recorder.rerun_view import rrd_from_recording
            report["rrd"] = str(rrd_from_recording(run_dir))
    if args.json:
        print(json.dumps(report))
    else:
        rtf = report["real_time_factor"]
        print(f"scenario {scenario.name} (seed {scenario.seed}) over {result.transport}")
        print(f"  ticks        {result.ticks}   sim {result.sim_s:.2f} s   wall {result.wall_s:.2f} s   "
              f"real-time factor {rtf:.1f}x")
        print(f"  dropped      {result.dropped}   forged {result.forged}   pauses {result.summary.pauses}")
        if "localization" in report:
            m = report["localization"]
            when = f"localized at tick {m['first_localized_tick']}" if m["first_localized_tick"] is not None \
                else "never localized"
            after = (f", mean error after that {100 * m['mean_error_after_localized_m']:.1f} cm"
                     if m["mean_error_after_localized_m"] is not None else "")
            print(f"  localizer    {when}{after}, final error {100 * m['final_error_m']:.1f} cm, "
                  f"collisions {m['collisions']}")
        if "navigation" in report:
            n = report["navigation"]
            goals = ", ".join(f"tick {t} ({100 * d:.1f} cm off)" for t, d in n["goals_reached"]) or "none"
            requests = ", ".join(f"{k} {v}" for k, v in n["plan_requests"].items()) or "none"
            print(f"  navigation   goals reached {len(n['goals_reached'])}: {goals}; collisions {n['collisions']}")
            print(f"               plan requests {sum(n['plan_requests'].values())} ({requests}); "
                  f"map changes {n['map_changes']}; last state {n['final_state']} ({n['final_reason']})")
        for p in report.get("plans", []):
            print(f"  plan {p['request_id']:<7} tick {p['tick']}: {p['status']}, {p['length_m']:.2f} m, "
                  f"{p['waypoints']} waypoints, {p['expanded_cells']} cells" + (", fallback" if p["fallback"] else "")
                  + (f", {p['wall_ms']:.1f} ms" if p["wall_ms"] is not None else ""))
        if record:
            print(f"  recording    {report['recording']}" + (f"   view: simrob view {run_dir}" if "rrd" in report else ""))
        print(f"  fingerprint  {result.fingerprint}")
    return EXIT_OK


def _rust_roles(scenario, overrides: dict[str, str]) -> list[str]:
    """The roles of a run that run in Rust: their processes make no Python check, so `simrob run` makes it
    (every other role's process checks its own role, and the launcher stops the run on its error)."""
    from bus.foreign import is_rust
    return [spec.name for spec in scenario.roles if is_rust(overrides.get(spec.name, spec.impl))]


def _impl_overrides(scenario, items: list[str], transport: str) -> dict[str, str]:
    """`--impl ROLE=IMPL` options as {role: impl}, checked: a known role, once, an importable implementation;
    a Rust one only over Zenoh."""
    from bus.foreign import is_rust
    from scenarios.loader import import_impl
    overrides: dict[str, str] = {}
    for item in items:
        role, sep, impl = item.partition("=")
        field = f"--impl {item}"
        if not sep or not role or not impl:
            raise ScenarioError("simrob run", field, "is not ROLE=IMPL", "write e.g. --impl alpha=rust:counter")
        if role not in scenario.role_names:
            raise ScenarioError(str(scenario.path), field, f"there is no role {role!r}",
                                f"use one of: {', '.join(scenario.role_names)}")
        if role in overrides:
            raise ScenarioError("simrob run", field, f"role {role!r} is given twice", "give one --impl per role")
        import_impl(impl, str(scenario.path), field)
        if is_rust(impl) and transport == "inproc":
            raise ScenarioError("simrob run", field, f"{impl} runs only as its own process over Zenoh",
                                "drop --transport inproc, or give the role a Python implementation")
        overrides[role] = impl
    return overrides


def _add_wall_facts(run_dir: Path, report: dict) -> None:
    """The run's wall-clock facts go to the run.json sidecar, never into the MCAP."""
    sidecar = run_dir / "run.json"
    try:
        facts = json.loads(sidecar.read_text())
    except (OSError, ValueError):
        facts = {}
    facts["run"] = {k: report[k] for k in ("wall_s", "real_time_factor", "transport", "ticks", "fingerprint")}
    sidecar.write_text(json.dumps(facts, indent=1))


def cmd_check(args) -> int:
    from scenarios.loader import load_scenario
    scenario = load_scenario(args.scenario)
    print(f"{scenario.path}: ok ({scenario.name}: {len(scenario.roles)} roles, {scenario.ticks} ticks of "
          f"{scenario.dt_s:g} s, {len(scenario.events)} events)")
    return EXIT_OK


def cmd_scenarios(args) -> int:
    from scenarios.loader import list_scenarios, load_scenario
    rows = []
    for name in list_scenarios():
        try:
            scenario = load_scenario(name)
            rows.append({"name": name, "description": scenario.description, "roles": list(scenario.role_names),
                         "ticks": scenario.ticks})
        except ScenarioError as exc:
            rows.append({"name": name, "description": f"INVALID: {exc}", "roles": [], "ticks": 0})
    if args.json:
        print(json.dumps(rows))
    else:
        width = max((len(r["name"]) for r in rows), default=4)
        for row in rows:
            print(f"{row['name']:<{width}}  {row['description']}")
    return EXIT_OK


def cmd_node(args) -> int:
    from bus.conductor import RECORDER
    from bus.process import run_recorder, run_role

    scenario = _scenario(args, check=() if args.role == RECORDER else (args.role,))  # the others: checked by the launcher
    run_id = args.run_id or default_run_id(scenario)
    credentials = Path(args.credentials) if args.credentials else None
    if args.role == RECORDER:
        from recorder.layout import segment_paths
        from recorder.writer import RunWriter
        out = Path(args.out)
        roles = list(scenario.role_names)
        impls = dict(item.partition("=")[::2] for item in args.recorded_impl)

        def open_writer(resumed: bool) -> list:
            """Continue the recording after a crash of the recorder; a new run starts a new one."""
            if resumed and segment_paths(out):
                return [RunWriter.resume(out, scenario, run_id, roles)]
            _clear_recording(out)
            return [RunWriter(out / "run.mcap", scenario, run_id, roles, impls=impls)]

        run_recorder(args.connect, run_id, credentials, open_writer, tls=_tls_dir(args))
        return EXIT_OK
    rust = _rust_impl(scenario, args.role, args.impl)
    if rust:
        from bus.foreign import run_rust_role
        run_rust_role(scenario, args.role, args.connect, run_id, credentials, rust, tls=_tls_dir(args))
    run_role(scenario, args.role, args.connect, run_id, credentials, impl=args.impl, tls=_tls_dir(args))
    return EXIT_OK


def _tls_dir(args) -> Path | None:
    """The certificate folder of --tls; with --run and no --tls, the one the running `simrob run` uses."""
    from bus.launcher import STACK_FILE
    if getattr(args, "tls", None):
        return Path(args.tls)
    if getattr(args, "run", None):
        try:
            tls = json.loads((Path(args.out) / args.run / STACK_FILE).read_text()).get("tls")
        except (OSError, ValueError):
            return None
        return Path(tls) if tls else None
    return None


def _rust_impl(scenario, role: str, impl: str | None) -> str | None:
    """The role's 'rust:<name>' implementation (`impl`, else the scenario's), None when it is Python."""
    from bus.foreign import is_rust
    chosen = impl or (scenario.role(role).impl if role in scenario.role_names else None)
    return chosen if is_rust(chosen) else None


def _join_run(args) -> tuple["Scenario", str, Path | None, str]:  # noqa: F821
    """The scenario, router endpoint, credentials file and run id of a running run: from --run (a `simrob
    run` on this machine: runs/<id>/stack.json) or from --connect, --scenario and --credentials."""
    from bus.launcher import STACK_FILE
    from scenarios.loader import load_scenario

    if args.run:
        stack_file = Path(args.out) / args.run / STACK_FILE
        try:
            stack = json.loads(stack_file.read_text())
        except (OSError, ValueError) as exc:
            raise ScenarioError(str(stack_file), "run", f"no running run {args.run!r} here ({exc})",
                                "give --run RUN_ID of a `simrob run` in progress, or --connect/--scenario") from exc
        scenario = load_scenario(stack["scenario"]).with_overrides(seed=stack["seed"], ticks=stack["ticks"])
        return scenario, stack["endpoint"], Path(stack["credentials"]), stack["run_id"]
    if not (args.connect and args.scenario):
        raise ScenarioError(f"simrob {args.command}", "--run", "say which run to join",
                            "give --run RUN_ID, or --connect ENDPOINT --scenario S [--credentials F]")
    scenario = _scenario(args)
    credentials = Path(args.credentials) if args.credentials else None
    return scenario, args.connect, credentials, args.run_id or default_run_id(scenario)


def cmd_swap(args) -> int:
    """Become the new instance of ROLE in a running run; it takes over at a tick boundary and runs on."""
    import uuid
    from bus.process import run_role

    scenario, endpoint, credentials, run_id = _join_run(args)
    takeover = {"nonce": uuid.uuid4().hex, "at_tick": args.at_tick}
    rust = _rust_impl(scenario, args.role, args.impl)
    if rust:
        from bus.foreign import run_rust_role
        run_rust_role(scenario, args.role, endpoint, run_id, credentials, rust, takeover=takeover,
                      tls=_tls_dir(args))
    steps = run_role(scenario, args.role, endpoint, run_id, credentials, impl=args.impl, takeover=takeover,
                     tls=_tls_dir(args))
    print(json.dumps({"role": args.role, "impl": args.impl, "steps": steps}))
    return EXIT_OK


def cmd_operator(args) -> int:
    """`simrob goal` / `simrob edit`: one director event into a running run, at the next tick boundary."""
    from scenarios.operator import edit_event, goal_event, send_events

    event = goal_event(args.x, args.y) if args.command == "goal" else edit_event(args.action, args)
    scenario, endpoint, credentials, run_id = _join_run(args)
    tick = send_events(scenario, endpoint, run_id, credentials, [event], tls=_tls_dir(args))
    print(json.dumps({"run_id": run_id, "tick": tick, "event": event}))
    return EXIT_OK


def cmd_router(args) -> int:
    import zenoh
    from bus.acl import ROUTER_USER, access_control, router_config
    from bus.keys import RunKeys
    from bus.process import own_password

    scenario = _scenario(args, check=())
    run_id = args.run_id or default_run_id(scenario)
    credentials = Path(args.credentials)
    link = None
    if args.tls:
        from bus.tls import link_config, require_tls_endpoints
        require_tls_endpoints(args.listen, "--listen")
        link = link_config(Path(args.tls), ROUTER_USER, listening=True)
    acl = None if args.no_acl else access_control(RunKeys(run_id), list(scenario.role_names),
                                                  cert_names=link is not None)
    config = router_config(args.listen, credentials, acl, own_password(credentials, ROUTER_USER), link)
    stopping = []  # a SIGTERM while the session opens (it serves before open returns) still ends in order
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(True))
    session = zenoh.open(zenoh.Config.from_json5(config))
    print(f"router for run {run_id} listening on {', '.join(args.listen)}", flush=True)
    try:
        while not stopping:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    session.close()
    return EXIT_OK


def cmd_conductor(args) -> int:
    from bus.process import run_conductor
    scenario = _scenario(args, check=())
    run_id = args.run_id or default_run_id(scenario)
    summary = run_conductor(scenario, args.connect, run_id, Path(args.credentials) if args.credentials else None,
                            record=not args.no_record, missing_timeout_s=args.timeout,
                            state_path=Path(args.state) if args.state else None, tls=_tls_dir(args))
    report = {"fingerprint": summary.fingerprint, "ticks": summary.ticks, "sim_s": summary.sim_s,
              "dropped": summary.dropped, "forged": summary.forged, "pauses": summary.pauses,
              "error": summary.error, "transport": "zenoh", "run_id": run_id, "faults": summary.faults}
    print(json.dumps(report), flush=True)
    if summary.error:
        print(f"error: {summary.error}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def cmd_certs(args) -> int:
    """A new CA and one certificate per user of the scenario's run (router, conductor, recorder, operator,
    every role) in --out."""
    from bus.acl import CONDUCTOR, OPERATOR, ROUTER_USER
    from bus.conductor import RECORDER
    from bus.tls import DEFAULT_ROUTER_HOSTS, Validity, make_certificates
    scenario = _scenario(args)
    if args.days <= 0:
        raise ScenarioError("simrob certs", "--days", f"{args.days:g} is not a validity", "give a number of days > 0")
    users = [*scenario.role_names, CONDUCTOR, OPERATOR, RECORDER, ROUTER_USER]
    hosts = tuple(dict.fromkeys([*DEFAULT_ROUTER_HOSTS, *(args.router_host or [])]))
    made = make_certificates(users, Path(args.out), hosts, Validity.days_from_now(args.days))
    print(json.dumps({"out": args.out, "users": made, "router_hosts": list(hosts), "days": args.days}))
    return EXIT_OK


def cmd_chaos(args) -> int:
    from scenarios.chaos import run_chaos
    scenario = _scenario(args)
    results = run_chaos(scenario, seed=args.fault_seed, only=args.only, keep=Path(args.keep) if args.keep else None)
    roles = list(scenario.role_names)
    rows = [{**vars(r), "problems": r.problems(roles)} for r in results]
    if args.json:
        print(json.dumps(rows))
    else:
        print(f"chaos on {scenario.name} ({scenario.ticks} ticks), each fault at a random tick")
        print(f"  {'fault':<22} {'tick':>5} {'at':>5} {'pause s':>7} {'pauses':>6} {'pid before':>10} {'pid after':>9}  "
              f"{'survived':<9} {'fingerprint equal':<18} {'ticks lost':>10} {'wall s':>7}  events")
        for r, row in zip(results, rows):
            print(f"  {r.fault:<22} {r.tick:>5} {r.injected_tick if r.injected else '-':>5} {r.pause_s:>7.2f} {r.pauses:>6} "
                  f"{r.pid_before or '-':>10} {r.pid_after or '-':>9}  {'yes' if r.survived else 'NO':<9} "
                  f"{'yes' if r.fingerprint_equal else 'NO':<18} {r.ticks_lost:>10} {r.wall_s:>7.1f}  "
                  f"{', '.join(r.events) or '-'}" + "".join(f"\n      NOT PROVEN: {p}" for p in row["problems"]))
    return EXIT_OK if not any(row["problems"] for row in rows) else EXIT_FAILED


def cmd_bench(args) -> int:
    module = importlib.import_module(f"bench.{args.name}")
    return module.main(args.rest)


def cmd_experiment(args) -> int:
    module = importlib.import_module("scenarios.experiments")
    return module.main([args.name, *args.rest])


def _add_scenario_options(p: argparse.ArgumentParser, positional: bool) -> None:
    if positional:
        p.add_argument("scenario", help="a name from `simrob scenarios` or a path to a scenario TOML file")
    else:
        p.add_argument("--scenario", required=True, help="a scenario name or TOML path")
    p.add_argument("--seed", type=int, help="override the scenario's R250 seed")
    p.add_argument("--ticks", type=int, help="override the run length in ticks")
    p.add_argument("--run-id", help="the run's id (default: <scenario>-s<seed>)")


def _add_join_options(p: argparse.ArgumentParser) -> None:
    """How a command finds a running run (see `_join_run`)."""
    p.add_argument("--run", help="the run id of a `simrob run` on this machine (reads runs/<id>/stack.json)")
    p.add_argument("--tls", help="the run's certificate folder (`simrob certs`); with --run: the run's own")
    p.add_argument("--out", default="runs", help="folder of run folders (default: runs)")
    p.add_argument("--connect", help="or: the router's endpoint")
    p.add_argument("--credentials", help="with --connect: the credentials file (the operator's, for goal/edit)")
    p.add_argument("--scenario", help="with --connect: the run's scenario")
    p.add_argument("--seed", type=int)
    p.add_argument("--ticks", type=int)
    p.add_argument("--run-id")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="simrob", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="run a scenario to its end and print a summary")
    _add_scenario_options(p, positional=True)
    p.add_argument("--transport", choices=("zenoh", "inproc"), default="zenoh",
                   help="zenoh: one process per role through a local router (default); inproc: one process")
    p.add_argument("--out", default="runs", help="folder of run folders (default: runs)")
    p.add_argument("--no-record", action="store_true", help="do not write runs/<run_id>/run.mcap")
    p.add_argument("--timeout", type=float, default=30.0, help="seconds a required role may be missing")
    p.add_argument("--view", action="store_true", help="stream the run to a Rerun viewer as it goes")
    p.add_argument("--no-rrd", action="store_true", help="do not save runs/<run_id>/run.rrd after the run")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.add_argument("--tls", help="encrypt and mutually authenticate every link with the certificates in this "
                                 "folder (`simrob certs`)")
    p.add_argument("--impl", action="append", default=[], metavar="ROLE=IMPL",
                   help="run ROLE with another implementation, module:Class or rust:<name> (repeatable)")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("check", help="validate a scenario file")
    p.add_argument("scenario")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("scenarios", help="list the shipped scenarios")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser("node", help="run one role as a process (for compose and other hosts)")
    p.add_argument("role")
    _add_scenario_options(p, positional=False)
    p.add_argument("--connect", required=True, help="the router's endpoint, e.g. tcp/10.0.0.5:7447")
    p.add_argument("--credentials", help="the run's credentials file (user:password lines) or a password file")
    p.add_argument("--impl", help="another implementation module:Class or rust:<name> for this role")
    p.add_argument("--out", default="runs", help="recorder only: the run folder to write run.mcap into")
    p.add_argument("--recorded-impl", action="append", default=[], metavar="ROLE=IMPL",
                   help="recorder only: a role the run's `--impl` gave another implementation (into the metadata)")
    p.add_argument("--tls", help="the run's certificate folder (`simrob certs`); the endpoint is tls/HOST:PORT")
    p.set_defaults(func=cmd_node)

    p = sub.add_parser("swap", help="hot-swap one role of a running run (this process becomes the new one)")
    p.add_argument("role")
    p.add_argument("--impl", help="another implementation module:Class or rust:<name> (default: the scenario's own)")
    p.add_argument("--at-tick", type=int, help="take over just before this tick (default: the next boundary)")
    _add_join_options(p)
    p.set_defaults(func=cmd_swap)

    p = sub.add_parser("goal", help="give a running run's functional layer a goal (after the ones it has)")
    p.add_argument("x", type=float, help="x_m in the map frame")
    p.add_argument("y", type=float, help="y_m in the map frame")
    _add_join_options(p)
    p.set_defaults(func=cmd_operator)

    p = sub.add_parser("edit", help="edit a running run's world at the next tick boundary")
    edits = p.add_subparsers(dest="action", required=True)
    e = edits.add_parser("add-object", help="a box or a cylinder")
    e.add_argument("name")
    e.add_argument("--shape", choices=("box", "cylinder"), default="box")
    e.add_argument("--size", type=float, nargs=3, metavar=("X_M", "Y_M", "Z_M"), default=(0.1, 0.1, 0.2))
    e.add_argument("--radius", type=float, default=0.05, help="cylinder radius_m")
    e.add_argument("--height", type=float, default=0.2, help="cylinder height_m")
    e.add_argument("--pose", type=float, nargs=3, metavar=("X_M", "Y_M", "THETA_RAD"), required=True)
    e = edits.add_parser("move-object", help="an object (a plan wall: by a displacement)")
    e.add_argument("name")
    e.add_argument("--pose", type=float, nargs=3, metavar=("X_M", "Y_M", "THETA_RAD"), required=True)
    e = edits.add_parser("remove-object", help="an object, a plan wall or a mover")
    e.add_argument("name")
    e = edits.add_parser("teleport", help="the robot (the kidnapped robot)")
    e.add_argument("pose", type=float, nargs=3, metavar="POSE", help="x_m y_m theta_rad")
    e = edits.add_parser("set-door", help="open or close a door of the topology")
    e.add_argument("name")
    e.add_argument("state", choices=("open", "closed"))
    for e in edits.choices.values():
        _add_join_options(e)
    p.set_defaults(func=cmd_operator)

    p = sub.add_parser("router", help="a Zenoh router with the run's access control")
    _add_scenario_options(p, positional=False)
    p.add_argument("--listen", action="append", required=True, help="endpoint to listen on, e.g. tcp/0.0.0.0:7447")
    p.add_argument("--credentials", required=True, help="the run's credentials file (user:password lines)")
    p.add_argument("--no-acl", action="store_true", help="authenticate but do not restrict writes (tests only)")
    p.add_argument("--tls", help="the run's certificate folder (`simrob certs`): listen on tls/ endpoints, ask "
                                 "every client for a certificate of the run's CA")
    p.set_defaults(func=cmd_router)

    p = sub.add_parser("conductor", help="the lockstep clock of a distributed run")
    _add_scenario_options(p, positional=False)
    p.add_argument("--connect", required=True)
    p.add_argument("--credentials")
    p.add_argument("--no-record", action="store_true", help="do not wait for a recorder")
    p.add_argument("--timeout", type=float, default=60.0, help="seconds a required role may be missing")
    p.add_argument("--state", help="save the clock's state here at every tick; a conductor restarted on the "
                                   "same file resumes the run")
    p.add_argument("--tls", help="the run's certificate folder (`simrob certs`); the endpoint is tls/HOST:PORT")
    p.set_defaults(func=cmd_conductor)

    p = sub.add_parser("certs", help="a per-run CA and one TLS certificate per user (for --tls)")
    p.add_argument("--scenario", default="trinity", help="a scenario name or TOML path (default trinity)")
    p.add_argument("--seed", type=int)
    p.add_argument("--ticks", type=int)
    p.add_argument("--out", required=True, help="the folder to write ca.pem, <user>.pem and <user>.key into")
    p.add_argument("--router-host", action="append", help="a name or address clients reach the router by "
                                                          "(repeatable; localhost and 127.0.0.1 always)")
    p.add_argument("--days", type=float, default=30.0, help="validity in days (default 30)")
    p.set_defaults(func=cmd_certs)

    from recorder import cli_support
    p = cli_support.add_replay_arguments(sub.add_parser("replay", help="re-run a recording; live roles are "
                                                                      "compared with what was recorded"))
    p.set_defaults(func=cli_support.run_replay)
    p = cli_support.add_inspect_arguments(sub.add_parser("inspect", help="what a recording holds"))
    p.set_defaults(func=cli_support.run_inspect)
    p = cli_support.add_view_arguments(sub.add_parser("view", help="open a recording in the Rerun viewer"))
    p.set_defaults(func=cli_support.run_view)
    from scenarios import report
    report.add_arguments(sub.add_parser("report", help="a one-page HTML summary of a recorded run (with PNGs)"))

    p = sub.add_parser("chaos", help="kill, freeze and restart every part of a local run; a table of outcomes")
    p.add_argument("scenario", nargs="?", default="counters")
    p.add_argument("--seed", type=int)
    p.add_argument("--ticks", type=int, default=600)
    p.add_argument("--fault-seed", type=int, default=1, help="seed of the faults' timing")
    p.add_argument("--only", nargs="*", help="run only the faults whose text contains one of these words")
    p.add_argument("--keep", help="leave every case's run folder (logs, recording) in this folder")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_chaos)

    p = sub.add_parser("soak", help="hours of robot time over Zenoh: memory, descriptors, recording size, "
                                    "ticks/s; fails on a leak or a slow-down")
    p.add_argument("scenario", nargs="?", default="trinity")
    p.add_argument("--seed", type=int)
    p.add_argument("--sim-hours", type=float, default=1.0, help="robot time to run (default 1 h)")
    p.add_argument("--out", default="runs", help="folder of run folders (default: runs)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--png", help="draw the samples into this PNG")
    p.set_defaults(func=lambda args: importlib.import_module("scenarios.soak").main(args))

    p = sub.add_parser("bench", help="benchmarks: " + ", ".join(BENCHES))
    p.add_argument("name", choices=BENCHES)
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("experiment", help="the thesis's experiments, beside its tables")
    p.add_argument("name")
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_experiment)
    return parser


def _terminated(*_args) -> None:
    """SIGTERM (docker stop, a launcher): leave at once, through the same clean-up as Ctrl-C."""
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    import faulthandler
    import logging
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s: %(message)s", stream=sys.stderr)
    faulthandler.register(signal.SIGUSR1)  # `kill -USR1 PID` prints where every thread of a process is
    signal.signal(signal.SIGTERM, _terminated)
    try:
        return args.func(args)
    except ScenarioError as exc:
        print(f"{ERROR_PREFIX}{exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (SimulationError, ConnectionError) as exc:
        print(f"simrob: run failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("simrob: stopped", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
