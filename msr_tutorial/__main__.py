"""Command line: `python -m msr_tutorial train ...` (see `--help`); `doctor` checks the machine first.

Every `Config` field is a flag, with its docstring as the help text. Bad arguments, damaged
files and a full disk print a one-line message and exit with status 2; Ctrl-C (exit 130) and
SIGTERM (exit 143) print a line that fits the command (what was kept, how to go on).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import errno
import json
import shlex
import signal
import sys
from pathlib import Path

from .config import PRESETS, Config, field_docs
from .envs import ENV_IDS
from .runs import train


def parse_seeds(text: str) -> tuple[int, ...]:
    """'0-9' → 0..9; '0,3,5-7' → 0, 3, 5, 6, 7."""
    seeds = []
    try:
        for part in text.split(","):
            lo, _, hi = part.partition("-")
            lo, hi = int(lo), int(hi or lo)
            if hi < lo:
                raise argparse.ArgumentTypeError(f"seeds {text!r}: the range {part!r} is empty ({lo} > {hi}); write "
                                                 f"the lower seed first, e.g. '{hi}-{lo}'")
            seeds.extend(range(lo, hi + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds must look like '0-9' or '0,2,5', got {text!r}") from None
    return tuple(seeds)


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from None


def _ints(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers separated by commas, got {text!r}") from None


def _optional_float(text: str):
    return None if text.lower() == "none" else float(text)


def _json_dict(text: str) -> dict:
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        value = None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object such as '{{\"max_steps\": 50}}', got {text!r}")
    return value


_PARSERS = {"seeds": parse_seeds, "eta": _floats, "hidden": _ints, "max_grad_norm": _optional_float,
            "env_kwargs": _json_dict}


def add_config_flags(parser: argparse.ArgumentParser) -> None:
    """One flag per `Config` field; unset flags stay unset so the env's preset applies."""
    docs = field_docs()
    defaults = Config()
    for f in dataclasses.fields(Config):
        flag = "--" + f.name.replace("_", "-")
        default = getattr(defaults, f.name)
        help_text = f"{docs.get(f.name, '')} (default: {default})".replace("%", "%%")
        if f.type in (bool, "bool"):
            parser.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction,
                                default=argparse.SUPPRESS, help=help_text)
        else:
            kind = _PARSERS.get(f.name) or {"int": int, "float": float, "str": str}[str(f.type)]
            parser.add_argument(flag, dest=f.name, type=kind, default=argparse.SUPPRESS, help=help_text,
                                metavar=f.name.upper())


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m msr_tutorial",
                                     description="MSR (magnify saltatory reward) with the DQN family.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("train", help="train a batch of agents and write their record table",
                       description="Train every seed x MSR setting in one lockstep batch. "
                                   f"Env presets: {sorted(PRESETS)}.")
    add_config_flags(p)
    p.add_argument("--out", required=True, help="output folder: config.json, records.csv, checkpoint.pt")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--record", metavar="FILE.rrd",
                   help="write a rerun recording: training scalars and greedy rollouts (env maze, uav or lunar)")
    p.add_argument("--record-every", type=int, default=100, metavar="K",
                   help="episodes between recorded greedy rollouts (default: 100)")
    p.add_argument("--frame-every", type=int, default=4, metavar="K",
                   help="with --record on lunar: log every K-th rendered frame, plus the first and last (default: 4)")
    p.add_argument("--save-model", nargs="?", const="", metavar="DIR",
                   help="save each agent's final Q-network, one small file each, to DIR (default: OUT/models)")

    r = sub.add_parser("record", help="record greedy rollouts of a saved model into a .rrd file",
                       description="Record greedy (ε = 0) rollouts of a model saved by `train --save-model`, "
                                   "in its env's scene (maze, uav or lunar).")
    r.add_argument("--env", default=None, help="environment, checked against the model's (default: the model's)")
    r.add_argument("--model", required=True, help="a model file saved by train --save-model")
    r.add_argument("--episodes", type=int, default=5,
                   help="rollouts to record (default: 5); rollout k resets its env with seed SEED + k (uav, "
                        "lunar: another start each; from the maze's fixed start cell a greedy policy repeats one "
                        "episode)")
    r.add_argument("--seed", type=int, default=0, help="seed of the first rollout's env (default: 0)")
    r.add_argument("--frame-every", type=int, default=4, metavar="K",
                   help="lunar: log every K-th rendered frame, plus the first and last (default: 4)")
    r.add_argument("--out", required=True, metavar="FILE.rrd", help="the recording to write")

    st = sub.add_parser("study", help="run (or resume) one of the paper's experiments, part by part",
                        description="Run a named study: each part is a resumable training batch in OUT/<part>/.")
    st.add_argument("name", help="the study: maze (Fig. 6: DQN without MSR and with η = 0.5-8, 10 seeds), uav "
                                 "(Table 1: DQN, Double, Dueling, each ± MSR η=2, 10 seeds, and the terminal-scaling "
                                 "ablation) lunar (Fig. 8-9: DQN, MSR η = 5 and 1 on 10 seeds; η = 2, 10 on 5), "
                                 "confirm (the preregistered confirmation, data/confirm/PREREGISTRATION.md), "
                                 "mechanism or uav_eta (data/mechanism/PLAN.md)")
    st.add_argument("--out", default=None, help="output folder (default: data/<name>_study)")
    st.add_argument("--parts", default=None, help="comma-separated parts to run (default: all), e.g. dqn,double")
    st.add_argument("--schedule", default=None,
                    help="uav: the ε schedule, short (ε over 30000 steps, the default) or long (the paper's "
                         "E_c range for plain DQN); results go to OUT/<schedule>/<part>/")
    st.add_argument("--seeds", type=parse_seeds, default=None,
                    help="override every part's seeds, e.g. 0-1 for a small version or 5-9 for one chunk")
    st.add_argument("--episodes", type=int, default=None, help="override every part's episodes per agent")
    st.add_argument("--checkpoint-every", type=int, default=None, metavar="STEPS",
                    help="override every part's checkpoint interval in global steps (results do not change)")
    st.add_argument("--engine", choices=("local", "ray"), default="local",
                    help="local: the parts on this machine, up to --jobs at once (the default); ray: each part split "
                         "into chunks of seeds, one Ray task each, merged into the same files (see README, 'Scaling "
                         "out')")
    st.add_argument("--jobs", type=int, default=None, metavar="N",
                    help="with --engine local: parts (or chunks) trained at once, each in its own process; the same "
                         "files as one after another (default: this machine's cores, fewer where memory is short; "
                         "1: one after another in this process)")
    st.add_argument("--chunk-seeds", type=int, default=None, metavar="K",
                    help="split each part into chunks of K seeds, trained side by side and merged into the part's "
                         "files (for a study with fewer parts than cores, e.g. lunar); with --engine ray the default "
                         "is one chunk per CPU of the cluster")
    st.add_argument("--address", default=None, metavar="auto|HOST:PORT",
                    help="with --engine ray: join a running Ray cluster (default: a local one, stopped at the end)")
    st.add_argument("--merge-chunks", default=None, metavar="ROOT[,ROOT...]",
                    help="instead of training: assemble the one part named by --parts from finished runs of chunks "
                         "of its seeds (each the --out of this study with --parts PART --seeds ...) into OUT")
    st.add_argument("--eval-episodes", type=int, default=100,
                    help="greedy (ε = 0) evaluation episodes per trained agent, written to "
                         "OUT/<part>/greedy_eval.csv.gz (default: 100; 0: none)")
    st.add_argument("--no-progress", action="store_true", help="no progress bar")

    eb = sub.add_parser("epsilon-bound", help="the UAV study's final agents at fixed ε (notebook 04a's ε bound)",
                        description="Run the final plain-DQN and Dueling DQN agents of a UAV study (both ε "
                                    "schedules) ε-greedy at fixed ε on the same fresh episodes; writes "
                                    "STUDY/epsilon_bound.csv and, beside it, epsilon_bound.json (the command and "
                                    "the kernels it ran with).")
    eb.add_argument("--study", default="data/uav_study", help="the study's folder (default: data/uav_study)")
    eb.add_argument("--seeds", type=parse_seeds, default=tuple(range(10)), help="seeds (default: 0-9)")
    eb.add_argument("--episodes", type=int, default=100, help="episodes per agent and ε (default: 100)")

    v = sub.add_parser("replay", help="open a recording in the rerun viewer")
    v.add_argument("file", metavar="FILE.rrd", help="a recording (.rrd)")
    v.add_argument("--web", action="store_true", help="serve the web viewer instead of the desktop one")
    v.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                   help="with --web: the address the viewer's servers listen on (default: 127.0.0.1, this machine "
                        "only; 0.0.0.0 lets anyone on the network connect)")
    v.add_argument("--port", type=int, default=None, metavar="PORT",
                   help="with --web: the web viewer's port, the one in the printed address (default: 9090, or "
                        "the next free one)")
    v.add_argument("--grpc-port", type=int, default=None, metavar="PORT",
                   help="with --web: the port the recording streams from to the page (default: 9876, or the "
                        "next free one)")

    a = sub.add_parser("accept", help="add the table digests to completed runs made before digests were kept",
                       description="A completed run's config.json holds the SHA-256 of its tables, checked before "
                                   "it is resumed or merged; a run without them (made by an earlier version, or "
                                   "config.json edited) is refused. `accept` adds them for tables you vouch for "
                                   "(that a value in them was not changed cannot be told), and says so in "
                                   "config.json.")
    a.add_argument("folders", nargs="+", metavar="RUN", help="a run's folder (its --out), or several")

    sub.add_parser("doctor", help="pre-flight checklist: Python and package versions, the Jupyter kernel, data/, "
                                  "the viewer's offline assets, the widgets' front end",
                   description="Check this machine for the notebooks: one line per check (ok or FAIL, with how to "
                               "fix it); exit status 1 if any fails.")
    return parser


def _train(args: dict, argv) -> int:
    out, resume, quiet = args.pop("out"), args.pop("resume"), args.pop("no_progress")
    record, every, save_model = args.pop("record"), args.pop("record_every"), args.pop("save_model")
    frame_every = args.pop("frame_every")
    config = Config.for_env(args.pop("env", "maze"), **args)
    callbacks, recorder = [], None
    if record:
        from .record import Recorder
        from .scenes import check_scene_env
        check_scene_env(config.env)  # before any training: no scene, no recording
        recorder = Recorder(record, every=every, frame_every=frame_every)
        callbacks.append(recorder)
    if not out.strip():
        raise ValueError("--out must name a folder, got an empty path (use . for the current folder)")
    model_dir = None if save_model is None else (save_model or f"{out}/models")
    saved_before = set() if model_dir is None else _model_files(model_dir, config)
    from .locks import exclusive

    # the recording's lock before any training (its file is opened at the end of the first episode)
    with exclusive(record, "the recording (--record)") if record else contextlib.nullcontext():
        try:
            table = train(config, out, resume=resume, progress=not quiet, callbacks=callbacks, model_dir=model_dir,
                          command="python -m msr_tutorial " + shlex.join(argv))
        except BaseException:
            if recorder is not None:
                recorder.discard()
            raise
        path = recorder.close(table, config) if recorder is not None else None
    print(f"wrote {len(table['agent'])} rows for {len(set(table['agent']))} agents to {out}/records.csv")
    if model_dir is not None:
        saved = _model_files(model_dir, config)
        if len(saved) < len(config.agents()):  # cannot happen (train saves them or raises): say so if it does
            raise ValueError(f"only {len(saved)} of {len(config.agents())} models are in {model_dir}/")
        print(f"saved {len(saved)} models to {model_dir}/" if saved != saved_before
              else f"the run was already complete: its models are in {model_dir}/")
    if recorder is not None:
        print(f"wrote {path}" if path else "the run was already complete: no recording written")
    return 0


def _model_files(model_dir, config) -> set:
    """The model files of `config`'s agents in `model_dir` with their modification times."""

    found = set()
    for s in config.agents():
        p = Path(model_dir) / f"{s['agent']}.pt"
        if p.is_file():
            found.add((p.name, p.stat().st_mtime_ns))
    return found


def _record(args: dict) -> int:
    from .checkpoints import load_model
    from .record import record_model

    _, _, config = load_model(args["model"])
    env = args["env"]
    if env is not None and config.env != env and ENV_IDS.get(env) != config.env:
        raise ValueError(f"env {env!r} does not match the model's env {config.env!r}")
    print(f"wrote {record_model(args['model'], args['out'], args['episodes'], args['seed'], args['frame_every'])}")
    return 0


WEB_VIEWER_PORT, GRPC_PORT = 9090, 9876
"""The ports `replay --web` prefers (rerun's defaults); taken, it picks the next free ones (`viewer.pick_ports`)
and prints the address it serves."""

WEB_VIEWER_OPTIONS = "&hide_welcome_screen&persist=0"
"""Query options of rerun's web viewer page: no welcome screen (it fetches rerun's examples list from the
web) and no state kept from an earlier visit, so the file's own layout (blueprint) shows every time. The
page still asks the web for a font, rerun's latest release and rerun's usage statistics: rerun 0.41's page
has no option against these; blocked, they change nothing."""


def _viewer_host(bind: str) -> str:
    return "localhost" if bind in ("0.0.0.0", "::") else bind


def web_viewer_url(bind: str, port: int = WEB_VIEWER_PORT, grpc_port: int = GRPC_PORT) -> str:
    """The address of `replay --web`'s viewer, with the recording's stream and `WEB_VIEWER_OPTIONS`."""
    from urllib.parse import quote

    host = _viewer_host(bind)
    stream = quote(f"rerun+http://{host}:{grpc_port}/proxy", safe="")
    return f"http://{host}:{port}/?url={stream}{WEB_VIEWER_OPTIONS}"


def rerun_binary() -> str:
    """The viewer program of the rerun-sdk wheel. Run directly, not through `python -m rerun`: that is a
    wrapper process, and terminating it would leave the viewer (and its servers) running."""
    import rerun_cli

    here = Path(rerun_cli.__file__).parent
    bundled = here / "Rerun.app" / "Contents" / "MacOS" / "Rerun"
    if sys.platform == "darwin" and bundled.exists():
        return str(bundled)
    return str(here / ("rerun.exe" if sys.platform.startswith("win") else "rerun"))


def _replay(args: dict) -> int:
    import os
    import subprocess

    from .record import check_recording_file

    path = Path(args["file"])
    check_recording_file(path, complete=True)
    env = {**os.environ, "RUST_LOG": os.environ.get("RUST_LOG", "warn")}  # no INFO lines, only problems
    if args["web"]:
        from .viewer import launch, pick_ports, wait_serving

        ports = pick_ports(args["bind"], args["port"], args["grpc_port"], (WEB_VIEWER_PORT, GRPC_PORT))
        cmd = [rerun_binary(), "--web-viewer-port", str(ports[0]), "--port", str(ports[1]),
               "--serve-web", "--bind", args["bind"], str(path)]
        viewer, stderr = launch(cmd, env)
    elif args["port"] is not None or args["grpc_port"] is not None:
        raise ValueError("--port and --grpc-port go with --web (the desktop viewer serves no page)")
    else:
        viewer = subprocess.Popen([rerun_binary(), str(path)], env=env)
    try:
        if args["web"]:  # the address only once this process serves it
            wait_serving(viewer, stderr, _viewer_host(args["bind"]), ports)
            print(f"rerun's web viewer: {web_viewer_url(args['bind'], *ports)}  (Ctrl-C stops it)", flush=True)
        return viewer.wait()
    finally:  # Ctrl-C or SIGTERM here: close the viewer too, so no server is left listening
        if viewer.poll() is None:
            viewer.terminate()
            try:
                viewer.wait(timeout=10)
            except subprocess.TimeoutExpired:
                viewer.kill()


INTERRUPTED = {
    "train": "continue with the same command plus --resume",
    "study": "run the same command again: finished parts (and chunks) are kept, an interrupted one resumes from its "
             "last checkpoint",
    "record": "no recording was written; run the same command again",
    "replay": "the viewer was closed",
    "doctor": "run it again to see every check",
    "epsilon-bound": "nothing was written; run the same command again",
    "accept": "run it again: a folder's config.json is either as it was or has its digests",
}
"""What an interrupted command tells its user, per command."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that every cleanup (temporary files, partial recordings) runs."""


def _epsilon_bound(args: dict, argv) -> int:
    from .analysis import epsilon_bound, write_epsilon_bound
    from .kernels import in_force
    from .records import atomic_write_bytes

    study = Path(args["study"])
    if not study.is_dir():
        raise FileNotFoundError(f"--study: no folder {study} (a UAV study's --out, e.g. data/uav_study)")
    table = epsilon_bound(study, seeds=args["seeds"], episodes=args["episodes"])
    write_epsilon_bound(study / "epsilon_bound.csv", table)
    about = {"command": "python -m msr_tutorial " + shlex.join(argv), "kernels": in_force()}
    atomic_write_bytes(study / "epsilon_bound.json", (json.dumps(about, indent=1) + "\n").encode())
    print(f"{study / 'epsilon_bound.csv'}: {len(table)} rows ({table['agent'].nunique()} agents x "
          f"{table['epsilon'].nunique()} ε x 2 schedules)")
    return 0


def _on_sigterm(signum, frame):
    raise Terminated()


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    args = vars(parser.parse_args(argv))
    command = args.pop("command")
    old_handler = None
    with contextlib.suppress(ValueError):  # not the main thread: leave the handler alone
        old_handler = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return _run(parser, command, args, argv)
    finally:
        if old_handler is not None:  # main() may run inside another program (tests, a notebook)
            signal.signal(signal.SIGTERM, old_handler)


def _run(parser, command: str, args: dict, argv) -> int:
    """`command` with its `args`; every error a user can meet as one line and an exit status."""
    try:
        if command == "train":
            return _train(args, argv)
        if command == "record":
            return _record(args)
        if command == "doctor":
            from .doctor import report
            return report()
        if command == "accept":
            from .runs import accept_run
            for folder in args["folders"]:
                sha = accept_run(folder)
                print(f"{folder}: accepted " + ", ".join(f"{n} (sha256 {d[:12]}...)" for n, d in sha.items()))
            return 0
        if command == "epsilon-bound":
            return _epsilon_bound(args, argv)
        if command == "study":
            if args["out"] is not None and not args["out"].strip():
                raise ValueError("--out must name a folder, got an empty path (leave it out for the default)")
            out = args["out"] or f"data/{args['name']}_study"
            parts = args["parts"].split(",") if args["parts"] else None
            if args["merge_chunks"] is not None:
                from .study import merge_study_chunks
                if not parts or len(parts) != 1:
                    raise ValueError("--merge-chunks needs the one part to assemble: --parts PART")
                where = merge_study_chunks(args["name"], out, parts[0], args["merge_chunks"].split(","),
                                           args["schedule"], command="python -m msr_tutorial " + shlex.join(argv),
                                           seeds=args["seeds"], episodes=args["episodes"])
                print(f"{parts[0]}: merged {args['merge_chunks']} into {where}/")
                return 0
            common = dict(progress=not args["no_progress"], command="python -m msr_tutorial " + shlex.join(argv),
                          eval_episodes=args["eval_episodes"], schedule=args["schedule"], seeds=args["seeds"],
                          episodes=args["episodes"], checkpoint_every=args["checkpoint_every"])
            if args["engine"] == "ray":
                if args["jobs"] is not None:
                    raise ValueError("--jobs goes with --engine local (Ray places one task per CPU itself)")
                from .cluster import run_study_ray
                tables = run_study_ray(args["name"], out, parts, chunk_seeds=args["chunk_seeds"],
                                       address=args["address"], **common)
            else:
                if args["address"] is not None:
                    raise ValueError("--address goes with --engine ray (a local study needs no cluster)")
                from .jobs import run_study_jobs
                tables = run_study_jobs(args["name"], out, parts, jobs=args["jobs"], chunk_seeds=args["chunk_seeds"],
                                        **common)
            from .study import SCHEDULES
            if args["name"] in SCHEDULES:
                out = f"{out}/{args['schedule'] or next(iter(SCHEDULES[args['name']]))}"
            for part, table in tables.items():
                print(f"{part}: {len(table['agent'])} rows for {len(set(table['agent']))} agents in {out}/{part}/")
            return 0
        return _replay(args)
    except (ValueError, FileNotFoundError) as e:
        parser.exit(2, f"{parser.prog}: error: {e}\n")
    except OSError as e:  # a full disk or quota, a read-only folder, a file without permissions
        where = f" {e.filename}" if e.filename else ""
        kept = command == "train" and args.get("out") and (Path(args["out"]) / "checkpoint.pt").is_file()
        after = {"train": " plus --resume" + (" (its last checkpoint is kept)" if kept else ""),
                 "study": " (finished parts are kept)"}.get(command, "")
        if e.errno in (errno.ENOSPC, errno.EDQUOT) or e.errno == errno.EIO:
            fix, what = "free space (or choose another --out)", f"cannot write{where}"
        else:
            fix, what = "check the path and its permissions", f"cannot use{where}"
        parser.exit(2, f"{parser.prog}: error: {what}: {e.strerror or e}; {fix} and run the same command "
                       f"again{after}\n")
    except Terminated:
        parser.exit(143, f"\nterminated (SIGTERM); {INTERRUPTED[command]}\n")
    except KeyboardInterrupt:
        parser.exit(130, f"\ninterrupted; {INTERRUPTED[command]}\n")


if __name__ == "__main__":
    sys.exit(main())
