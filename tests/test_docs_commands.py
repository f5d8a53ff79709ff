"""Every command the README and the docs show runs as written: each ``ppo-train`` line of a
fenced code block composes and passes the typed schema (as ``ppo-train --cfg job`` would check
it, without training), and each ``ppo-eval``, ``ppo-plot`` and ``ppo-summary`` line parses.

One test case per command line, named ``file:line``; a failure names the file, the line, the
command and what is wrong with it (``docs/sweeps.md:42: ppo-train algo.lrr=1e-3: algo.lrr:
unknown key; ...``).
"""

from __future__ import annotations

import argparse
import re
import shlex
from dataclasses import dataclass
from pathlib import Path

import pytest

from ppo_cli import cli
from ppo_cli.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
TOOLS = ("ppo-train", "ppo-eval", "ppo-plot", "ppo-summary")
# commands that start ppo-train (data-parallel runs): their ppo-train part is checked
LAUNCHERS = ("torchrun", "srun")
FENCE = re.compile(r"^\s*(```|~~~)")


@dataclass(frozen=True)
class Command:
    file: str  # relative to the repository root
    line: int  # 1-based, the command's first line
    text: str  # continuation lines joined

    @property
    def where(self) -> str:
        return f"{self.file}:{self.line}"


def doc_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("**/*.md"))]


def commands_in(path: Path) -> list[Command]:
    """The lines of the fenced code blocks of ``path`` that start with one of the tools (or
    launch ``ppo-train`` under torchrun: from ``ppo-train`` on), with ``\\`` continuations
    joined."""
    found: list[Command] = []
    fenced, pending, start = False, "", 0
    rel = path.relative_to(ROOT).as_posix()
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if FENCE.match(line):
            fenced, pending = not fenced, ""
            continue
        if not fenced:
            continue
        if not pending:
            start = number
        text = pending + line.strip()
        if text.endswith("\\"):
            pending = text[:-1].rstrip() + " "
            continue
        pending = ""
        words = text.split()
        if words and words[0] in LAUNCHERS and "ppo-train" in words:  # torchrun ... ppo-train
            text = " ".join(words[words.index("ppo-train"):])
        if text.split(" ", 1)[0] in TOOLS:
            found.append(Command(rel, start, text))
    return found


COMMANDS = [c for path in doc_files() for c in commands_in(path)]


def _argv(command: Command) -> list[str] | None:
    """The command's arguments, without a trailing ``# comment``; None for a line with a
    shell placeholder (``<run dir>``) that cannot be split."""
    try:
        return shlex.split(command.text, comments=True)[1:]
    except ValueError:
        if "<" in command.text:
            return None
        raise


def _first_of_sweeps(overrides: list[str]) -> list[str]:
    """A multirun's overrides with each comma list (``seed=0,1,2``) at its first value."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import ChoiceSweep, Override, RangeSweep

    parser = OverridesParser.create()
    out = []
    for text in overrides:
        o = parser.parse_override(text)
        if not o.is_sweep_override():
            out.append(text)
            continue
        sweep = o.value()
        if isinstance(sweep, ChoiceSweep):
            first = Override._get_value_element_as_str(sweep.list[0])
        elif isinstance(sweep, RangeSweep):
            first = str(sweep.start)
        else:  # interval(): only a sweeper can draw from it
            continue
        out.append(f"{o.get_key_element()}={first}")
    return out


def check_train(argv: list[str]) -> None:
    """``ppo-train`` preflight without a run: keys and values against the schema, the
    plugins and presets it names, then a compose of the task overrides (the first value of
    each sweep) through the typed schema."""
    from hydra import compose, initialize_config_dir

    from ppo_cli.config import from_omegaconf
    from ppo_cli.overrides import check_overrides

    overrides = check_overrides([argv[i] for i in cli.override_positions(argv)])
    try:
        cli._check_plugins(overrides)
    except ConfigError as e:
        pytest.skip(f"the plugin is not installed here: {e}")
    task = [o for o in overrides if not o.startswith("hydra")]
    cli._check_presets(task)
    keys = [o.split("=", 1)[0].lstrip("+") for o in task]
    if "resume" in keys:  # continues an existing run: only a few keys may be given beside it
        for key in keys:
            if key != "resume" and key not in cli.RESUME_CHANGEABLE:
                raise ConfigError(f"{key}: cannot change with resume= (only "
                                  f"{', '.join(cli.RESUME_CHANGEABLE)})")
        return
    task = _first_of_sweeps(task)
    import torch

    if "device=cuda" in task and not torch.cuda.is_available():  # a GPU command, checked here
        task = [o if o != "device=cuda" else "device=cpu" for o in task]  # on the CPU
    from_omegaconf(cli._compose(task))
    hydra_overrides = _first_of_sweeps([o for o in overrides if o.startswith("hydra")])
    if hydra_overrides:  # hydra.* keys: Hydra checks them against its own config
        try:
            with initialize_config_dir(str(cli.config_dir()), version_base=None):
                compose("config", overrides=[*task, *hydra_overrides],
                        return_hydra_config=True)
        except Exception as e:  # Hydra's and OmegaConf's errors, one line
            raise ConfigError(str(e).strip().splitlines()[0]) from None


def check_eval(argv: list[str]) -> None:
    from ppo_cli import eval_cli
    from ppo_cli.overrides import schema_types

    args = eval_cli.parse(argv)
    if args.env is not None and args.env not in cli.presets("env"):
        raise ConfigError(f"env={args.env!r}: unknown preset")
    keys = schema_types()
    for arg in args.env_overrides:
        key = arg.split("=", 1)[0]
        if key not in keys and not key.startswith("env.kwargs."):
            raise ConfigError(f"{key}: unknown key")


class _Parsed(Exception):
    pass


def check_argparse(main, argv: list[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """Run an argparse ``main`` up to its ``parse_args`` and stop there: a usage error is
    SystemExit(2), arguments that parse raise _Parsed before anything is read."""
    original = argparse.ArgumentParser.parse_args

    def parse_then_stop(self, args=None, namespace=None):
        original(self, args, namespace)
        raise _Parsed

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_then_stop)
    try:
        main(argv)
    except _Parsed:
        return
    except SystemExit as e:
        if e.code == 2:
            raise ConfigError("the arguments do not parse (exit code 2)") from None
        raise
    raise AssertionError("main returned without parsing its arguments")


def test_the_docs_show_commands() -> None:
    tools = {c.text.split(" ", 1)[0] for c in COMMANDS}
    assert set(TOOLS) <= tools, f"no command found for {set(TOOLS) - tools}"


@pytest.fixture(scope="module")
def schema() -> None:
    cli.register_schema()


@pytest.mark.parametrize("command", COMMANDS, ids=[c.where for c in COMMANDS])
@pytest.mark.slow
def test_doc_command(command: Command, schema: None, monkeypatch: pytest.MonkeyPatch) -> None:
    argv = _argv(command)
    if argv is None:
        pytest.skip(f"{command.where}: a placeholder: {command.text}")
    tool = command.text.split(" ", 1)[0]
    error = None
    try:
        if tool == "ppo-train":
            check_train(argv)
        elif tool == "ppo-eval":
            check_eval(argv)
        elif tool == "ppo-plot":
            from ppo_cli import plot_cli

            check_argparse(plot_cli.main, argv, monkeypatch)
        else:
            from ppo_cli import summary_cli

            check_argparse(summary_cli.main, argv, monkeypatch)
    except ConfigError as e:
        error = str(e)
    if error is not None:
        pytest.fail(f"{command.where}: {command.text}: {error}", pytrace=False)


def test_torchrun_lines_are_checked_from_their_ppo_train_part() -> None:
    found = [c for c in commands_in(ROOT / "docs" / "distributed.md")]
    assert "ppo-train algo=mappo env=simple_spread env.num_envs=64" in [c.text for c in found]
    assert all(c.text.startswith("ppo-train ") for c in found) and len(found) >= 3


def test_the_config_reference_shows_types_and_pipes_as_written() -> None:
    """docs/hooks/config_reference.py's tables: a type with a pipe reads as in the schema
    (no escape inside its code span), and a pipe in a key's meaning outside backticks is
    escaped, so that it does not split the row."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "config_reference", ROOT / "docs" / "hooks" / "config_reference.py")
    assert spec is not None and spec.loader is not None
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)
    text = hook.reference()
    assert "| `env.max_episode_steps` | `int | None` | `null` |" in text
    assert "| `algo.minibatch_by_step` | `bool | None` | `false` |" in text
    assert hook._cell("mse|huber, `a|b`") == "mse\\|huber, `a|b`"


def test_the_preset_table_names_every_preset() -> None:
    """docs/configuration.md's table of presets names each preset file of each group."""
    text = (ROOT / "docs" / "configuration.md").read_text()
    table = text[text.index("## Presets"):text.index("## Every key")]
    for group in ("env", "algo", "model", "experiment", "hparams_search"):
        row = next(line for line in table.splitlines() if line.startswith(f"| `{group}` |"))
        for preset in sorted((ROOT / "configs" / group).glob("*.yaml")):
            assert f"`{preset.stem}`" in row, f"{group}={preset.stem} is not in the table"
