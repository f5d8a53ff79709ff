"""``ppo-eval``: evaluate a trained run (or the random policy) on seeded episodes, beside the
random policy on the same episodes; optionally record a video.

    ppo-eval RUN_DIR [checkpoint=best|last|FILE] [episodes=100] [deterministic=true|false] [seed=0]
             [video=true] [video.episodes=2] [video.fps=30] [env.KEY=VALUE ...]
    ppo-eval policy=random env=simple_spread [episodes=100] [out=DIR]
    ppo-eval RUN_DIR opponent=reference   (a turn-based game: also against a snapshot)

Reads the run through :mod:`ppo_cli.runs`; writes ``evals/<name>.json`` (and ``videos/``) in
the run dir, never over an earlier evaluation's files.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ppo_cli.errors import ConfigError

USAGE = ("usage: ppo-eval RUN_DIR [checkpoint=best|last|FILE] [episodes=100] "
         "[deterministic=true|false] [seed=0] [video=true] [video.episodes=2] [video.fps=30] "
         "[opponent=reference|FILE] "
         "[env.KEY=VALUE ...] | ppo-eval policy=random env=PRESET [...] [out=DIR]")


# the keys whose default is null but whose value is true or false: converted as booleans
BOOL_OR_NONE = {"deterministic": True}


@dataclass
class EvalArgs:
    run_dir: str | None = None
    # best, last, or a checkpoint file
    checkpoint: str = "best"
    episodes: int = 100
    # greedy actions (argmax / mean); false samples from the policy; null: as the run's own
    # evaluations did (its eval.deterministic: true unless the run set it, as
    # configs/tuned/mappo_pistonball.yaml does), true for policy=random without a run
    deterministic: bool | None = None
    # episode j is reset with seed + j (the trained and the random policy see the same ones)
    seed: int = 0
    # "trained" (the run's agents) or "random" (no run needed)
    policy: str = "trained"
    video: bool = False
    video_episodes: int = 2
    video_fps: int = 30
    # the folder that gets evals/ and videos/ (default: the run dir; for policy=random
    # outputs/eval/<time>_<env>_random)
    out: str | None = None
    # an env preset (configs/env) to evaluate on instead of the run's env
    env: str | None = None
    # a turn-based game: also play this many games at each seat against a snapshot
    # (reference: the run's checkpoints/reference.pt; or best, last, a checkpoint file), its
    # moves sampled; against the random legal policy they are always played
    opponent: str | None = None
    env_overrides: list[str] = field(default_factory=list)


def parse(argv: list[str]) -> EvalArgs:
    """``RUN_DIR`` and ``key=value`` arguments -> :class:`EvalArgs` (ConfigError naming the
    key for an unknown key or a bad value)."""
    args = EvalArgs()
    keys = {f.name.replace("video_", "video."): f for f in dataclasses.fields(EvalArgs)
            if f.name not in ("run_dir", "env_overrides")}
    for arg in argv:
        if arg in ("-h", "--help"):
            print(USAGE)
            raise SystemExit(0)
        if "=" not in arg:
            if args.run_dir is not None:
                raise ConfigError(f"{arg!r}: one run dir only (already {args.run_dir!r})")
            args.run_dir = arg
            continue
        key, value = arg.split("=", 1)
        if key.startswith("env."):
            args.env_overrides.append(arg)
            continue
        if key not in keys:
            near = difflib.get_close_matches(key, list(keys), n=1)
            hint = f"; did you mean {near[0]}?" if near else ""
            raise ConfigError(f"{key}: unknown key{hint} ({USAGE})")
        f = keys[key]
        setattr(args, f.name, _convert(key, value, BOOL_OR_NONE.get(f.name, f.default)))
    if args.policy not in ("trained", "random"):
        raise ConfigError(f"policy={args.policy!r}: must be trained or random")
    for key in ("episodes", "video_episodes", "video_fps"):
        if getattr(args, key) < 1:
            raise ConfigError(f"{key.replace('_', '.')}={getattr(args, key)}: must be positive")
    from ppo_cli.config import check_seed

    check_seed("seed", args.seed)
    if args.policy == "trained" and args.run_dir is None:
        raise ConfigError(f"a run dir is required with policy=trained ({USAGE})")
    return args


def _convert(key: str, value: str, default: Any) -> Any:
    if isinstance(default, bool):
        if value.lower() in ("true", "false"):
            return value.lower() == "true"
        raise ConfigError(f"{key}={value!r}: expected true or false")
    if isinstance(default, int):
        try:
            return int(float(value)) if float(value).is_integer() else int(value)
        except ValueError:
            raise ConfigError(f"{key}={value!r}: expected an integer") from None
    return None if value == "null" else value


def env_config(base: dict[str, Any] | None, preset: str | None, overrides: list[str]) -> Any:
    """The env to evaluate on: the run's env (``base``), or a preset, with ``env.*``
    overrides; checked against the schema."""
    from omegaconf import DictConfig, OmegaConf

    from ppo_cli import cli
    from ppo_cli.config import from_omegaconf

    if base is None or preset is not None:
        cli.register_schema()
        composed = cli._compose([f"env={preset or 'cartpole'}"])
        cfg = OmegaConf.create(OmegaConf.to_container(composed))
        if base is not None:  # the preset's env in place of the run's, not merged into it
            env = cfg.env
            cfg = OmegaConf.create(base)
            # with the run's number of training copies, which its batch was checked with
            # (an evaluation steps eval.num_envs copies)
            env.num_envs = cfg.env.num_envs
            cfg.env = env
    else:
        cfg = OmegaConf.create(base)
    if overrides:
        cfg = OmegaConf.merge(cfg, OmegaConf.from_dotlist(overrides))
    assert isinstance(cfg, DictConfig)
    return from_omegaconf(cfg)


def exclusive_path(folder: Path, stem: str, suffix: str) -> Path:
    """``folder/stem.suffix``, or ``stem_2.suffix``, ... : a name no earlier file has, created
    empty here so that two evaluations at once do not take the same one."""
    folder.mkdir(parents=True, exist_ok=True)
    for n in range(1, 10_000):
        path = folder / (f"{stem}{suffix}" if n == 1 else f"{stem}_{n}{suffix}")
        try:
            os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            continue
        return path
    raise ConfigError(f"{folder}: too many evaluations named {stem}")


def table(rows: dict[str, dict[str, float]]) -> list[str]:
    lines = [f"  {'':<28}{'mean':>10}{'std':>10}{'min':>10}{'max':>10}"]
    for name, s in rows.items():
        lines.append(f"  {name:<28}{s['mean']:>10.2f}{s['std']:>10.2f}{s['min']:>10.2f}"
                     f"{s['max']:>10.2f}")
    return lines


def run(args: EvalArgs) -> dict[str, Any]:
    from ppo_cli import runs

    stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
    ckpt_path: Path | None = None
    data: dict[str, Any] | None = None
    if args.run_dir is not None:
        run_dir = Path(args.run_dir).expanduser().resolve()
        ckpt_path = runs.checkpoint_path(run_dir, args.checkpoint)
        data = runs.load_checkpoint(ckpt_path)
        from ppo_cli.config import saved_config

        own = data["config"]
        if args.checkpoint not in runs.CHECKPOINTS and (run_dir / "checkpoints").is_dir():
            # another file: evaluated on this run's env, which its agents must fit
            own = runs.load_checkpoint(runs.checkpoint_path(run_dir, "last"))["config"]
        own = saved_config(own)
        cfg = env_config(own, args.env, args.env_overrides)
        dest = Path(args.out).expanduser().resolve() if args.out else run_dir
    else:
        cfg = env_config(None, args.env, args.env_overrides)
        dest = (Path(args.out).expanduser() if args.out else
                Path("outputs") / "eval" / f"{stamp}_{cfg.env.name}_random").resolve()
    from ppo_cli.interrupts import Interrupts
    from ppo_cli.locks import RunLock

    with contextlib.ExitStack() as stack:
        if (dest / "checkpoints").is_dir():  # a run dir: not while it trains
            stack.enter_context(RunLock(dest, "ppo-eval"))
        stops = stack.enter_context(Interrupts(prog="ppo-eval"))
        return evaluate_into(args, cfg, data, ckpt_path, dest, stamp, stops)


def evaluate_into(args: EvalArgs, cfg: Any, data: dict[str, Any] | None,
                  ckpt_path: Path | None, dest: Path, stamp: str, stops: Any
                  ) -> dict[str, Any]:
    """The evaluation, its video and its JSON report in ``dest``; a stop on a signal
    (``stops``) raises before the report is written (or, during the video, takes the report
    back), so nothing partial is left; a video that cannot be made leaves the report."""
    from ppo_cli import runs
    from ppo_cli.config import is_turn_based
    from ppo_cli.evaluate import random_policy
    from ppo_cli.games import GameEvaluator, make_evaluator, matches
    from ppo_cli.groups import make_groups

    env_cfg = cfg.env
    # the run's own evaluation mode unless deterministic= says (the preset's without a run)
    deterministic = cfg.eval.deterministic if args.deterministic is None else args.deterministic
    if args.opponent is not None and not is_turn_based(env_cfg):
        raise ConfigError(f"opponent={args.opponent}: for turn-based games (env.family=aec) "
                          f"only, not env.family={env_cfg.family}")
    ev = make_evaluator(env_cfg, min(10, args.episodes), max_steps=cfg.eval.max_episode_steps)
    games: dict[str, Any] | None = None
    ev.check = stops.check
    try:
        agents, spaces = list(ev.agents), [ev.action_spaces[a] for a in ev.agents]
        trained = (runs.load_agents(data, env_cfg)
                   if data is not None and args.policy == "trained" else None)
        if trained is None:
            ckpt_path = None  # policy=random on a run's env
            groups = make_groups(ev.agents, ev.observation_spaces, ev.action_spaces,
                                 cfg.algo.parameter_sharing, cfg.algo.groups)
            policy = random_policy(spaces, args.seed)
        else:
            groups, policy = trained.groups, trained.policy(deterministic)
        result = ev(policy, args.episodes, args.seed)
        baseline = ev(random_policy(spaces, args.seed), args.episodes, args.seed)
        if isinstance(ev, GameEvaluator):
            games = {"vs_random": matches(ev, policy, None, args.episodes, args.seed)}
            if args.opponent is not None:
                where = Path(args.run_dir).expanduser() if args.run_dir else Path(".")
                opp_path = runs.checkpoint_path(where, args.opponent)
                opp_data = runs.load_checkpoint(opp_path)
                opponent = runs.load_agents(opp_data, env_cfg).policy(False)
                games["vs_snapshot"] = {
                    **matches(ev, policy, opponent, args.episodes, args.seed),
                    "checkpoint": str(opp_path), "step": opp_data["global_step"]}
    finally:
        ev.close()

    name = "random" if trained is None else (
        f"{ckpt_path.stem if ckpt_path else 'ckpt'}_"
        f"{'greedy' if deterministic else 'sampled'}")
    report: dict[str, Any] = {
        "run_dir": str(Path(args.run_dir).expanduser().resolve()) if args.run_dir else None,
        "checkpoint": str(ckpt_path) if ckpt_path else None,
        "iteration": data["iteration"] if data else None,
        "global_step": data["global_step"] if data else None,
        "policy": args.policy,
        "env": env_cfg.id,
        "env_preset": env_cfg.name,
        "env_kwargs": dict(env_cfg.kwargs),
        "agents": agents,
        "episodes": args.episodes,
        "seed": args.seed,
        "deterministic": deterministic,
        "result": result.summary(groups),
        "random_policy": baseline.summary(groups),
        # a turn-based game: win / draw / loss rates at each seat (ppo_cli.games.matches)
        "games": games,
        "video": None,
    }
    video = (lambda: record_video(policy, env_cfg, args, dest, name, stamp, stops,
                                  cfg.eval.max_episode_steps)) if args.video else None
    return write_report(report, dest / "evals", f"{name}_{stamp}", video, stops)


def write_report(report: dict[str, Any], folder: Path, stem: str,
                 video: Callable[[], Path] | None, stops: Any) -> dict[str, Any]:
    """``report`` as ``folder/<stem>.json`` (a name no earlier report has), written before
    the ``video`` is made, which an env that cannot render would otherwise take with it (its
    one line then says where the report is); a stop asked during the video takes both, so
    nothing partial is left. Returns the report with its ``json`` path and ``video``."""
    from ppo_cli.files import write_json
    from ppo_cli.interrupts import Interrupted

    stops.check()
    path = exclusive_path(folder, stem, ".json")
    write_json(path, report)
    if video is not None:
        try:
            report["video"] = str(video())
        except Interrupted:
            path.unlink(missing_ok=True)
            raise
        except Exception as e:
            what = str(e) if isinstance(e, ConfigError) else f"{type(e).__name__}: {e}"
            raise ConfigError(f"{what.splitlines()[0]} (the evaluation, without its video: "
                              f"{path})") from None
        write_json(path, report)
    report["json"] = str(path)
    return report


def record_video(policy: Any, env_cfg: Any, args: EvalArgs, dest: Path, name: str,
                 stamp: str, stops: Any, max_steps: int | None = None) -> Path:
    """The video of ``args.video_episodes`` episodes in ``dest/videos`` (and eight of its
    frames in TensorBoard); a stop asked while it records or writes leaves no file."""
    import dataclasses as dc

    from gymnasium.error import DependencyNotInstalled

    from ppo_cli import video
    from ppo_cli.envs import make_env

    try:
        if env_cfg.family == "vmas":  # the evaluation's own batched episodes
            from ppo_cli.envs import make_vector_env
            from ppo_cli.evaluate import EVAL_BLOCK

            batch = make_vector_env(env_cfg, EVAL_BLOCK)
            try:
                frames = video.record_batch(policy, batch, args.video_episodes, args.seed,
                                            max_steps=max_steps)
            finally:
                batch.close()
        else:
            env = make_env(dc.replace(env_cfg,
                                      kwargs={**env_cfg.kwargs, "render_mode": "rgb_array"}))
            try:
                frames = video.record(policy, env, args.video_episodes, args.seed,
                                      max_steps=max_steps)
            finally:
                env.close()
    except (DependencyNotInstalled, ImportError) as e:
        raise ConfigError(f"video=true: {str(e).splitlines()[0]}; install the extra: "
                          "pip install 'ppo_cli[video]'") from None
    if video.is_blank(frames):
        print("ppo-eval: warning: every video frame is one colour", file=sys.stderr)
    stops.check()
    path = exclusive_path(dest / "videos", f"{name}_{stamp}", video.suffix())
    try:
        video.write(frames, path, args.video_fps)
        stops.check()
    except BaseException:
        path.unlink(missing_ok=True)
        raise
    log_frames(frames, dest, name)
    return path


def log_frames(frames: list[Any], dest: Path, name: str) -> None:
    """Eight frames spread over the video as TensorBoard images (no video extra needed)."""
    import numpy as np
    from torch.utils.tensorboard import SummaryWriter

    picks = np.linspace(0, len(frames) - 1, num=min(8, len(frames))).astype(int)
    writer = SummaryWriter(str(dest / "evals" / "tb"))
    writer.add_images(f"eval/video_{name}", np.stack([frames[i] for i in picks]),
                      dataformats="NHWC")
    writer.close()


def print_report(report: dict[str, Any]) -> None:
    where = (f"{report['run_dir']} ({Path(report['checkpoint']).name}, env step "
             f"{report['global_step']})" if report["checkpoint"] else "random policy")
    acts = ("uniformly random" if report["checkpoint"] is None else
            "greedy" if report["deterministic"] else "sampled")
    print(f"ppo-eval: {where} on {report['env']}: {report['episodes']} episodes (seeds "
          f"{report['seed']}..{report['seed'] + report['episodes'] - 1}), {acts} actions")
    res, rnd = report["result"], report["random_policy"]
    trained = report["checkpoint"] is not None
    rows: dict[str, dict[str, float]] = {}
    cuts = []
    for label, part in (("trained", res), ("random", rnd)) if trained else (("random", rnd),):
        if part.get("episodes_cut"):
            cuts.append(f"{label}: {part['episodes_cut']} of {part['episodes']} episodes cut "
                        "at eval.max_episode_steps before the env ended them")
        rows[f"{label} return (sum)"] = part["episode_return_sum"]
        if len(report["agents"]) > 1:
            rows[f"{label} return (mean/agent)"] = part["episode_return_mean"]
        if len(part["groups"]) > 1:
            for g, figures in part["groups"].items():
                rows[f"{label} {g} (sum)"] = figures["episode_return_sum"]
    print("\n".join([*table(rows), *cuts]))
    if report.get("games"):
        from ppo_cli.games import games_lines

        for line in games_lines(report["games"], "the random legal policy"):
            print(f"{report['episodes']} games at each seat {line}")
    if report["video"]:
        print(f"video: {report['video']}")
    print(f"results: {report['json']}")


def main(argv: list[str] | None = None) -> None:
    """``ppo-eval RUN_DIR [key=value ...]``; ``argv`` default: ``sys.argv[1:]``."""
    from ppo_cli.commands import run_command

    run_command("ppo-eval", lambda args: print_report(run(parse(args))), argv)


if __name__ == "__main__":
    main()
